"""The learned cleaner: what ``robolab train`` + ``robolab evaluate --layout`` hand back.

One JSON object per measurement on stdout and in ``benchmarks/results/learn_cleaner.jsonl``
(progress on stderr), in groups (``--only``):

* ``baselines``: the exact-walk follower, the boustrophedon follower and random bounce in
  ``robolab/Cleaner-v0`` on each test layout (seed-room-a, seed-room-b, seed-room-wind,
  seed-office): ``robolab evaluate POLICY --env robolab/Cleaner-v0 --layout L --episodes N
  --json`` (coverage, time to 95 %, collisions per minute, ratios to the followers).
* ``learned``: PPO on ``robolab/CleanerTiles-v0`` per seed, trained on generated rooms (the
  config's ``env_kwargs.layout=random``) and, with the same budget, on seed-room-a alone
  (``env_kwargs.layout=seed-room-a``): ``robolab train --env robolab/CleanerTiles-v0 --algo
  ppo --seed S [--timesteps T] [overrides] --json`` (its wall time), then ``robolab evaluate
  RUN --layout L --episodes N --json`` on each test layout (in MuJoCo, never the run's
  kinematic training twin). ``--runs DIR...`` evaluates given runs instead of training (their
  train time: the wall time of the last episode in ``metrics.csv``). Then a
  ``learned_summary`` line per training rooms and layout: the median and range over seeds,
  and the targets: trained on generated rooms
  within 3,000,000 timesteps and 45 minutes, on seed-room-a coverage >= 0.95 and time to 95 %
  <= 1.0x boustrophedon (stretch <= 1.2x exact), elsewhere coverage >= 0.90 within the step
  limit.
* ``plot``: coverage against simulated time on seed-room-a and seed-office for a learned run
  (the first of ``learned``, or ``--plot-run``) against the exact and boustrophedon followers
  and random bounce: ``benchmarks/figures/cleaner_coverage.png``.

Built-in policies run until the goal, the end of their walk, or ``BUILTIN_SECONDS`` (1280 s)
of simulated time (``training/cleaning.py``).

Run: ``python benchmarks/learn_cleaner.py`` (3 seeds, the config's budget), or a smoke test
``python benchmarks/learn_cleaner.py --seeds 1 --timesteps 2000 --episodes 1 --figure
/tmp/coverage.png n_envs=2 max_episode_steps=40`` (the last override also shortens the
evaluations: a run is evaluated with its own step limit).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _record import add_arguments, record

from robolab.cli import run_json

ENV = "robolab/CleanerTiles-v0"
LAYOUTS = ("seed-room-a", "seed-room-b", "seed-room-wind", "seed-office")
BASELINES = ("exact", "boustrophedon", "bounce")
TRAINING_ROOMS = {"generated": [], "seed-room-a": ["env_kwargs.layout=seed-room-a"]}
BUDGET_TIMESTEPS, BUDGET_MINUTES = 3_000_000, 45.0
FIGURE = Path(__file__).resolve().parent / "figures" / "cleaner_coverage.png"
PLOT_LAYOUTS = ("seed-room-a", "seed-office")
# what a record keeps of `robolab evaluate --layout --json`
FIELDS = (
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


def _emit(**measurement: object) -> None:
    record("learn_cleaner", **measurement)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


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


def _evaluate(policy: str, layout: str, episodes: int, *env: str) -> dict[str, Any]:
    result = run_json("evaluate", policy, *env, "--layout", layout, "--episodes", str(episodes))
    return {k: result[k] for k in FIELDS}


def bench_baselines(episodes: int, layouts: list[str]) -> None:
    for layout in layouts:
        for name in BASELINES:
            _log(f"learn_cleaner: {name} on {layout}")
            start = time.perf_counter()
            result = _evaluate(name, layout, episodes, "--env", "robolab/Cleaner-v0")
            _emit(
                measurement="baseline",
                policy=name,
                env="robolab/Cleaner-v0",
                layout=layout,
                episodes=episodes,
                coverage_goal=0.95,
                wall_seconds=round(time.perf_counter() - start, 1),
                **result,
            )


def _train(seed: int, rooms: str, timesteps: int | None, overrides: list[str], root: str):
    argv = ["train", "--env", ENV, "--algo", "ppo", "--seed", str(seed), "--runs", root]
    if timesteps is not None:
        argv += ["--timesteps", str(timesteps)]
    start = time.perf_counter()
    trained = run_json(*argv, *overrides, *TRAINING_ROOMS[rooms])
    return trained, time.perf_counter() - start


def _trained_on(run: str) -> str:
    from robolab.training import runs

    layout = str((runs.load_config(run).get("env_kwargs") or {}).get("layout", "seed-room-a"))
    return "generated" if layout.startswith("random") else layout


def bench_learned(args: argparse.Namespace, root: str) -> list[str]:
    """Train (or take ``--runs``) and evaluate; the generated-rooms runs, for the plot."""
    jobs: list[tuple[str, int | None, str, dict[str, Any]]] = []  # rooms, seed, run, training
    if args.runs:
        from robolab.training import runs

        for run in args.runs:
            config = runs.load_config(run)
            rows = runs.read_csv(Path(run) / runs.METRICS)  # the run's own clock
            info = {}
            if rows:
                info = {
                    "timesteps": int(rows[-1]["timesteps"]),
                    "train_seconds": round(float(rows[-1]["wall_time"]), 1),
                }
            jobs.append((_trained_on(run), config["seed"], run, info))
    else:
        for seed in range(args.seeds):
            for rooms in TRAINING_ROOMS:
                _log(f"learn_cleaner: training PPO seed {seed} on {rooms} rooms")
                trained, seconds = _train(seed, rooms, args.timesteps, args.overrides, root)
                info = {"timesteps": trained["timesteps"], "train_seconds": round(seconds, 1)}
                jobs.append((rooms, seed, trained["run"], info))
    table: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for rooms, seed, run, info in jobs:
        for layout in args.layouts:
            _log(f"learn_cleaner: evaluating {run} on {layout}")
            result = _evaluate(run, layout, args.episodes)
            record = {"trained_on": rooms, "seed": seed, "run": run, "layout": layout, **info}
            table.setdefault((rooms, layout), []).append(record | result)
            _emit(
                measurement="learned",
                env=ENV,
                algo="ppo",
                episodes=args.episodes,
                **record,
                **result,
            )
    for (rooms, layout), records in table.items():
        summary = {
            key: _spread([r[key] for r in records])
            for key in (
                "mean_coverage",
                "mean_time_to_goal",
                "time_over_exact",
                "time_over_boustrophedon",
                "mean_collisions_per_minute",
            )
        }
        trained = [r for r in records if "timesteps" in r]
        coverage = summary["mean_coverage"]["median"]
        ratio = summary["time_over_boustrophedon"]["median"]
        stretch = summary["time_over_exact"]["median"]
        in_budget = bool(trained) and all(
            r["timesteps"] <= BUDGET_TIMESTEPS and r["train_seconds"] <= 60 * BUDGET_MINUTES
            for r in trained
        )
        target: dict[str, Any] = {}
        if rooms == "generated" and layout == "seed-room-a":
            target = {
                "target": "coverage >= 0.95 and time <= 1.0x boustrophedon (stretch <= 1.2x exact)",
                "met": bool(coverage >= 0.95 and ratio is not None and ratio <= 1.0),
                "stretch_met": stretch is not None and stretch <= 1.2,
            }
        elif rooms == "generated":
            target = {"target": "coverage >= 0.90", "met": coverage >= 0.90}
        _emit(
            measurement="learned_summary",
            env=ENV,
            algo="ppo",
            trained_on=rooms,
            layout=layout,
            seeds=[r["seed"] for r in records],
            episodes=args.episodes,
            train_seconds=_spread([r.get("train_seconds") for r in records]),
            timesteps=_spread([r.get("timesteps") for r in records]),
            within_budget=in_budget if trained else None,
            **summary,
            **target,
        )
    return [run for rooms, _, run, _ in jobs if rooms == "generated"]


def bench_plot(
    run: str | None,
    seed: int,
    figure: Path = FIGURE,
    layouts: list[str] | None = None,
    bounce_seconds: float | None = None,
) -> None:
    from robolab.training.cleaning import (
        BUILTIN_SECONDS,
        evaluate_cleaning,
        follower_episode,
        plot_coverage,
    )

    layouts = list(PLOT_LAYOUTS) if layouts is None else layouts
    panels = {}
    for layout in layouts:
        curves = {}
        if run is not None:
            learned = evaluate_cleaning(run, layout, 1, seed, followers=False, keep_episodes=True)
            curves["learned (PPO, tile moves)"] = learned["episode_objects"]
        from robolab.generate import load_layout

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
            max_seconds=bounce_seconds or BUILTIN_SECONDS,
        )
        curves["random bounce"] = bounce["episode_objects"]
        panels[layout] = curves
    path = plot_coverage(panels, figure, title="coverage against simulated time")
    _emit(
        measurement="plot",
        path=str(path),
        learned_run=run,
        seed=seed,
        layouts=layouts,
        bounce_seconds=bounce_seconds or BUILTIN_SECONDS,
        final_coverage={
            layout: {label: eps[0].final_coverage for label, eps in curves.items()}
            for layout, curves in panels.items()
        },
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="baselines,learned,plot")
    parser.add_argument("--seeds", type=int, default=3, help="training seeds 0..N-1")
    parser.add_argument("--timesteps", type=int, default=None, help="default: the config's")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--runs", nargs="+", default=None, help="evaluate these run directories")
    parser.add_argument("--plot-run", default=None, help="the learned run of the plot")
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
    chosen = args.only.split(",")
    unknown = set(chosen) - {"baselines", "learned", "plot"}
    if unknown:
        parser.error(f"unknown groups {sorted(unknown)}; choose from baselines, learned, plot")
    root = args.root or tempfile.mkdtemp(prefix="robolab-bench-learn-cleaner-")
    learned: list[str] = []
    if "baselines" in chosen:
        bench_baselines(args.episodes, args.layouts)
    if "learned" in chosen:
        learned = bench_learned(args, root)
    if "plot" in chosen:
        bench_plot(
            args.plot_run or (learned[0] if learned else None),
            0,
            Path(args.figure),
            args.plot_layouts.split(","),
            args.bounce_seconds,
        )


if __name__ == "__main__":
    main()
