"""Tabular learning targets, one JSON object per measurement, all in this process.

* ``cartpole_q_learning``: per seed (0..4), what a user gets from the Training guide's command,
  ``robolab train --env robolab/CartPole-v0 --algo q-learning --episodes 1000 --seed S``
  followed by ``robolab evaluate RUN --episodes 100``, run through ``robolab.cli.main``
  itself: the greedy mean return over 100 episodes of the policy the run hands back (its
  best by periodic evaluation), the episode of that best evaluation, training and
  evaluation steps, and wall seconds. A summary line follows. Target: >= 475 on every seed.
* ``gridroom_coverage``: on ``seed-room-a`` and ``seed-room-b``, the moves of the best
  greedy walk plain Q-learning finds with the ``frontier`` observation (a baseline; the
  coverage defaults, Dyna on the visited mask, are measured by ``tabular_coverage.py``),
  against the exact optimum of :func:`robolab.planning.exact_coverage`. Target: at most 1.1x.
* ``gridroom_wind``: on ``seed-room-wind`` (push tiles push with probability 0.5), the
  learned policy's mean moves over 100 episodes, against the optimum of the same room
  without push tiles.
* ``bandit_testbed``: seconds for the 10-armed testbed (5 agents x 2000 runs x 1000 plays).

Run: ``python benchmarks/tabular.py`` (or ``make bench``); ``--only cartpole`` for one part.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401
from robolab import planning
from robolab.cli import run_json
from robolab.layouts import get_layout
from robolab.training.bandits import run_testbed
from robolab.training.config import resolve
from robolab.training.tabular.discretize import make_run_env
from robolab.training.tabular.loop import make_tabular_agent, run_episode

TARGET = 475.0


def bench_cartpole(seeds: int, runs_root: Path) -> None:
    figures = []
    for seed in range(seeds):
        start = time.perf_counter()
        # The Training guide's command, word for word (plus where runs go and --json).
        train = run_json(
            "train",
            "--env",
            "robolab/CartPole-v0",
            "--algo",
            "q-learning",
            "--episodes",
            "1000",
            "--seed",
            str(seed),
            "--runs",
            str(runs_root),
        )
        train_seconds = time.perf_counter() - start
        start = time.perf_counter()
        result = run_json("evaluate", train["run"], "--episodes", "100")
        eval_seconds = time.perf_counter() - start
        best = train["best_eval"] or {}
        figures.append(result["mean_return"])
        record(
            "tabular",
            measurement="cartpole_q_learning",
            robolab_command=f"robolab train --env robolab/CartPole-v0 --algo q-learning --episodes 1000 "
            f"--seed {seed}; robolab evaluate RUN --episodes 100",
            seed=seed,
            greedy_mean_return_100=result["mean_return"],
            greedy_std_return_100=round(result["std_return"], 3),
            success_rate=result["success_rate"],
            policy_file=Path(result["policy_file"]).name,
            best_eval_episode=best.get("episode"),
            best_eval_mean_return=best.get("mean_return"),
            train_episodes=train["episodes"],
            train_steps=train["timesteps"],
            selection_eval_steps=train["eval_timesteps"],
            train_seconds=round(train_seconds, 2),
            evaluate_seconds=round(eval_seconds, 2),
            target=f">= {TARGET:g}",
            met=result["mean_return"] >= TARGET,
        )
    record(
        "tabular",
        measurement="cartpole_q_learning_summary",
        seeds=list(range(seeds)),
        greedy_mean_return_100=figures,
        minimum=min(figures),
        target=f">= {TARGET:g} on every seed",
        met=all(f >= TARGET for f in figures),
    )


def _greedy_moves(env: gym.Env, agent, seed: int) -> int | None:
    obs, _ = env.reset(seed=seed)
    moves, done = 0, False
    while not done:
        obs, _, terminated, truncated, _ = env.step(agent.greedy(obs))
        moves += 1
        done = terminated or truncated
    return moves if terminated else None


def _learn_grid(layout: str, episodes: int, seed: int, push_prob: float = 0.5):
    # The frontier baseline: plain Q-learning with the maze's settings, not the coverage
    # task's defaults (Dyna on the visited mask: benchmarks/tabular_coverage.py).
    overrides = {
        "env_kwargs": {
            "layout": layout,
            "task": "coverage",
            "observation": "frontier",
            "push_prob": push_prob,
        },
        "planning": "none",
        "alpha": 0.5,
        "q_init": 0.0,
        "epsilon": 1.0,
        "epsilon_end": 0.01,
        "epsilon_schedule": "exponential",
        "epsilon_decay": 0.999,
        "max_episode_steps": 300,
    }
    config = resolve(
        "robolab/GridRoom-v0", "q-learning", overrides=overrides, episodes=episodes, seed=seed
    )
    env = make_run_env(config.to_dict())
    env.reset(seed=seed)
    agent = make_tabular_agent(config, env.observation_space.n, env.action_space.n)
    best, best_table, start = None, None, time.perf_counter()
    for episode in range(1, episodes + 1):
        run_episode(env, agent)
        if episode % 250 == 0:
            moves = _greedy_moves(env, agent, seed=episode)
            if moves is not None and (best is None or moves < best):
                best, best_table = moves, agent.Q.to_arrays()["values"].copy()
    return config, env, agent, best, best_table, time.perf_counter() - start


def bench_gridroom(episodes: int, seed: int) -> None:
    for layout in ("seed-room-a", "seed-room-b"):
        _, _, _, best, _, seconds = _learn_grid(layout, episodes, seed)
        optimum = planning.exact_coverage(layout).moves
        ratio = None if best is None else best / optimum
        record(
            "tabular",
            measurement="gridroom_coverage",
            layout=layout,
            algo="q-learning",
            observation="frontier",
            episodes=episodes,
            learned_greedy_moves=best,
            optimum_moves=optimum,
            ratio=None if ratio is None else round(ratio, 3),
            train_seconds=round(seconds, 1),
            target="<= 1.1",
            met=ratio is not None and ratio <= 1.1,
        )
    config, env, agent, best, table, seconds = _learn_grid("seed-room-wind", episodes, seed)
    if table is not None:
        agent.Q.load_arrays({"values": table})
    moves = [
        m for m in (_greedy_moves(env, agent, seed=10**6 + i) for i in range(100)) if m is not None
    ]
    optimum = planning.exact_coverage(get_layout("seed-room-wind").without_push_tiles()).moves
    record(
        "tabular",
        measurement="gridroom_wind",
        layout="seed-room-wind",
        push_prob=0.5,
        episodes=episodes,
        completed_episodes=len(moves),
        mean_moves=None if not moves else round(float(np.mean(moves)), 2),
        calm_optimum_moves=optimum,
        ratio=None if not moves else round(float(np.mean(moves)) / optimum, 3),
        train_seconds=round(seconds, 1),
    )


def bench_bandits(seed: int) -> None:
    start = time.perf_counter()
    result = run_testbed(seed=seed)
    seconds = time.perf_counter() - start
    record(
        "tabular",
        measurement="bandit_testbed",
        agents=list(result),
        runs=2000,
        plays=1000,
        seconds=round(seconds, 2),
        final_average_reward={
            k: round(float(v["average_reward"][-1]), 4) for k, v in result.items()
        },
        final_optimal_action={
            k: round(float(v["optimal_action"][-1]), 4) for k, v in result.items()
        },
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--grid-episodes", type=int, default=12000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--runs", default=None, help="keep the cart-pole runs here (default: a temp dir)"
    )
    parser.add_argument(
        "--only", choices=("bandits", "cartpole", "gridroom"), default=None, help="one part"
    )
    add_arguments(parser)
    args = parser.parse_args()
    if args.only in (None, "bandits"):
        bench_bandits(args.seed)
    if args.only in (None, "cartpole"):
        with tempfile.TemporaryDirectory(prefix="robolab-bench-") as tmp:
            bench_cartpole(args.seeds, Path(args.runs or tmp))
    if args.only in (None, "gridroom"):
        bench_gridroom(args.grid_episodes, args.seed)


if __name__ == "__main__":
    main()
