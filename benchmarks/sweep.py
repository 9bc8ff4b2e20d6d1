"""Sweep targets, one JSON object per measurement, through ``robolab sweep`` itself.

The trials: 20 tabular trials, Q-learning and SARSA on ``robolab/CartPole-v0`` x 10 seeds
(``--episodes`` each, default 200, one greedy evaluation every 50 episodes).

* ``local_pool``: the sweep on 2 workers against the same trials one after another
  (``--workers 1``), side by side in this run; the ratio of their wall times. Target <= 0.6.
  Both sweeps' trials must have the same ``metrics.csv`` (``wall_time`` aside).
* ``ray``: the same trials as Ray tasks on a local head of this script's own (2 CPUs,
  :func:`robolab.training.experiments.sweep.local_ray_head`): wall time, overhead per trial in ms (the CPU-time
  capacity not spent inside trials, ``(wall x 2 - sum of trial wall times) / trials``, beside
  the same figure for the local pool) and whether every trial's ``metrics.csv`` is the local
  backend's.
* ``resume``: ``robolab sweep`` in a subprocess, SIGKILLed once half the trials are done,
  then the same command again: finished trials kept (their ``trial.json`` untouched), each
  remaining trial run once (``trials.csv`` and every run's ``metrics.csv`` has exactly the
  configured episodes).

* ``compare``: ``robolab compare DIR --json`` as a user runs it (a new process), on 10 seeds x
  3 groups (30 run directories in ``robolab train``'s layout, ``config.yaml`` and
  ``eval.csv`` with 8 evaluations each, final returns drawn around 300, 400 and 450): the
  command's wall time, its CPU time, the statistics' own time (``seconds`` of its JSON), and
  whether every interval and probability of improvement is what rliable's own
  ``get_interval_estimates`` with ``metrics.aggregate_*`` and
  ``metrics.probability_of_improvement`` give on the same numbers with the same seed and
  resamples. Target: under 5 s (wall; the CPU time is given too, as the machine is shared).
  The plots are drawn in a second process while the statistics are computed
  (:class:`robolab.training.experiments.compare_plots.Drawer`); ``--plots none`` is measured beside it.
  ``--repeat`` runs of each, in turn.
* ``stability``: how much the printed interval ends move between bootstrap seeds at the
  resamples compare takes: rliable's ``StratifiedBootstrap`` (``StratifiedIndependentBootstrap``
  for P(X > Y)) applies rliable's IQM of one group (the probability of improvement of the
  closest pair) to 4000 resamples (4 x compare's ``POI_REPS``),
  cut into independent chunks of ``reps`` resamples; the standard deviation across chunks of
  the 95 % percentile interval's ends (what arch's ``conf_int`` computes from a chunk) is the
  spread between seeds at ``reps``, beside the printed resolution. One long bootstrap, so the
  figure for several ``reps`` costs one run.

Run: ``python benchmarks/sweep.py`` (or ``make bench``); ``--only local,ray,resume,compare``.
Each line carries the machine's 1, 5 and 15-minute load (``load_average``): on a shared
machine it moves the figures.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _record import add_arguments, record

from robolab.cli import run_json
from robolab.training import runs
from robolab.training.experiments.sweep import TRIAL_FILE, local_ray_head, read_trials

ROOT = Path(__file__).resolve().parents[1]


def _spec(path: Path, episodes: int, seeds: int) -> Path:
    spec = {
        "env": "robolab/CartPole-v0",
        "algo": ["q-learning", "sarsa"],
        "seeds": seeds,
        "overrides": {"episodes": episodes, "eval_every": 50, "eval_episodes": 10},
    }
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def _metrics(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS).open() as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


def _same_runs(a: Path, b: Path) -> bool:
    rows = read_trials(a)
    return bool(rows) and all(_metrics(a / r["trial"]) == _metrics(b / r["trial"]) for r in rows)


def _sweep(spec: Path, out: Path, *extra: str) -> tuple[dict, float]:
    start = time.perf_counter()
    summary = run_json("sweep", str(spec), "--out", str(out), *extra)
    return summary, time.perf_counter() - start


def _trial_seconds(out: Path) -> float:
    return sum(float(r["wall_time"]) for r in read_trials(out) if r["wall_time"])


def _overhead_ms(out: Path, wall: float, workers: int, trials: int) -> float:
    return round(1000 * (wall * workers - _trial_seconds(out)) / trials, 1)


def bench_local(spec: Path, tmp: Path, trials: int) -> None:
    one, t1 = _sweep(spec, tmp / "one", "--workers", "1")
    two, t2 = _sweep(spec, tmp / "two", "--workers", "2")
    record(
        "sweep",
        measurement="local_pool",
        trials=trials,
        sequential_seconds=round(t1, 2),
        pool_2_workers_seconds=round(t2, 2),
        ratio=round(t2 / t1, 3),
        target_ratio=0.6,
        met=t2 / t1 <= 0.6,
        done=[one["done"], two["done"]],
        same_metrics=_same_runs(tmp / "one", tmp / "two"),
        pool_overhead_ms_per_trial=_overhead_ms(tmp / "two", t2, 2, trials),
        load_average=os.getloadavg(),
    )


def bench_ray(spec: Path, tmp: Path, trials: int) -> None:
    if not (tmp / "two").is_dir():  # the local pool's trials to compare with
        _sweep(spec, tmp / "two", "--workers", "2")
    with local_ray_head(num_cpus=2) as address:
        summary, wall = _sweep(spec, tmp / "ray", "--address", address)
    record(
        "sweep",
        measurement="ray",
        trials=trials,
        seconds=round(wall, 2),
        done=summary["done"],
        overhead_ms_per_trial=_overhead_ms(tmp / "ray", wall, 2, trials),
        same_metrics_as_local=_same_runs(tmp / "two", tmp / "ray"),
        load_average=os.getloadavg(),
    )


def bench_resume(spec: Path, tmp: Path, trials: int, episodes: int) -> None:
    out = tmp / "resume"
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    command = [sys.executable, "-m", "robolab.cli", "sweep", str(spec), "--out", str(out)]
    proc = subprocess.Popen([*command, "--workers", "2"], env=env, stderr=subprocess.DEVNULL)
    try:
        while sum(r["status"] == "done" for r in read_trials(out)) < trials // 2:
            if proc.poll() is not None:
                raise RuntimeError(f"the sweep ended ({proc.returncode}) before half was done")
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    done_before = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("*/" + TRIAL_FILE)}
    summary, wall = _sweep(spec, out, "--workers", "2")
    rows = read_trials(out)
    kept = sum(
        1
        for name, mtime in done_before.items()
        if (out / name / TRIAL_FILE).stat().st_mtime_ns == mtime
    )
    once = all(
        r["status"] == "done" and len(runs.read_csv(out / r["trial"] / runs.METRICS)) == episodes
        for r in rows
    )
    record(
        "sweep",
        measurement="resume",
        trials=trials,
        done_when_killed=len(done_before),
        kept_untouched=kept,
        ran_on_rerun=summary["ran"],
        done_after=summary["done"],
        each_remaining_ran_once=once and summary["ran"] == trials - len(done_before),
        lost=len(done_before) - kept,
        rerun_seconds=round(wall, 2),
    )


LEVELS = {"q-learning": 400.0, "sarsa": 300.0, "expected-sarsa": 450.0}
EVAL_HEAD = "episode,timesteps,mean_return,std_return,success_rate,mean_coverage,wall_time"


def _compare_runs(root: Path, seeds: int = 10) -> Path:
    """3 groups x ``seeds`` run directories as ``robolab train`` writes them (the files
    ``robolab compare`` reads), with 8 evaluations each."""
    import numpy as np

    rng = np.random.default_rng(0)
    for algo, level in LEVELS.items():
        for seed in range(seeds):
            run = root / f"CartPole-v0__{algo}__{seed}__bench"
            run.mkdir(parents=True)
            config = {"env": "robolab/CartPole-v0", "algo": algo, "seed": seed}
            (run / "config.yaml").write_text(yaml.safe_dump(config | {"target_return": 475.0}))
            lines = [EVAL_HEAD] + [
                f"{25 * k},{1000 * k},{min(500.0, level * k / 8 + rng.normal(0, 40))},1,0,,0.1"
                for k in range(1, 9)
            ]
            (run / "eval.csv").write_text("\n".join(lines) + "\n")
    return root


def _rliables_own(result: dict, seed: int, reps: int, poi_reps: int) -> bool:
    """compare's intervals against rliable's functions called here on the same numbers."""
    import numpy as np
    from rliable import library, metrics

    scores = {name: np.asarray(m, dtype=float) for name, m in result["scores"].items()}
    gamma = result["target"]

    def aggregates(x):
        return np.array(
            [
                metrics.aggregate_iqm(x),
                metrics.aggregate_mean(x),
                metrics.aggregate_median(x),
                metrics.aggregate_optimality_gap(x, gamma),
            ]
        )

    state = np.random.get_state()
    np.random.seed(seed)  # rliable's bootstrap draws from NumPy's global generator
    try:
        points, intervals = library.get_interval_estimates(scores, aggregates, reps=reps)
        names = list(scores)
        pairs = {
            f"{x}|{y}": [scores[x], scores[y]] for i, x in enumerate(names) for y in names[i + 1 :]
        }
        p_points, p_intervals = library.get_interval_estimates(
            pairs, metrics.probability_of_improvement, reps=poi_reps
        )
    finally:
        np.random.set_state(state)
    ok = True
    for name, g in result["groups"].items():
        for i, agg in enumerate(("iqm", "mean", "median", "optimality_gap")):
            ok &= bool(np.isclose(g[agg], points[name][i], rtol=1e-12))
            ok &= bool(np.allclose(g[f"{agg}_ci"], intervals[name][:, i], rtol=1e-12))
    for p in result["probability_of_improvement"]:
        key = f"{p['x']}|{p['y']}"
        ok &= bool(np.isclose(p["probability"], p_points[key], atol=1e-12))
        ok &= bool(np.allclose([p["low"], p["high"]], np.ravel(p_intervals[key]), atol=1e-12))
    return ok


def bench_compare(tmp: Path, repeat: int = 3) -> None:
    """``robolab compare DIR --json`` as a user runs it, in a new process: with its three
    plots (the default) and with ``--plots none``, each ``repeat`` times in turn."""
    import resource

    root = _compare_runs(tmp / "compare")
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    for plots in ("aggregates,profiles,curves", "none") * repeat:
        command = [sys.executable, "-m", "robolab.cli", "compare", str(root), "--json"]
        command += ["--plots", plots]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        result = json.loads(done.stdout)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        record(
            "sweep",
            measurement="compare",
            plots=plots,
            groups=len(result["groups"]),
            runs_per_group=[g["runs"] for g in result["groups"].values()],
            reps=result["reps"],
            poi_reps=result["poi_reps"],
            command_seconds=round(wall, 2),
            command_cpu_seconds=round(cpu, 2),
            statistics_seconds=result["seconds"],
            target_seconds=5.0,
            met=wall < 5.0,
            files=sorted(result["files"]),
            intervals_are_rliables=_rliables_own(
                result, result["seed"], result["reps"], result["poi_reps"]
            ),
            load_average=os.getloadavg(),
        )


def _chunk_spread(results: object, reps: int) -> list[float]:
    """Std across independent chunks of ``reps`` bootstrap values of the 95 % percentile
    interval's [low, high] (the ends arch's ``conf_int(method="percentile")`` takes)."""
    import numpy as np

    values = np.ravel(results)
    chunks = values[: len(values) // reps * reps].reshape(-1, reps)
    ends = np.percentile(chunks, [2.5, 97.5], axis=1)
    return np.round(np.std(ends, axis=1, ddof=1), 3).tolist()


def bench_stability(tmp: Path) -> None:
    import numpy as np
    from rliable import library, metrics

    from robolab.training.experiments.stats import POI_REPS, REPS, _fmt

    root = tmp / "compare"
    if not root.is_dir():
        _compare_runs(root)
    scores = {}
    for run in sorted(p for p in root.iterdir() if p.is_dir()):  # not compare's files
        algo = run.name.split("__")[1]
        scores.setdefault(algo, []).append(runs.read_csv(run / runs.EVAL)[-1]["mean_return"])
    scores = {k: np.array(v)[:, None] for k, v in scores.items()}
    iqm_reps = (250, 500, REPS, 2000)
    spread: dict[str, dict[str, list[float]]] = {}
    from robolab.training.experiments.stats import global_seed

    with global_seed(0):
        # one group (q-learning, around 400): rliable's IQM is 0.2-0.6 ms a call
        values = library.StratifiedBootstrap(scores["q-learning"]).apply(
            metrics.aggregate_iqm, 4000
        )
        spread["q-learning"] = {str(r): _chunk_spread(values, r) for r in iqm_reps}
        # the closest pair (400 against 450), the widest bootstrap distribution
        x, y = scores["expected-sarsa"], scores["q-learning"]
        boot = library.StratifiedIndependentBootstrap(x, y)
        values = boot.apply(metrics.probability_of_improvement, 4 * POI_REPS)
        poi = {str(r): _chunk_spread(values, r) for r in (300, 600, POI_REPS)}
    iqm = metrics.aggregate_iqm(scores["q-learning"])
    record(
        "sweep",
        measurement="stability",
        what="std between bootstrap seeds of the 95 % interval's [low, high] at reps resamples",
        iqm_std_of_ends=spread,
        iqm_printed_resolution=float(10 ** (np.floor(np.log10(abs(iqm))) - 2)),
        iqm_printed_example=_fmt(iqm),
        probability_of_improvement_std_of_ends={"expected-sarsa|q-learning": poi},
        probability_printed_resolution=0.01,
        compare_reps={"aggregates": REPS, "probability_of_improvement": POI_REPS},
        load_average=os.getloadavg(),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="local,ray,resume,compare,stability")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=3, help="compare: runs of each variant")
    add_arguments(parser)
    args = parser.parse_args()
    trials = 2 * args.seeds
    with tempfile.TemporaryDirectory(prefix="robolab-bench-sweep-") as tmp:
        spec = _spec(Path(tmp) / "bench.yaml", args.episodes, args.seeds)
        parts = set(args.only.split(","))
        if "local" in parts:
            bench_local(spec, Path(tmp), trials)
        if "ray" in parts:
            bench_ray(spec, Path(tmp), trials)
        if "resume" in parts:
            bench_resume(spec, Path(tmp), trials, args.episodes)
        if "compare" in parts:
            bench_compare(Path(tmp), args.repeat)
        if "stability" in parts:
            bench_stability(Path(tmp))


if __name__ == "__main__":
    main()
