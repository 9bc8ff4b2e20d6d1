"""The team of cleaners, grid part (issue 13): one JSON object per measurement.

``team_plan``: :func:`robolab.planning.team_coverage` (what ``robolab plan --layout L
--robots k --json`` runs) for k = 1, 2, 3 on seed-room-a and seed-office with a 120 s limit:
makespan, proven lower bound, gap, whether optimal, wall and CPU seconds, and the speedup
over one robot (the single-robot optimum over the team's makespan) against the ideal k.

``team_q_learning``: independent Q-learning on the grid twin, the run that ``robolab train
--env robolab/TeamGrid-v0 --algo q-learning env_kwargs.robots=2 env_kwargs.layout=seed-room-a``
makes (the same :func:`training.config.resolve` and trainer), evaluated as ``robolab evaluate
RUN --json`` does (:func:`training.team_tabular.evaluate_team_run`): the greedy team's
makespan and coverage against the exact team makespan.

Wall seconds on a shared machine mislead: each line also has ``cpu_seconds`` (process time).

Run: ``python benchmarks/team.py [--plan-only | --learn-only] [--seeds 1]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from robolab import planning
from training.config import resolve
from training.team_tabular import evaluate_team_run, train_team_tabular

ROOMS = ("seed-room-a", "seed-office")
TIME_LIMIT = 120.0


def _emit(**record: object) -> None:
    print(json.dumps(record), flush=True)


def bench_plans(rooms: list[str], team_sizes: list[int]) -> dict[tuple[str, int], int]:
    makespans = {}
    for room in rooms:
        for k in team_sizes:
            start, cpu = time.perf_counter(), time.process_time()
            plan = planning.team_coverage(room, k, time_limit=TIME_LIMIT)
            seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
            # Speedup over one robot: against the single-robot optimum each plan computes.
            single = plan.certificate["single_robot_moves"]
            makespans[room, k] = plan.makespan
            _emit(
                bench="team_plan",
                layout=room,
                robots=k,
                makespan=plan.makespan,
                lower_bound=plan.lower_bound,
                optimal=plan.optimal,
                gap=round(plan.gap, 4),
                method=plan.method,
                walk_moves=[len(w) - 1 for w in plan.walks],
                seconds=round(seconds, 2),
                cpu_seconds=round(cpu, 2),
                time_limit=TIME_LIMIT,
                single_robot_moves=plan.certificate["single_robot_moves"],
                speedup=round(single / plan.makespan, 3) if plan.makespan else None,
                ideal_speedup=k,
                within_time_limit=seconds <= TIME_LIMIT + 1.0,
            )
    return makespans


def bench_learning(seeds: int) -> None:
    for seed in range(seeds):
        overrides = {"env_kwargs": {"robots": 2, "layout": "seed-room-a"}}
        config = resolve("robolab/TeamGrid-v0", "q-learning", overrides=overrides, seed=seed)
        with tempfile.TemporaryDirectory() as root:
            start, cpu = time.perf_counter(), time.process_time()
            result = train_team_tabular(config, runs_root=root, progress=False)
            seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
            ev = evaluate_team_run(result.run, seed=0, time_limit=TIME_LIMIT)
        _emit(
            bench="team_q_learning",
            layout="seed-room-a",
            robots=2,
            seed=seed,
            episodes=result.episodes,
            timesteps=result.timesteps,
            finished=ev["finished"],
            coverage=round(ev["coverage"], 4),
            makespan=ev["makespan"],
            best_eval_episode=(result.best_eval or {}).get("episode"),
            plan_makespan=ev["plan_makespan"],
            plan_lower_bound=ev["plan_lower_bound"],
            plan_optimal=ev["plan_optimal"],
            makespan_ratio=None if ev["makespan_ratio"] is None else round(ev["makespan_ratio"], 3),
            train_seconds=round(seconds, 1),
            train_cpu_seconds=round(cpu, 1),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan-only", action="store_true")
    parser.add_argument("--learn-only", action="store_true")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--rooms", nargs="+", default=list(ROOMS))
    parser.add_argument("--robots", nargs="+", type=int, default=[1, 2, 3])
    args = parser.parse_args()
    if not args.learn_only:
        bench_plans(args.rooms, args.robots)
    if not args.plan_only:
        bench_learning(args.seeds)


if __name__ == "__main__":
    main()
