"""Monte Carlo localisation on every built-in room: global localisation, kidnapping, tracking.

Every figure comes from ``robolab estimate --env robolab/Cleaner-v0 ... --json`` (what a user
types, run in this process through :func:`robolab.cli.run_json`), the particle filter beside
the EKF, the UKF and dead reckoning, on each layout of :data:`robolab.layouts.BUILTIN`:

* ``global``: ``--start random``: each run puts the robot at a random free pose (a random
  free tile, any heading) and no estimator is told; the particle filter starts from the
  uniform belief over the free floor, the Kalman filters from its mean and covariance. With
  ``--policy bounce`` (random bounce: it drives from wherever it is) and ``--policy exact``
  (the exact covering walk, driven on from the tile the robot is put on, round and round),
  ``--steps 1200`` (60 s). Per estimator: the runs localised (error under 5 cm and 3
  degrees from some time to the end), those within 30 s (the target: 95 % on every
  layout), the median and longest time to it.
* ``kidnap``: a known start, random bounce, and at 30 s (``--kidnap-at 30``) the robot is
  put down at a random free pose on another tile; ``--steps 1800`` (90 s). Per estimator
  the runs recovered (localised again to the end), those within 60 s (target 90 %), the
  median time. (``--kidnap-policies exact`` adds the exact walk, driven on from the tile
  the robot is put on.)
* ``tracking``: the known start along the exact walk, ``--steps 400``: RMSE and ANEES of the
  particle filter beside the EKF's (target: the PF's position RMSE within 20 % of the EKF's,
  its ANEES inside the 95 % band).
* ``figure``: the particles at a few instants of the seed-office run (global localisation,
  random bounce) whose belief kept a second mode alive longest:
  ``benchmarks/figures/pf_office_particles.png``.

One JSON object per estimator and case (and a ``target`` line per case), printed and
appended to ``benchmarks/results/localisation.jsonl`` by ``benchmarks/_record.py`` (with the
date, the commit, the machine and the script's command), the ``robolab estimate`` command it
ran under ``robolab_command``. ``--workers`` runs that many commands at once (processes).
``make results`` makes the docs' tables of that file. Run:
``nice -n 10 python benchmarks/localisation.py`` (``--only global``, ``--layouts seed-office``,
``--runs 10`` to size it).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from _record import RESULTS, add_arguments, record

# Global localisation and kidnapping leave the UKF out (it fails as the EKF does, at twice
# the cost); tracking has all four.
ESTIMATORS = {"global": "pf,ekf,dead-reckoning", "kidnap": "pf,ekf,dead-reckoning"}
TRACKING_ESTIMATORS = "pf,ekf,ukf,dead-reckoning"
CASES = {
    "global": {"steps": 1200, "start": "random", "kidnap_at": None, "target": 30.0, "share": 0.95},
    "kidnap": {"steps": 1800, "start": "known", "kidnap_at": 30.0, "target": 60.0, "share": 0.90},
    "tracking": {"steps": 400, "start": "known", "kidnap_at": None, "target": None, "share": None},
}
FIGURE = Path(__file__).resolve().parent / "figures" / "pf_office_particles.png"
RESULTS_FILE = RESULTS / "localisation.jsonl"


def estimate_argv(layout: str, case: str, policy: str, runs: int, seed: int) -> list[str]:
    """The ``robolab estimate`` arguments of one measurement (``--json`` and ``--out`` aside)."""
    c = CASES[case]
    argv = ["estimate", "--env", "robolab/Cleaner-v0", "--layout", layout]
    names = ESTIMATORS.get(case, TRACKING_ESTIMATORS)
    argv += ["--estimators", names, "--runs", str(runs), "--steps", str(c["steps"])]
    argv += ["--policy", policy, "--seed", str(seed)]
    if c["start"] != "known":
        argv += ["--start", c["start"]]
    if c["kidnap_at"] is not None:
        argv += ["--kidnap-at", f"{c['kidnap_at']:g}"]
    return argv


def _measure(job: tuple[str, str, str, int, int]) -> tuple[list[str], dict, float]:
    from robolab.cli import run_json

    layout, case, policy, runs, seed = job
    argv = estimate_argv(layout, case, policy, runs, seed)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        result = run_json(*argv, "--out", out)
    return argv, result, time.perf_counter() - started


def _round(v, digits: int = 4):
    return None if v is None else float(f"{v:.{digits}g}")


def records(case: str, policy: str, layout: str, result: dict, seconds: float) -> list[dict]:
    """One record per estimator of a ``robolab estimate --json`` result."""
    out = []
    for name, r in result["estimators"].items():
        rec = {
            "measurement": case,
            "layout": layout,
            "policy": policy,
            "estimator": name,
            "runs": r["runs"],
            "steps": result["steps"],
            "rmse": {k: _round(v) for k, v in r["rmse"].items()},
            "anees": _round(r["anees"]),
            "anees_band": [_round(b) for b in r["anees_band"]],
            "anees_inside": r["anees_inside"],
            "us_per_step": _round(r["us_per_step"]),
            "wall_seconds": round(seconds, 1),
        }
        loc = r.get("localisation")
        if loc is not None:
            rec |= {
                k: loc[k]
                for k in (
                    "from_seconds",
                    "localised",
                    "localised_fraction",
                    "target_seconds",
                    "within_target",
                    "within_target_fraction",
                    "median_seconds",
                    "max_seconds",
                )
            }
        out.append(rec)
    return out


def latest(path: Path) -> dict[tuple, dict]:
    """The latest line of ``path`` per (measurement, layout, policy, estimator)."""
    import json

    out: dict[tuple, dict] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r.get("measurement") in CASES:
                out[(r["measurement"], r["layout"], r["policy"], r["estimator"])] = r
    return out


def bench_cases(cases, layouts, policies, runs, seed, workers) -> None:
    jobs = [
        (layout, case, policy, runs, seed)
        for case in cases
        for policy in (["exact"] if case == "tracking" else policies)
        for layout in layouts
    ]
    by_case: dict[tuple[str, str], list[dict]] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for (layout, case, policy, _, _), (argv, result, seconds) in zip(
            jobs, pool.map(_measure, jobs), strict=True
        ):
            command = "robolab " + " ".join(argv) + " --json"
            for r in records(case, policy, layout, result, seconds):
                line = record("localisation", **r, robolab_command=command)
                by_case.setdefault((case, policy), []).append(line)
    # the targets over every layout measured so far (this run's lines and earlier ones)
    known = latest(RESULTS_FILE)
    for (case, policy), lines in by_case.items():
        merged = {(r["layout"], r["estimator"]): r for r in lines}
        for (c_, lay, pol, est), r in known.items():
            if c_ == case and pol == policy:
                merged.setdefault((lay, est), r)
        emit_target(case, policy, list(merged.values()))


def emit_target(case: str, policy: str, lines: list[dict]) -> None:
    """The case's target line over the layouts of ``lines``."""
    c = CASES[case]
    pf = {r["layout"]: r for r in lines if r["estimator"] == "pf"}
    if c["target"] is None:
        ekf = {r["layout"]: r for r in lines if r["estimator"] == "ekf"}
        ratios = {
            lay: _round(
                math.hypot(pf[lay]["rmse"]["px"], pf[lay]["rmse"]["py"])
                / math.hypot(ekf[lay]["rmse"]["px"], ekf[lay]["rmse"]["py"])
            )
            for lay in pf
            if lay in ekf
        }
        record(
            "localisation",
            measurement="target",
            case=case,
            policy=policy,
            target="PF position RMSE within 20 % of the EKF's, ANEES inside its band",
            rmse_ratio=ratios,
            anees_inside={lay: pf[lay]["anees_inside"] for lay in pf},
            met=all(v <= 1.2 for v in ratios.values())
            and all(pf[lay]["anees_inside"] for lay in pf),
        )
        return
    shares = {lay: r["within_target_fraction"] for lay, r in pf.items()}
    record(
        "localisation",
        measurement="target",
        case=case,
        policy=policy,
        target=f">= {100 * c['share']:.0f} % of runs localised within {c['target']:g} s "
        "on every built-in layout",
        within_target_fraction=shares,
        met=all(v >= c["share"] for v in shares.values()),
    )


def _second_mode(pf) -> float:
    """The weight of the particles more than 0.5 m from the heaviest one's position."""
    p, w = pf.particles, pf.weights
    best = p[np.argmax(w)]
    far = np.hypot(p[:, 0] - best[0], p[:, 1] - best[1]) > 0.5
    return float(w[far].sum())


def bench_figure(seeds: int, seed: int) -> None:
    """The seed-office run (global localisation, random bounce) whose second mode lived
    longest, drawn at six instants."""
    from robolab.estimation.localization import run_localization
    from robolab.estimation.particle_plot import Snapshot, snapshot_figure
    from robolab.fileio import atomic_write_bytes

    steps = 400

    def office_run(s: int, on_step) -> dict:
        return run_localization(
            "seed-office",
            steps=steps,
            seed=s,
            estimators=("pf",),
            policy="bounce",
            start="random",
            on_step=on_step,
        )

    def bimodal_steps(s: int) -> int:
        count = [0]

        def watch(run, t, truth, ests):
            count[0] += _second_mode(ests["pf"]) > 0.1

        office_run(s, watch)
        return count[0]

    scores = {s: bimodal_steps(s) for s in range(seed, seed + seeds)}
    chosen = max(scores, key=scores.get)
    last = max(scores[chosen], 2)
    marks = sorted({1, 5, max(last // 3, 2), max(2 * last // 3, 3), last, min(last + 60, steps)})
    shots: list = []

    def keep(run, t, truth, ests):
        if t in marks:
            pf = ests["pf"]
            dt = pf.dt
            particles, weights = pf.posterior
            shots.append(Snapshot(t * dt, particles, weights, truth.copy(), pf.x))

    out = office_run(chosen, keep)
    loc = out["estimators"]["pf"]["localisation"]
    fig = snapshot_figure(
        "seed-office",
        shots,
        title=f"seed-office, the robot put at a random pose (seed {chosen}), random bounce: "
        f"the particle filter's belief; localised for good after {loc['seconds'][0]} s",
    )
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(FIGURE, buf.getvalue())
    record(
        "localisation",
        measurement="figure",
        file=str(FIGURE.relative_to(FIGURE.parents[2])),
        seed=chosen,
        bimodal_steps={str(k): v for k, v in scores.items()},
        instants=[round(s.seconds, 3) for s in shots],
        localised_seconds=loc["seconds"][0],
    )


def main() -> None:
    from robolab.layouts import BUILTIN

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=(*CASES, "figure"), default=None)
    parser.add_argument("--layouts", default=",".join(BUILTIN))
    parser.add_argument("--policies", default="bounce,exact", help="of global localisation")
    parser.add_argument("--kidnap-policies", default="bounce", help="of kidnapping")
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--figure-seeds", type=int, default=20)
    add_arguments(parser)
    args = parser.parse_args()
    started = time.perf_counter()
    cases = list(CASES) if args.only is None else [c for c in CASES if c == args.only]
    for case in cases:
        policies = args.kidnap_policies if case == "kidnap" else args.policies
        bench_cases(
            [case],
            args.layouts.split(","),
            policies.split(","),
            args.runs,
            args.seed,
            args.workers,
        )
    if args.only in (None, "figure"):
        bench_figure(args.figure_seeds, args.seed)
    record("localisation", measurement="total", seconds=round(time.perf_counter() - started, 1))


if __name__ == "__main__":
    main()
