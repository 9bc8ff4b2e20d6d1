"""The team of cleaners: one JSON object per measurement, in groups (``--only``).

``team_plan``: :func:`robolab.planning.team_coverage` (what ``robolab plan --layout L
--robots k --json`` runs) for k = 1, 2, 3 on seed-room-a and seed-office with a 120 s limit:
makespan, proven lower bound, gap, whether optimal, wall and CPU seconds, and the speedup
over one robot (the single-robot optimum over the team's makespan) against the ideal k.

``team_q_learning``: independent Q-learning on the grid twin, the run that ``robolab train
--env robolab/TeamGrid-v0 --algo q-learning env_kwargs.robots=2 env_kwargs.layout=seed-room-a``
makes (the same :func:`robolab.training.config.resolve` and trainer), evaluated as ``robolab evaluate
RUN --json`` does (:func:`robolab.training.tabular.team.evaluate_team_run`): the greedy team's
makespan and coverage against the exact team makespan.

Wall seconds on a shared machine mislead: each line also has ``cpu_seconds`` (process time).

* ``team_follower``: the team walk follower (:class:`robolab.controllers.TeamWalkFollower`)
  driving k = 1, 2, 3 MuJoCo robots of ``TeamCleanerEnv`` along the team walks
  (:func:`robolab.controllers.team_walks`) on seed-office: simulated time to 95 % coverage,
  robot-robot collisions (target 0), all collisions, waits resolved by stepping aside, the
  walks' moves, and the speedup over one robot against the ideal k;
* ``team_learned`` (``--run RUN``): a team run's shared policy against the team follower and
  2 random-bounce robots on the run's own env settings: coverage, time to 95 %, collisions.

* ``team_tiles`` (``--only zeroshot``): the tile team (``robolab/TeamCleanerTiles-v0`` in
  MuJoCo, 2 robots) with the shipped single cleaner's policy on every robot, zero-shot, on
  ``--rooms``: coverage, time to 95 %, robot collisions over ``--episodes`` seeded episodes
  (the policy samples, seeded); with ``--run`` a TeamCleanerTiles run's policy the same way;
* ``team_baseline`` (``--only baselines``): the team follower and 2 random-bounce robots on
  ``TeamCleanerEnv`` (300 s episodes) on ``--rooms``, for the same table.

Run: ``python benchmarks/team.py [--only plan,learn,follower] [--rooms ...] [--robots 1 2 3]
[--seeds 1] [--layout seed-office] [--run RUN --episodes 3]`` (``--run``: a TeamCleaner run
to measure against the follower and random bounce).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from typing import Any

from _record import add_arguments, record

from robolab import planning
from robolab.controllers import TeamWalkFollower
from robolab.envs.team_cleaner import TeamCleanerEnv
from robolab.team import team_episode
from robolab.training.config import resolve
from robolab.training.tabular.team import evaluate_team_run, train_team_tabular

ROOMS = ("seed-room-a", "seed-office")
TIME_LIMIT = 120.0
# The follower's walks (team_walks' plan) under a wall-clock limit that a loaded machine
# meets: past team_walks' 120 s the plan falls back to longer walks (258 moves for one robot
# on seed-office instead of 144), and the follower's figures with it.
FOLLOWER_PLAN_SECONDS = 600.0
# The baselines' episodes on the wheel-speed team: 300 s of 0.05 s control steps.
BASELINE_STEPS = 6000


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
            record(
                "team",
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
        record(
            "team",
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


def physics_follower(layout: str, robots: int, seed: int = 0) -> dict[str, Any]:
    """One team follower episode to 95 % coverage (or 8000 steps, 400 s)."""
    env = TeamCleanerEnv(robots=robots, layout=layout, max_steps=8000)
    plan = planning.team_coverage(
        env.layout.without_push_tiles(), robots, time_limit=FOLLOWER_PLAN_SECONDS
    )
    walks = tuple(tuple(map(tuple, w)) for w in plan.walks)  # as team_walks gives them
    follower = TeamWalkFollower(env, walks)
    start = time.process_time()
    result = team_episode(env, follower, seed)
    return {
        "benchmark": "team_follower",
        "layout": env.layout.name,
        "robots": robots,
        "walk_moves": [len(w) - 1 for w in walks],
        "plan_optimal": plan.optimal,
        "plan_gap": round(plan.gap, 4),
        "time_to_95_s": result["time_to_95"],
        "coverage": round(result["coverage"], 4),
        "robot_collisions": result["robot_collisions"],
        "collisions": result["collisions"],
        "step_asides": follower.detours,
        "cpu_s": round(time.process_time() - start, 2),
    }


def physics_followers(layout: str = "seed-office", ks: tuple[int, ...] = (1, 2, 3)) -> None:
    one = None
    for k in ks:
        line = physics_follower(layout, k)
        if k == 1:
            one = line["time_to_95_s"]
        if one and line["time_to_95_s"]:
            line["speedup"] = round(one / line["time_to_95_s"], 3)
            line["ideal_speedup"] = k
        record("team", **line)


def _team_record(name: str, resolved: Any, episodes: int, seed: int) -> dict[str, Any]:
    """``robolab evaluate``'s figures of a resolved team policy over ``episodes`` seeded
    episodes (:func:`robolab.training.tasks.evaluate_policy`): what a table row needs."""
    from robolab.training.tasks import evaluate_policy

    start = time.process_time()
    result = evaluate_policy(resolved, episodes, seed)
    times = [r["time_to_95"] for r in result["episode_metrics"]]
    mean_t95 = result["mean_time_to_95"]
    return {
        "policy": name,
        "env": result["env"],
        "layout": result["layout"],
        "robots": result["robots"],
        "episodes": episodes,
        "mean_seconds": round(result["mean_seconds"], 2),
        "mean_coverage": round(result["mean_coverage"], 4),
        "time_to_95_s": times,
        "mean_time_to_95_s": None if mean_t95 is None else round(mean_t95, 2),
        "reached_95": result["reached_95"],
        "robot_collisions": result["robot_collisions"],
        "collisions": result["collisions"],
        "mean_team_return": round(result["mean_team_return"], 2),
        "cpu_s": round(time.process_time() - start, 1),
    }


def team_baselines(
    layout: str, robots: int, episodes: int, seed: int = 0, max_steps: int = BASELINE_STEPS
) -> None:
    """The team follower and ``robots`` random-bounce robots on the wheel-speed team
    (``robolab/TeamCleaner-v0``, ``max_steps`` control steps of 0.05 s)."""
    from robolab.training.policies import resolve

    room = {"robots": robots, "max_steps": max_steps}
    for name, n in (("exact", 1), ("bounce", episodes)):  # the follower: only reset noise
        resolved = resolve(name, "robolab/TeamCleaner-v0", layout=layout, env_kwargs=room)
        label = "follower" if name == "exact" else name
        record(
            "team",
            benchmark="team_baseline",
            max_steps=max_steps,
            **_team_record(label, resolved, n, seed),
        )


def tile_team(
    layout: str, robots: int, episodes: int, seed: int = 0, run: str | None = None
) -> None:
    """The tile team (``robolab/TeamCleanerTiles-v0``, MuJoCo) driven by a run's policy on
    every robot; without ``run`` the shipped single cleaner (``pretrained:cleaner``,
    zero-shot: trained alone, never with a teammate)."""
    from robolab.training.policies import resolve

    source = run or "pretrained:cleaner"
    name = "learned" if run else "zero_shot"
    resolved = resolve(
        source, "robolab/TeamCleanerTiles-v0", layout=layout, env_kwargs={"robots": robots}
    )
    record(
        "team",
        benchmark="team_tiles",
        source=source,
        **_team_record(name, resolved, episodes, seed),
    )


def physics_learned(run: str, episodes: int = 3, seed: int = 0) -> None:
    """A team run against the team follower and random-bounce robots, on the run's env (a
    TeamCleanerTiles run: on seed-room-a and seed-office, the baselines on TeamCleanerEnv)."""
    from robolab.training import runs
    from robolab.training.policies import resolve

    config = runs.load_config(run)
    if config["env"].endswith("TeamCleanerTiles-v0"):
        robots = int((config.get("env_kwargs") or {}).get("robots", 2))
        for layout in ROOMS:
            tile_team(layout, robots, episodes, seed, run=run)
        return
    own = dict(config.get("env_kwargs") or {})
    if config.get("max_episode_steps"):
        own["max_steps"] = config["max_episode_steps"]
    for name, resolved in (
        ("learned", resolve(run, which="final")),
        ("follower", resolve("exact", config["env"], env_kwargs=own)),
        ("bounce", resolve("bounce", config["env"], env_kwargs=own)),
    ):
        record(
            "team",
            benchmark="team_learned",
            run=str(run),
            **_team_record(name, resolved, episodes, seed),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only",
        default="plan,learn,follower",
        help="groups: plan, learn, follower, zeroshot, baselines",
    )
    parser.add_argument("--seeds", type=int, default=1, help="learn: training seeds")
    parser.add_argument("--rooms", nargs="+", default=list(ROOMS), help="plan: layouts")
    parser.add_argument("--robots", nargs="+", type=int, default=[1, 2, 3], help="team sizes")
    parser.add_argument("--layout", default="seed-office", help="follower: the layout")
    parser.add_argument("--run", default=None, help="a TeamCleaner run directory to measure too")
    parser.add_argument("--episodes", type=int, default=3, help="--run, zeroshot: episodes")
    add_arguments(parser)
    args = parser.parse_args()
    groups = set(args.only.split(",")) - {""}  # --only "" --run RUN: the run alone
    known = {"plan", "learn", "follower", "zeroshot", "baselines"}
    unknown = groups - known
    if unknown:
        parser.error(
            f"unknown --only groups {sorted(unknown)}; choose from {', '.join(sorted(known))}"
        )
    if "plan" in groups:
        bench_plans(args.rooms, args.robots)
    if "learn" in groups:
        bench_learning(args.seeds)
    if "follower" in groups:
        physics_followers(args.layout, tuple(args.robots))
    if "zeroshot" in groups:
        for room in args.rooms:
            tile_team(room, 2, args.episodes)
    if "baselines" in groups:
        for room in args.rooms:
            team_baselines(room, 2, args.episodes)
    if args.run:
        physics_learned(args.run, args.episodes)


if __name__ == "__main__":
    main()
