"""Deep RL targets: what ``robolab train`` + ``robolab evaluate`` hand back, one JSON object each.

Per seed, the benchmark runs the CLI itself, in this process:
``robolab train --env ENV --algo ALGO --seed S --timesteps BUDGET --runs ROOT --json`` (the
config of ``training/configs/deep/``, no overrides), then
``robolab evaluate RUN --episodes 20 --json``, which scores the run's best policy
(``best_model.zip``) on evaluate's own episode seeds (0..19; the run chose its best on other
seeds, 10,000 on). It prints that score, the first timestep at which the run's own periodic
evaluation reached the bar, and the wall seconds, then a summary per target: the seeds
whose evaluate score reaches the bar, the median and spread.

* ``ppo`` and ``dqn`` on ``robolab/CartPole-v0``: >= 475 after 50,000 timesteps;
* ``ppo`` and ``sac`` on ``robolab/CartPoleContinuous-v0``: >= 475 after 50,000;
* ``sac`` on ``robolab/CartPoleSwingup-v0``: after 100,000 timesteps (stretch target >= 700);
* ``ppo`` on ``robolab/Cleaner-v0`` (seed-room-a): mean coverage and the time the learned
  policy needs, against the boustrophedon follower (target: coverage >= 0.90, time <= 1.5x,
  training under 20 minutes).

Choose with ``--only cartpole,continuous,swingup,cleaner`` and ``--algos ppo,sac``.
Run: ``python benchmarks/deep.py --only continuous --algos ppo --seeds 5``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from _record import add_arguments, record

from robolab.cli import run_json
from robolab.training import runs

TARGETS = {
    "cartpole": [
        ("robolab/CartPole-v0", "ppo", 50_000, 475.0),
        ("robolab/CartPole-v0", "dqn", 50_000, 475.0),
    ],
    "continuous": [
        ("robolab/CartPoleContinuous-v0", "ppo", 50_000, 475.0),
        ("robolab/CartPoleContinuous-v0", "sac", 50_000, 475.0),
    ],
    "swingup": [("robolab/CartPoleSwingup-v0", "sac", 100_000, 700.0)],
}
EVALUATE_EPISODES = 20


def _spread(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "min": None, "max": None}
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def train_and_evaluate(
    env_id: str, algo: str, seed: int, budget: int, root: str, episodes: int
) -> tuple[dict[str, Any], dict[str, Any], float]:
    start = time.perf_counter()
    trained = run_json(
        "train",
        "--env",
        env_id,
        "--algo",
        algo,
        "--seed",
        str(seed),
        "--timesteps",
        str(budget),
        "--runs",
        root,
    )
    seconds = time.perf_counter() - start
    evaluated = run_json("evaluate", trained["run"], "--episodes", str(episodes))
    return trained, evaluated, seconds


def bench_target(env_id: str, algo: str, budget: int, bar: float, seeds: range, root: str) -> None:
    scores, reached_steps = [], []
    for seed in seeds:
        trained, evaluated, seconds = train_and_evaluate(
            env_id, algo, seed, budget, root, EVALUATE_EPISODES
        )
        evals = runs.read_csv(Path(trained["run"]) / runs.EVAL)
        hit = next((e for e in evals if e["mean_return"] >= bar), None)
        scores.append(evaluated["mean_return"])
        if hit is not None:
            reached_steps.append(hit["timesteps"])
        record(
            "deep",
            measurement="seed",
            env=env_id,
            algo=algo,
            seed=seed,
            bar=bar,
            budget_timesteps=budget,
            evaluate_episodes=EVALUATE_EPISODES,
            evaluate_mean_return=evaluated["mean_return"],
            evaluate_std_return=evaluated["std_return"],
            run_eval_reached_bar_at=None if hit is None else int(hit["timesteps"]),
            run_best_eval_return=max((e["mean_return"] for e in evals), default=None),
            train_seconds=round(seconds, 1),
        )
    record(
        "deep",
        measurement="target",
        env=env_id,
        algo=algo,
        bar=bar,
        budget_timesteps=budget,
        seeds=list(seeds),
        seeds_meeting_bar=sum(s >= bar for s in scores),
        evaluate_mean_return=_spread(scores),
        run_eval_reached_bar_at=_spread(reached_steps),
        met=all(s >= bar for s in scores),
    )


def bench_cleaner(seeds: int, root: str, minutes: float) -> None:
    import gymnasium as gym

    from robolab.controllers import builtin_policy
    from robolab.training.evaluate import evaluate

    env = gym.make("robolab/Cleaner-v0")
    follower = evaluate(env, builtin_policy("boustrophedon", env), 1)
    for seed in range(seeds):
        trained, learned, seconds = train_and_evaluate(
            "robolab/Cleaner-v0", "ppo", seed, 1_000_000, root, 5
        )
        time_ratio = learned["mean_length"] / follower["mean_length"]
        record(
            "deep",
            measurement="cleaner",
            algo="ppo",
            seed=seed,
            timesteps=trained["timesteps"],
            train_seconds=round(seconds, 1),
            mean_coverage=learned.get("mean_coverage"),
            success_rate=learned["success_rate"],
            mean_steps=learned["mean_length"],
            boustrophedon_steps=follower["mean_length"],
            time_over_boustrophedon=round(time_ratio, 3),
            met=bool(
                (learned.get("mean_coverage") or 0) >= 0.9
                and time_ratio <= 1.5
                and seconds <= minutes * 60
            ),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="cartpole,continuous,swingup,cleaner")
    parser.add_argument("--algos", default=None, help="only these algorithms, e.g. ppo")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--first-seed", type=int, default=0, help="seeds FIRST..FIRST+N-1")
    parser.add_argument("--swingup-seeds", type=int, default=1)
    parser.add_argument(
        "--runs", default=None, help="where the runs go (default: a temporary directory)"
    )
    add_arguments(parser)
    args = parser.parse_args()
    root = args.runs or tempfile.mkdtemp(prefix="robolab-bench-deep-")
    chosen = args.only.split(",")
    algos = None if args.algos is None else set(args.algos.split(","))
    for name in ("cartpole", "continuous", "swingup"):
        if name in chosen:
            for env_id, algo, budget, bar in TARGETS[name]:
                if algos is None or algo in algos:
                    n = args.swingup_seeds if name == "swingup" else args.seeds
                    seeds = range(args.first_seed, args.first_seed + n)
                    bench_target(env_id, algo, budget, bar, seeds, root)
    if "cleaner" in chosen and (algos is None or "ppo" in algos):
        bench_cleaner(1, root, minutes=20)


if __name__ == "__main__":
    main()
