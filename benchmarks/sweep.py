"""Sweep targets (issue 12), one JSON object per measurement, through ``robolab sweep`` itself.

The trials: 20 tabular trials, Q-learning and SARSA on ``robolab/CartPole-v0`` x 10 seeds
(``--episodes`` each, default 200, one greedy evaluation every 50 episodes).

* ``local_pool``: the sweep on 2 workers against the same trials one after another
  (``--workers 1``), side by side in this run; the ratio of their wall times. Target <= 0.6.
  Both sweeps' trials must have the same ``metrics.csv`` (``wall_time`` aside).
* ``ray``: the same trials as Ray tasks on a local head of this script's own (2 CPUs,
  :func:`training.sweep.local_ray_head`): wall time, overhead per trial in ms (the CPU-time
  capacity not spent inside trials, ``(wall x 2 - sum of trial wall times) / trials``, beside
  the same figure for the local pool) and whether every trial's ``metrics.csv`` is the local
  backend's.
* ``resume``: ``robolab sweep`` in a subprocess, SIGKILLed once half the trials are done,
  then the same command again: finished trials kept (their ``trial.json`` untouched), each
  remaining trial run once (``trials.csv`` and every run's ``metrics.csv`` has exactly the
  configured episodes).

Run: ``python benchmarks/sweep.py`` (or ``make bench``); ``--only local,ray,resume``.
The machine's load average is reported with each figure: on a shared machine it moves them.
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

from robolab.cli import run_json
from training import runs
from training.sweep import TRIAL_FILE, local_ray_head, read_trials

ROOT = Path(__file__).resolve().parents[1]


def _emit(**record: object) -> None:
    print(json.dumps(record), flush=True)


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
    _emit(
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
    _emit(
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
    _emit(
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="local,ray,resume")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seeds", type=int, default=10)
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


if __name__ == "__main__":
    main()
