"""Deep RL targets (issue 5), one JSON object per measurement, all in this process.

For each target, per seed: the timesteps and wall seconds until the deterministic
evaluation (10 episodes every 2,500 timesteps) reaches the bar, then the median and spread
over the seeds:

* ``ppo`` and ``dqn`` on ``robolab/CartPole-v0``: mean return >= 475 within 50,000 timesteps;
* ``sac`` and ``ppo`` on ``robolab/CartPoleContinuous-v0``: >= 475 within 50,000;
* ``sac`` on ``robolab/CartPoleSwingup-v0``: the best evaluation return within 100,000
  timesteps (stretch target >= 700 of 1000);
* ``ppo`` on ``robolab/Cleaner-v0`` (seed-room-a): mean coverage and the time the learned
  policy needs, against the boustrophedon follower (target: coverage >= 0.90, time <= 1.5x,
  training under 20 minutes).

The hyperparameters are those of ``training/configs/deep/``. Choose targets with
``--only cartpole,continuous,swingup,cleaner``. Run: ``python benchmarks/deep.py``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

import robolab  # noqa: F401
from training import runs
from training.deep import resolve_deep, train_deep

TARGETS = {
    "cartpole": [
        ("robolab/CartPole-v0", "ppo", 50_000, 475.0),
        ("robolab/CartPole-v0", "dqn", 50_000, 475.0),
    ],
    "continuous": [
        ("robolab/CartPoleContinuous-v0", "sac", 50_000, 475.0),
        ("robolab/CartPoleContinuous-v0", "ppo", 50_000, 475.0),
    ],
    "swingup": [("robolab/CartPoleSwingup-v0", "sac", 100_000, 700.0)],
}


def _emit(**record: object) -> None:
    print(json.dumps(record), flush=True)


def _spread(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "min": None, "max": None}
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def bench_target(
    env_id: str, algo: str, budget: int, bar: float, seeds: int, root: str, stop_at_bar: bool
) -> None:
    reached_steps, reached_seconds, best_returns = [], [], []
    for seed in range(seeds):
        overrides = {"eval_freq": 2500, "eval_episodes": 10, "checkpoint_freq": 0}
        if stop_at_bar:
            overrides["target_return"] = bar
        config = resolve_deep(env_id, algo, overrides=overrides, seed=seed, n_timesteps=budget)
        start = time.perf_counter()
        result = train_deep(config, runs_root=root, progress=False)
        seconds = time.perf_counter() - start
        evals = runs.read_csv(result.run / runs.EVAL)
        hit = next((e for e in evals if e["mean_return"] >= bar), None)
        best = max((e["mean_return"] for e in evals), default=None)
        best_returns.append(best)
        if hit is not None:
            reached_steps.append(hit["timesteps"])
            reached_seconds.append(hit["wall_time"])
        _emit(
            benchmark="deep",
            measurement="seed",
            env=env_id,
            algo=algo,
            seed=seed,
            bar=bar,
            budget_timesteps=budget,
            reached_at_timesteps=None if hit is None else int(hit["timesteps"]),
            reached_at_seconds=None if hit is None else hit["wall_time"],
            best_eval_return=best,
            train_seconds=round(seconds, 1),
        )
    _emit(
        benchmark="deep",
        measurement="target",
        env=env_id,
        algo=algo,
        bar=bar,
        budget_timesteps=budget,
        seeds=seeds,
        seeds_reaching_bar=len(reached_steps),
        timesteps=_spread(reached_steps),
        seconds=_spread(reached_seconds),
        best_eval_return=_spread([b for b in best_returns if b is not None]),
        met=len(reached_steps) == seeds,
    )


def bench_cleaner(seeds: int, root: str, minutes: float) -> None:
    import gymnasium as gym

    from robolab.controllers import builtin_policy
    from training.deep import DeepPolicy
    from training.policies import evaluate

    env = gym.make("robolab/Cleaner-v0")
    follower = evaluate(env, builtin_policy("boustrophedon", env), 1)
    for seed in range(seeds):
        config = resolve_deep(
            "robolab/Cleaner-v0",
            "ppo",
            overrides={"eval_freq": 50_000, "eval_episodes": 2, "checkpoint_freq": 0},
            seed=seed,
        )
        start = time.perf_counter()
        result = train_deep(config, runs_root=root, progress=False)
        seconds = time.perf_counter() - start
        learned = evaluate(gym.make("robolab/Cleaner-v0"), DeepPolicy(result.run), 5, seed=10_000)
        time_ratio = learned["mean_length"] / follower["mean_length"]
        _emit(
            benchmark="deep",
            measurement="cleaner",
            algo="ppo",
            seed=seed,
            timesteps=result.timesteps,
            train_seconds=round(seconds, 1),
            mean_coverage=learned.get("mean_coverage"),
            success_rate=learned["success_rate"],
            mean_steps=learned["mean_length"],
            boustrophedon_steps=follower["mean_length"],
            time_over_boustrophedon=round(time_ratio, 3),
            met=bool(
                learned.get("mean_coverage", 0) >= 0.9
                and time_ratio <= 1.5
                and seconds <= minutes * 60
            ),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="cartpole,continuous,swingup,cleaner")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--swingup-seeds", type=int, default=1)
    parser.add_argument(
        "--runs", default=None, help="where the runs go (default: a temporary directory)"
    )
    args = parser.parse_args()
    root = args.runs or tempfile.mkdtemp(prefix="robolab-bench-deep-")
    chosen = args.only.split(",")
    for name in ("cartpole", "continuous", "swingup"):
        if name in chosen:
            for env_id, algo, budget, bar in TARGETS[name]:
                seeds = args.swingup_seeds if name == "swingup" else args.seeds
                bench_target(env_id, algo, budget, bar, seeds, root, stop_at_bar=name != "swingup")
    if "cleaner" in chosen:
        bench_cleaner(1, root, minutes=20)


if __name__ == "__main__":
    main()
