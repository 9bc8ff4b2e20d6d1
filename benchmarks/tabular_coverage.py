"""GridRoom coverage with the shipped defaults, one JSON object per measurement.

``gridroom_coverage_run``: per room (``seed-room-a``, ``seed-room-b``) and seed, the run that
``robolab train --env robolab/GridRoom-v0 --algo q-learning env_kwargs.layout=ROOM
env_kwargs.task=coverage`` makes (the same :func:`robolab.training.config.resolve` and
:func:`robolab.training.tabular.loop.train_tabular`), then:

* ``run_greedy_moves``: the moves of the run's greedy walk as ``robolab evaluate RUN
  --episodes 1 --json`` reports them (``mean_length``; the same ``load_policy`` and
  ``evaluate``), against the exact optimum of :func:`robolab.planning.exact_coverage`;
* ``best_greedy_moves``: the shortest greedy walk of the run's periodic evaluations
  (``eval.csv``), and the first evaluated episode and training seconds at which the greedy
  walk was within 1.1x and at the optimum (to the evaluation period, 10 episodes; seconds
  are wall time from ``eval.csv``, so on a shared machine read them with
  ``train_cpu_seconds``, the process time of the whole run).

Target: ``run_greedy_moves`` at most 1.1x the optimum in every room and seed.

Run: ``python benchmarks/tabular_coverage.py [--seeds 3]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from _record import add_arguments, record

import robolab  # noqa: F401
from robolab import planning
from robolab.layouts import get_layout
from robolab.training import runs
from robolab.training.config import resolve
from robolab.training.evaluate import evaluate
from robolab.training.policies import load_policy
from robolab.training.tabular.loop import train_tabular

ROOMS = ("seed-room-a", "seed-room-b")
TARGET = 1.1


def _moves(n_tiles: int, mean_return: float, reward_move: float, reward_revisit: float) -> int:
    """Moves of a completed walk without bumps from its return: n - 1 new tiles, one
    completing move worth 1, the rest revisits."""
    revisits = (mean_return - 1.0 - (n_tiles - 1) * reward_move) / reward_revisit
    return round(n_tiles + revisits)


def bench(room: str, seed: int, root: str) -> None:
    optimum = planning.exact_coverage(room).moves
    n_tiles = len(get_layout(room).free_tiles)
    overrides = {"env_kwargs": {"layout": room, "task": "coverage"}}
    config = resolve("robolab/GridRoom-v0", "q-learning", overrides=overrides, seed=seed)
    start, cpu = time.perf_counter(), time.process_time()
    result = train_tabular(config, runs_root=root, progress=False)
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    env, policy = load_policy(result.run)
    walk = evaluate(env, policy, 1, seed=0)
    first_within = first_optimal = best = None
    for row in runs.read_csv(result.run / runs.EVAL):
        if row["success_rate"] < 1.0:
            continue
        moves = _moves(n_tiles, row["mean_return"], -0.05, -0.25)
        best = moves if best is None else min(best, moves)
        if first_within is None and moves <= TARGET * optimum:
            first_within = (int(row["episode"]), row["wall_time"])
        if first_optimal is None and moves == optimum:
            first_optimal = (int(row["episode"]), row["wall_time"])
    moves = int(walk["mean_length"]) if walk["success_rate"] == 1.0 else None
    record(
        "tabular_coverage",
        measurement="gridroom_coverage_run",
        layout=room,
        seed=seed,
        algo=config.algo,
        observation=config.env_kwargs["observation"],
        planning=config.planning,
        episodes=result.episodes,
        timesteps=result.timesteps,
        train_seconds=round(seconds, 1),
        train_cpu_seconds=round(cpu, 1),
        run_greedy_moves=moves,
        best_greedy_moves=best,
        optimum_moves=optimum,
        ratio=None if moves is None else round(moves / optimum, 3),
        within_target_at_episode=None if first_within is None else first_within[0],
        within_target_at_seconds=None if first_within is None else first_within[1],
        optimal_at_episode=None if first_optimal is None else first_optimal[0],
        optimal_at_seconds=None if first_optimal is None else first_optimal[1],
        target=f"<= {TARGET}",
        met=moves is not None and moves <= TARGET * optimum,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1 per room")
    add_arguments(parser)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as root:
        for room in ROOMS:
            for seed in range(args.seeds):
                bench(room, seed, root)


if __name__ == "__main__":
    main()
