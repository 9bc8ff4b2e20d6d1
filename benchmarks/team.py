"""The team of cleaners (issue 13): one JSON object per measurement.

Physics part (this file's ``physics_*`` functions; the plan lines are the team planner's):

* ``team_follower``: the team walk follower (:class:`robolab.controllers.TeamWalkFollower`)
  driving k = 1, 2, 3 MuJoCo robots of ``TeamCleanerEnv`` along the team walks
  (:func:`robolab.controllers.team_walks`) on seed-office: simulated time to 95 % coverage,
  robot-robot collisions (target 0), all collisions, waits resolved by stepping aside, the
  walks' moves, and the speedup over one robot against the ideal k;
* ``team_learned`` (``--run RUN``): a team run's shared policy against the team follower and
  2 random-bounce robots on the run's own env settings: coverage, time to 95 %, collisions.

Run: ``python benchmarks/team.py [--robots 1 2 3] [--layout seed-office] [--run RUN]``.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from robolab.controllers import TeamBounce, TeamWalkFollower, team_walks
from robolab.envs.team_cleaner import TeamCleanerEnv, team_episode


def emit(record: dict[str, Any]) -> None:
    print(json.dumps(record), flush=True)


def physics_follower(layout: str, robots: int, seed: int = 0) -> dict[str, Any]:
    """One team follower episode to 95 % coverage (or 8000 steps, 400 s)."""
    env = TeamCleanerEnv(robots=robots, layout=layout, max_steps=8000)
    walks = team_walks(env.layout, robots)
    follower = TeamWalkFollower(env, walks)
    start = time.process_time()
    result = team_episode(env, follower, seed)
    return {
        "benchmark": "team_follower",
        "layout": env.layout.name,
        "robots": robots,
        "walk_moves": [len(w) - 1 for w in walks],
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
        record = physics_follower(layout, k)
        if k == 1:
            one = record["time_to_95_s"]
        if one and record["time_to_95_s"]:
            record["speedup"] = round(one / record["time_to_95_s"], 3)
            record["ideal_speedup"] = k
        emit(record)


def physics_learned(run: str, episodes: int = 3, seed: int = 0) -> None:
    """A team run against the team follower and random-bounce robots, on the run's env."""
    from training import runs
    from training.deep import TeamPolicy, make_team_env
    from training.policies import DeepPolicy

    config = runs.load_config(run)
    env = make_team_env(config["env"], **(config.get("env_kwargs") or {}))
    policies = {
        "learned": TeamPolicy(DeepPolicy(run, which="final", seed=seed)),
        "follower": TeamWalkFollower(env, team_walks(env.layout, env.robots)),
        "bounce": TeamBounce(env, seed),
    }
    for name, policy in policies.items():
        rows = [team_episode(env, policy, seed + e) for e in range(episodes)]
        times = [r["time_to_95"] for r in rows]
        emit(
            {
                "benchmark": "team_learned",
                "policy": name,
                "run": str(run),
                "layout": env.layout.name,
                "robots": env.robots,
                "episodes": episodes,
                "mean_seconds": round(sum(r["seconds"] for r in rows) / episodes, 2),
                "mean_coverage": round(sum(r["coverage"] for r in rows) / episodes, 4),
                "time_to_95_s": times,
                "robot_collisions": sum(r["robot_collisions"] for r in rows),
                "collisions": sum(r["collisions"] for r in rows),
                "mean_team_return": round(sum(r["team_return"] for r in rows) / episodes, 2),
            }
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layout", default="seed-office")
    parser.add_argument(
        "--robots", type=int, nargs="*", default=[1, 2, 3], help="team sizes (none: skip)"
    )
    parser.add_argument("--run", default=None, help="a team run directory to measure too")
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args()
    physics_followers(args.layout, tuple(args.robots))
    if args.run:
        physics_learned(args.run, args.episodes)


if __name__ == "__main__":
    main()
