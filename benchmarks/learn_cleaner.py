"""The learned cleaners: what ``robolab train`` + ``robolab evaluate --layout`` hand back, against
their targets.

Every measurement is one JSON object on stdout, also appended to
``benchmarks/results/learn_cleaner.jsonl`` with date, commit, machine and command
(``_record.py``); progress goes to stderr. Groups (``--only``, comma-separated):

* ``baselines``: the exact-walk follower, the boustrophedon follower and random bounce in
  ``robolab/Cleaner-v0`` on each test layout: ``robolab evaluate NAME --env robolab/Cleaner-v0
  --layout L --episodes N --json``.
* ``learned``: the policies of ``--policy`` (``POLICIES``: how each is trained, with the
  commands, and its targets), one run per seed: trained here (``robolab train ... --seed S
  --json``; the wheel policy ``python -m robolab.training.deep.distill``) or given with ``--runs``
  (one per seed, in seed order), then on each test layout in each ``--modes`` (the policy's
  ``deterministic`` mode, ``sample``): ``robolab evaluate RUN --layout L --episodes N
  [--deterministic | --sample] --json``, in MuJoCo, never the kinematic twin a run trained in.
  A record keeps the figures of the evaluation, its slowest episode and the slowest
  episode's time over the boustrophedon follower's on the same episode seed.
  ``--evaluations F...`` records saved outputs of that command instead of running it.
* ``train-cost``: a run's training cost from the logs of ``/usr/bin/time -v`` (CPU, wall,
  peak memory), a file of ``/proc/loadavg`` samples taken during the run (``time loadavg...``
  lines) and ``benchmarks/_phases.py``'s JSON line (where the CPU went), given with
  ``--runs RUN --time-log F --load-log F [--phases-log F]``; with the run's own evaluations
  (``eval.csv``: timesteps, mean return and coverage).
* ``profile``: a ``--profile-steps`` (20,000) run of ``robolab train --env
  robolab/CleanerTiles-v0 --algo ppo`` under ``benchmarks/_phases.py``: CPU by phase and
  timesteps per CPU second; then the kinematic twin's step split into its parts (the move,
  the rangefinders, the maps, the coverage sweep, the VecEnv's copies), to bound what a batched
  twin could save.
* ``summary``: from the records in ``learn_cleaner.jsonl`` (the newest for each policy, seed,
  layout and mode): a ``learned_summary`` line per policy, layout and mode with the median
  and range over seeds and each target met or missed and by how much. ``make results`` makes
  the tables of ``docs/_results/learn_cleaner.md`` from the lines (``benchmarks/_pages.py``).
* ``plot``: coverage against simulated time on seed-room-a and seed-office for a learned run
  (``--plot-run``) against the followers and random bounce: ``benchmarks/figures/cleaner_coverage.png``.
* ``video``: ``robolab render --policy RUN --layout L --out F [--max-steps N]`` for ``--video
  RUN:LAYOUT:FILE`` (each; ``--video-steps N``), and the last frame of each as
  ``benchmarks/figures/<FILE's stem>.png``.

Built-in policies run until the goal, the end of their walk, or ``BUILTIN_SECONDS`` (1280 s)
of simulated time (``training/cleaning.py``).

Run: ``python benchmarks/learn_cleaner.py --only baselines --episodes 20``; ``--only learned
--policy unknown`` (3 seeds, the config's budget) or ``--policy unknown --runs R0 R1 R2``;
``--only summary``. A smoke test: ``python benchmarks/learn_cleaner.py --only learned --policy
unknown --seeds 1 --timesteps 2000 --episodes 1 --layouts seed-room-a n_envs=2
max_episode_steps=40`` (the last override also shortens the evaluations: a run is evaluated
with its own step limit).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from _record import RESULTS, add_arguments, record

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
TILES, WHEELS = "robolab/CleanerTiles-v0", "robolab/CleanerMaps-v0"
LAYOUTS = ("seed-room-a", "seed-room-b", "seed-room-wind", "seed-office")
BASELINES = ("exact", "boustrophedon", "bounce")
MODES = ("deterministic", "sample")
FIGURE = HERE / "figures" / "cleaner_coverage.png"
PLOT_LAYOUTS = ("seed-room-a", "seed-office")
# what a record keeps of `robolab evaluate --layout --json`
FIELDS = (
    "deterministic",
    "mean_coverage",
    "min_coverage",
    "reached_fraction",
    "mean_time_to_goal",
    "mean_collisions_per_minute",
    "mean_steps",
    "mean_seconds",
    "time_over_exact",
    "time_over_boustrophedon",
    "notes",
)


@dataclass(frozen=True)
class Target:
    """A figure of a policy's evaluation on one layout against a bound (``low``: at least)."""

    figure: str  # a key of the summary (median over seeds)
    bound: float
    low: bool  # True: figure >= bound; False: figure <= bound

    def check(self, value: float | None) -> dict[str, Any]:
        met = value is not None and (value >= self.bound if self.low else value <= self.bound)
        by = None if value is None else round(value - self.bound, 4)
        return {
            "figure": self.figure,
            "bound": self.bound,
            "at_least": self.low,
            "value": value,
            "met": bool(met),
            "by": by,
        }


@dataclass(frozen=True)
class Policy:
    """How a kind of learned cleaner is trained (its commands; ``{seed}`` and
    ``{run}``, the previous command's run, are filled in) and the targets it is held to."""

    env: str
    commands: tuple[tuple[str, ...], ...]
    targets: dict[str, tuple[Target, ...]] = field(default_factory=dict)
    note: str = ""


_TRAIN = ("robolab", "train", "--env", TILES, "--algo", "ppo", "--seed", "{seed}")
# The known-map tile policy against the planners: every episode to the goal (a time over
# those that reached it says nothing of the others), near the exact walk's time and never
# slower than boustrophedon on seed-room-a.
KNOWN_MAP_TARGETS = {
    "seed-room-a": (
        Target("reached_fraction", 1.0, True),
        Target("time_over_exact", 1.15, False),
        Target("slowest_over_boustrophedon", 1.0, False),
    ),
    "seed-office": (
        Target("reached_fraction", 1.0, True),
        Target("time_over_exact", 1.4, False),
    ),
    "seed-room-b": (Target("mean_coverage", 0.90, True),),
    "seed-room-wind": (Target("mean_coverage", 0.90, True),),
}
POLICIES = {
    "known": Policy(
        TILES,
        (_TRAIN,),
        KNOWN_MAP_TARGETS,
        "the shipped recipe: the room's walls known",
    ),
    "unknown": Policy(
        TILES,
        ((*_TRAIN, "env_kwargs.obstacles=seen"),),
        {
            "seed-room-a": (
                Target("mean_coverage", 0.95, True),
                Target("time_over_boustrophedon", 1.0, False),
            ),
            **{
                layout: (Target("mean_coverage", 0.90, True),)
                for layout in ("seed-room-b", "seed-room-wind", "seed-office")
            },
        },
        "walls only where a rangefinder ray ended (obstacles=seen)",
    ),
    "tuned": Policy(
        TILES,
        ((*_TRAIN, "--config", "training/configs/deep/cleaner-tiles-tuned.yaml"),),
        KNOWN_MAP_TARGETS,
        "the known-map policy fine-tuned towards its mode",
    ),
    "wheels": Policy(
        WHEELS,
        (
            (
                "python",
                "-m",
                "robolab.training.deep.distill",
                "--teacher",
                "pretrained:cleaner",
                "--seed",
                "{seed}",
            ),
        ),
        {
            "seed-room-a": (
                Target("mean_coverage", 0.90, True),
                Target("mean_collisions_per_minute", 1.0, False),
            ),
            "seed-office": (Target("mean_coverage", 0.80, True),),
        },
        "continuous wheel speeds, distilled from the tile policy (DAgger)",
    ),
}


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _emit(**measurement: Any) -> dict[str, Any]:
    return record("learn_cleaner", **measurement)


def _spread(values: list[float | None]) -> dict[str, Any]:
    """Median and range of the values that exist, and how many did not."""
    known = [v for v in values if v is not None]
    if not known:
        return {"median": None, "min": None, "max": None, "missing": len(values)}
    return {
        "median": statistics.median(known),
        "min": min(known),
        "max": max(known),
        "missing": len(values) - len(known),
    }


def _run_json(*argv: str) -> dict[str, Any]:
    from robolab.cli import run_json

    return run_json(*argv)


# -- baselines -------------------------------------------------------------------------------
def bench_baselines(episodes: int, layouts: list[str]) -> None:
    for layout in layouts:
        for name in BASELINES:
            _log(f"learn_cleaner: {name} on {layout}")
            start = time.perf_counter()
            result = _run_json(
                "evaluate",
                name,
                "--env",
                "robolab/Cleaner-v0",
                "--layout",
                layout,
                "--episodes",
                str(episodes),
            )
            _emit(
                measurement="baseline",
                policy=name,
                env="robolab/Cleaner-v0",
                layout=layout,
                episodes=episodes,
                wall_seconds=round(time.perf_counter() - start, 1),
                **{k: result[k] for k in FIELDS if k != "deterministic"},
            )


# -- training and evaluating the learned policies -----------------------------------------------
def _train(kind: str, seed: int, timesteps: int | None, overrides: list[str], root: str):
    """Run a policy's commands for ``seed``; the last run directory and its training cost."""
    run = None
    cpu = time.process_time()
    wall = time.perf_counter()
    for command in POLICIES[kind].commands:
        argv = [a.format(seed=seed, run=run) for a in command]
        if argv[0] == "robolab":
            argv = [*argv[1:], "--runs", root, *overrides]
            if timesteps is not None:
                argv += ["--timesteps", str(timesteps)]
            run = _run_json(*argv)["run"]
        else:
            # in this process: its CPU counts
            from robolab.training.deep.distill import main as distill_main

            out = _capture(distill_main, [*argv[3:], "--runs", root, "--json", *overrides])
            run = out["run"]
    return run, {
        "train_cpu_seconds": round(time.process_time() - cpu, 1),
        "train_wall_seconds": round(time.perf_counter() - wall, 1),
    }


def _capture(fn, argv: list[str]) -> dict[str, Any]:
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = fn(argv)
    if code != 0:
        raise RuntimeError(f"{fn.__module__} {' '.join(argv)} exited with {code}")
    return json.loads(buffer.getvalue().strip().splitlines()[-1])


def _slowest(result: dict[str, Any], layout: str) -> dict[str, Any]:
    """The slowest episode to the goal and its time over the boustrophedon follower's on the
    same episode seed (cached in this process: ``evaluate`` has just run them)."""
    from robolab.generate import load_layout
    from robolab.training.cleaning import follower_episode

    times = [m["time_to_goal"] for m in result["episode_metrics"]]
    room = load_layout(layout, seed=result["seed"])
    worst = None
    for metrics in result["episode_metrics"]:
        bous = follower_episode("boustrophedon", room, metrics["seed"], result["coverage_goal"])
        if metrics["time_to_goal"] is None or bous.time_to_goal is None:
            continue
        ratio = metrics["time_to_goal"] / bous.time_to_goal
        worst = ratio if worst is None else max(worst, ratio)
    reached = [t for t in times if t is not None]
    return {
        "max_time_to_goal": max(reached) if reached else None,
        "slowest_over_boustrophedon": worst,
        "episode_times": times,
        "episode_coverage": [round(m["coverage"], 4) for m in result["episode_metrics"]],
    }


def _runs_info(run: str) -> dict[str, Any]:
    from robolab.training import runs

    rows = runs.read_csv(Path(run) / runs.METRICS)
    config = runs.load_config(run)
    info: dict[str, Any] = {"seed": config["seed"], "init_from": config.get("init_from")}
    if rows:
        info["timesteps"] = int(rows[-1]["timesteps"])
        info["train_wall_seconds"] = round(float(rows[-1]["wall_time"]), 1)
    return info


def _run_env(run: str) -> str:
    from robolab.training import runs

    return runs.load_config(runs.policy_path(run))["env"]


def _record_learned(kind: str, run: str, info: dict, result: dict, **extra: Any) -> None:
    _emit(
        measurement="learned",
        policy=kind,
        env=POLICIES[kind].env,
        run=run,
        layout=result["layout"],
        mode="deterministic" if result["deterministic"] else "sample",
        episodes=result["episodes"],
        **extra,
        **info,
        **{k: result[k] for k in FIELDS},
        **_slowest(result, result["layout"]),
    )


def bench_saved(args: argparse.Namespace) -> None:
    """Records of saved ``robolab evaluate RUN --layout L --json`` outputs (``--evaluations``)."""
    for path in args.evaluations:
        result = json.loads(Path(path).read_text())
        run = result["policy"]
        mode = "--deterministic" if result["deterministic"] else "--sample"
        command = [
            "robolab",
            "evaluate",
            run,
            "--layout",
            result["layout"],
            "--episodes",
            str(result["episodes"]),
            mode,
        ]
        _record_learned(
            args.policy,
            run,
            _runs_info(run),
            result,
            evaluate_command=" ".join(command),
            evaluation_output=str(path),
        )


def bench_learned(args: argparse.Namespace, root: str) -> list[str]:
    """Train (or take ``--runs``) and evaluate; the runs."""
    kind = args.policy
    if args.runs:
        jobs = [(run, _runs_info(run)) for run in args.runs]
    else:
        jobs = []
        for seed in range(args.seeds):
            _log(f"learn_cleaner: training {kind} seed {seed}")
            run, cost = _train(kind, seed, args.timesteps, args.overrides, root)
            jobs.append((run, _runs_info(run) | cost))
    for run, info in jobs:
        for layout in args.layouts:
            for mode in args.modes:
                _log(f"learn_cleaner: evaluating {run} on {layout} ({mode})")
                argv = ["evaluate", run, "--layout", layout, "--episodes", str(args.episodes)]
                start = time.perf_counter()
                result = _run_json(*argv, f"--{mode}")
                _record_learned(
                    kind,
                    run,
                    info,
                    result,
                    eval_wall_seconds=round(time.perf_counter() - start, 1),
                    evaluate_command=" ".join(["robolab", *argv, f"--{mode}"]),
                )
    return [run for run, _ in jobs]


# -- training cost -----------------------------------------------------------------------------
def _gnu_time(path: Path) -> dict[str, float]:
    """CPU, wall and peak memory from ``/usr/bin/time -v``'s report."""
    text = path.read_text()

    def number(label: str) -> float:
        match = re.search(rf"{re.escape(label)}: ([\d.:]+)", text)
        if match is None:
            raise ValueError(f"{path}: no {label!r} line; is it /usr/bin/time -v's output?")
        value = match.group(1)
        if ":" in value:  # h:mm:ss or m:ss.ss
            seconds = 0.0
            for part in value.split(":"):
                seconds = seconds * 60 + float(part)
            return seconds
        return float(value)

    user = number("User time (seconds)")
    system = number("System time (seconds)")
    return {
        "cpu_seconds": round(user + system, 1),
        "user_seconds": user,
        "system_seconds": system,
        "wall_seconds": number("Elapsed (wall clock) time (h:mm:ss or m:ss)"),
        "max_rss_mb": round(number("Maximum resident set size (kbytes)") / 1024, 1),
    }


def _load(path: Path) -> dict[str, Any]:
    """The 1-minute figure of /proc/loadavg sampled during the run: mean, min, max, samples."""
    ones = [float(line.split()[1]) for line in path.read_text().splitlines() if line.strip()]
    if not ones:
        return {"samples": 0}
    return {
        "mean": round(statistics.fmean(ones), 2),
        "min": min(ones),
        "max": max(ones),
        "samples": len(ones),
    }


def _phases(path: Path) -> dict[str, Any] | None:
    for line in reversed(path.read_text().splitlines()):
        if line.startswith('{"phases"'):
            return json.loads(line)
    return None


def bench_train_cost(args: argparse.Namespace) -> None:
    if not args.runs or len(args.runs) != 1 or not args.time_log or not args.load_log:
        raise SystemExit("train-cost: give --runs RUN --time-log F --load-log F")
    run = args.runs[0]
    info = _runs_info(run)
    cost = _gnu_time(Path(args.time_log))
    phases = _phases(Path(args.phases_log)) if args.phases_log else None
    shares = None
    if phases is not None:
        total = phases["cpu_seconds"]
        shares = {k: round(v / total, 3) for k, v in phases["phases"].items()}
    _emit(
        measurement="train_cost",
        policy=args.policy,
        run=run,
        **info,
        **cost,
        timesteps_per_cpu_second=(
            round(info["timesteps"] / cost["cpu_seconds"], 1) if "timesteps" in info else None
        ),
        load_average_1min=_load(Path(args.load_log)),
        phases_cpu_seconds=None if phases is None else phases["phases"],
        phases_share=shares,
        evaluations=None if phases is None else phases["evaluations_count"],
        run_evaluations=_run_evaluations(run),
    )


def _run_evaluations(run: str) -> list[dict[str, Any]]:
    """The run's periodic evaluations (``eval.csv``, on the rooms its config evaluates on):
    timesteps, mean return and mean coverage (None where not logged)."""
    from robolab.training import runs

    def number(value: float | None) -> float | None:
        return None if value is None or math.isnan(value) else round(float(value), 4)

    return [
        {
            "timesteps": int(row["timesteps"]),
            "mean_return": number(row["mean_return"]),
            "mean_coverage": number(row.get("mean_coverage", "")),
        }
        for row in runs.read_csv(Path(run) / runs.EVAL)
    ]


# -- the profile and the batched twin --------------------------------------------------------
def bench_profile(steps: int, root: str) -> None:
    argv = [
        sys.executable,
        str(HERE / "_phases.py"),
        "train",
        "--env",
        TILES,
        "--algo",
        "ppo",
        "--seed",
        "0",
        "--timesteps",
        str(steps),
        "--runs",
        root,
        "--json",
    ]
    _log(f"learn_cleaner: profiling {' '.join(argv[2:])}")
    load = [float(Path("/proc/loadavg").read_text().split()[0])]
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, check=True, cwd=REPO)
    wall = time.perf_counter() - start
    load.append(float(Path("/proc/loadavg").read_text().split()[0]))
    trained = json.loads(done.stdout.strip().splitlines()[-1])
    phases = next(
        json.loads(line) for line in reversed(done.stderr.splitlines()) if line.startswith('{"ph')
    )
    total = phases["cpu_seconds"]
    without_imports = total - phases["phases"].get("imports", 0.0)
    _emit(
        measurement="profile",
        profiled_command="robolab " + " ".join(argv[2:]),
        timesteps=trained["timesteps"],
        cpu_seconds=total,
        wall_seconds=round(wall, 1),
        load_average_1min=load,
        timesteps_per_cpu_second=round(trained["timesteps"] / total, 1),
        timesteps_per_cpu_second_without_imports=round(trained["timesteps"] / without_imports, 1),
        phases_cpu_seconds=phases["phases"],
        phases_share={k: round(v / total, 3) for k, v in phases["phases"].items()},
    )
    _emit(measurement="twin_step", **_twin_step_split())


def _twin_step_split(steps: int = 2000) -> dict[str, Any]:
    """CPU per VecEnv step of the training envs (8 kinematic twins, random moves), and of its
    parts, each timed by wrapping its function (exclusive of the parts inside it)."""
    import numpy as np

    from robolab.envs import cleaner, cleaner_maps, coverage_maps, room
    from robolab.training.config import resolve_deep
    from robolab.training.deep.run import make_vec

    spent: dict[str, float] = {}
    stack: list[list[Any]] = []

    def timed(name, fn):
        def wrapper(*a, **k):
            stack.append([time.process_time(), 0.0])
            try:
                return fn(*a, **k)
            finally:
                start, inner = stack.pop()
                took = time.process_time() - start
                spent[name] = spent.get(name, 0.0) + took - inner
                if stack:
                    stack[-1][1] += took

        return wrapper

    patches = [
        (cleaner.CleanerEnv, "_kinematic_move", "move"),
        (cleaner.CleanerEnv, "rangefinder_readings", "rangefinders"),
        (coverage_maps.CoverageMaps, "observe", "maps_observe"),
        (coverage_maps.CoverageMaps, "add_cleaned", "maps_update"),
        (room.CoverageGrid, "sweep", "coverage_sweep"),
        (cleaner_maps.CleanerMapsEnv, "_get_obs", "observation_rest"),
        (cleaner.CleanerEnv, "_begin_episode", "new_room"),
    ]
    saved = [(cls, name, getattr(cls, name)) for cls, name, _ in patches]
    for cls, name, label in patches:
        setattr(cls, name, timed(label, getattr(cls, name)))
    try:
        venv = make_vec(resolve_deep(TILES, "ppo", seed=0), training=True)
        rng = np.random.default_rng(0)
        venv.reset()
        venv.step_wait = timed("vecenv_rest", venv.step_wait)
        start = time.process_time()
        for _ in range(steps):
            venv.step(rng.integers(0, 4, size=venv.num_envs))
        total = time.process_time() - start
        venv.close()
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)
    env_steps = steps * venv.num_envs
    return {
        "env_steps": env_steps,
        "cpu_us_per_env_step": round(1e6 * total / env_steps, 1),
        "parts_us_per_env_step": {k: round(1e6 * v / env_steps, 1) for k, v in spent.items()},
        "parts_share": {k: round(v / total, 3) for k, v in spent.items()},
    }


# -- summary -----------------------------------------------------------------------------------
_SUMMARY_FIGURES = (
    "mean_coverage",
    "min_coverage",
    "reached_fraction",
    "mean_time_to_goal",
    "max_time_to_goal",
    "time_over_exact",
    "time_over_boustrophedon",
    "slowest_over_boustrophedon",
    "mean_collisions_per_minute",
)


def _records(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def summarize(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per policy, layout and mode: the median and range over seeds of the newest ``learned``
    record of each seed, each target met or missed by the median (and by how much), and the
    training CPU of each seed's newest ``train_cost`` record."""
    newest: dict[tuple, dict[str, Any]] = {}
    costs: dict[tuple, dict[str, Any]] = {}
    for r in records:
        if r.get("measurement") == "learned":
            newest[(r["policy"], r["layout"], r["mode"], r["seed"])] = r
        elif r.get("measurement") == "train_cost":
            costs[(r["policy"], r["seed"])] = r
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for (kind, layout, mode, _), r in sorted(newest.items(), key=lambda kv: kv[0][3]):
        groups.setdefault((kind, layout, mode), []).append(r)
    summaries = []
    for (kind, layout, mode), rs in groups.items():
        spread = {k: _spread([r.get(k) for r in rs]) for k in _SUMMARY_FIGURES}
        targets = [
            t.check(spread[t.figure]["median"])
            for t in POLICIES.get(kind, Policy("", ())).targets.get(layout, ())
        ]
        summaries.append(
            {
                "policy": kind,
                "layout": layout,
                "mode": mode,
                "seeds": [r["seed"] for r in rs],
                "runs": [r["run"] for r in rs],
                "episodes": rs[0]["episodes"],
                "timesteps": _spread([r.get("timesteps") for r in rs]),
                "train_cpu_seconds": _spread(
                    [costs.get((kind, r["seed"]), {}).get("cpu_seconds") for r in rs]
                ),
                **spread,
                "targets": targets,
                "met": all(t["met"] for t in targets) if targets else None,
            }
        )
    return summaries


def bench_summary(path: Path = RESULTS / "learn_cleaner.jsonl") -> None:
    """A ``learned_summary`` line per policy, layout and mode (:func:`summarize`), for the
    results page (``make results``)."""
    for s in summarize(_records(path)):
        _emit(measurement="learned_summary", **s)


# -- plot and videos ---------------------------------------------------------------------------
def bench_plot(
    run: str | None,
    seed: int,
    figure: Path,
    layouts: list[str],
    bounce_seconds: float | None = None,
) -> None:
    from robolab.generate import load_layout
    from robolab.training.cleaning import (
        BUILTIN_SECONDS,
        evaluate_cleaning,
        follower_episode,
        plot_coverage,
    )

    bounce_seconds = bounce_seconds or BUILTIN_SECONDS
    panels = {}
    for layout in layouts:
        curves = {}
        if run is not None:
            learned = evaluate_cleaning(run, layout, 1, seed, followers=False, keep_episodes=True)
            kind = "tile moves" if _run_env(run) == TILES else "wheels"
            curves[f"learned (PPO, {kind})"] = learned["episode_objects"]
        room = load_layout(layout)
        curves["exact-walk follower"] = [follower_episode("exact", room, seed)]
        curves["boustrophedon follower"] = [follower_episode("boustrophedon", room, seed)]
        bounce = evaluate_cleaning(
            "bounce",
            layout,
            1,
            seed,
            followers=False,
            keep_episodes=True,
            max_seconds=bounce_seconds,
        )
        curves["random bounce"] = bounce["episode_objects"]
        panels[layout] = curves
    path = plot_coverage(panels, figure, title="coverage against simulated time")
    _emit(
        measurement="plot",
        path=str(path.relative_to(REPO) if path.is_relative_to(REPO) else path),
        learned_run=run,
        seed=seed,
        layouts=layouts,
        bounce_seconds=bounce_seconds,
        final_coverage={
            layout: {label: eps[0].final_coverage for label, eps in curves.items()}
            for layout, curves in panels.items()
        },
    )


def bench_videos(specs: list[str], max_steps: int | None = None) -> None:
    import imageio.v3 as iio

    for spec in specs:
        run, layout, out = spec.rsplit(":", 2)
        _log(f"learn_cleaner: rendering {run} on {layout} to {out}")
        argv = ["render", "--policy", run, "--layout", layout, "--out", out]
        if max_steps is not None:
            argv += ["--max-steps", str(max_steps)]
        stats = _run_json(*argv)
        frame = FIGURE.parent / f"{Path(out).stem}.png"  # videos stay out of git; frames in
        last = None
        for image in iio.imiter(out):
            last = image
        if last is not None:
            from robolab.fileio import atomic_path

            with atomic_path(frame) as tmp:
                iio.imwrite(tmp, last, extension=".png")
        _emit(
            measurement="video",
            run=run,
            layout=layout,
            path=out,
            frame=str(frame.relative_to(REPO)),
            frames=stats["frames"],
            returns=stats["returns"],
            coverage=stats.get("coverage"),
            max_steps=max_steps,
            deterministic=stats.get("deterministic"),
            render_command=" ".join(["robolab", *argv]),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="baselines,summary")
    parser.add_argument("--policy", default="unknown", choices=sorted(POLICIES))
    parser.add_argument("--seeds", type=int, default=3, help="training seeds 0..N-1")
    parser.add_argument("--timesteps", type=int, default=None, help="default: the config's")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    parser.add_argument("--runs", nargs="+", default=None, help="evaluate these run directories")
    parser.add_argument(
        "--evaluations", nargs="+", default=[], help="learned: saved evaluate --json outputs"
    )
    parser.add_argument("--modes", default=",".join(MODES), help="deterministic, sample")
    parser.add_argument("--time-log", default=None, help="train-cost: /usr/bin/time -v output")
    parser.add_argument("--load-log", default=None, help="train-cost: loadavg samples")
    parser.add_argument("--phases-log", default=None, help="train-cost: _phases.py's output")
    parser.add_argument("--profile-steps", type=int, default=20_000)
    parser.add_argument("--plot-run", default=None, help="the learned run of the plot")
    parser.add_argument("--video", nargs="+", default=[], help="RUN:LAYOUT:FILE to render")
    parser.add_argument("--video-steps", type=int, default=None, help="video: steps per episode")
    parser.add_argument("--root", default=None, help="where new runs go (default: a temp dir)")
    parser.add_argument("--figure", default=str(FIGURE), help="where the plot goes")
    parser.add_argument("--layouts", default=",".join(LAYOUTS), help="test layouts")
    parser.add_argument("--plot-layouts", default=",".join(PLOT_LAYOUTS))
    parser.add_argument(
        "--bounce-seconds", type=float, default=None, help="plot: random bounce's sim time"
    )
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="training settings")
    add_arguments(parser)
    args = parser.parse_args()
    args.layouts = args.layouts.split(",")
    args.modes = args.modes.split(",")
    groups = ("baselines", "learned", "train-cost", "profile", "summary", "plot", "video")
    chosen = args.only.split(",")
    unknown = set(chosen) - set(groups)
    if unknown:
        parser.error(f"unknown groups {sorted(unknown)}; choose from {', '.join(groups)}")
    if set(args.modes) - set(MODES):
        parser.error(f"--modes are {', '.join(MODES)}")
    root = args.root or tempfile.mkdtemp(prefix="robolab-bench-learn-cleaner-")
    if "baselines" in chosen:
        bench_baselines(args.episodes, args.layouts)
    learned: list[str] = []
    if "learned" in chosen:
        if args.evaluations:
            bench_saved(args)
        else:
            learned = bench_learned(args, root)
    if "train-cost" in chosen:
        bench_train_cost(args)
    if "profile" in chosen:
        bench_profile(args.profile_steps, root)
    if "summary" in chosen:
        bench_summary()
    if "plot" in chosen:
        bench_plot(
            args.plot_run or (learned[0] if learned else None),
            0,
            Path(args.figure),
            args.plot_layouts.split(","),
            args.bounce_seconds,
        )
    if "video" in chosen:
        bench_videos(args.video, args.video_steps)


if __name__ == "__main__":
    main()
