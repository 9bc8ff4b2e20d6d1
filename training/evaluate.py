"""Episodes of a policy in an env, and what they score: return, length, success.

The lowest layer of evaluation: every learner's periodic evaluation and ``robolab evaluate``
play their episodes here (:func:`play`), each from ``env.reset(seed=seed + i)``.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

__all__ = ["Episode", "episode_success", "evaluate", "play"]


def episode_success(env: gym.Env, terminated: bool, truncated: bool) -> bool | None:
    """Whether an episode succeeded: balance survives to the time limit; the cleaner and the
    grid finish their task; the swing-up has no success criterion (None)."""
    raw = env.unwrapped
    if raw.__class__.__name__ == "CartPoleEnv":
        return (truncated and not terminated) if raw.task == "balance" else None
    return bool(terminated)


class Episode(NamedTuple):
    """One episode of :func:`play`: its return, its steps and how it ended."""

    total: float
    steps: int
    terminated: bool
    truncated: bool
    info: dict[str, Any]  # of the last step


def play(env: gym.Env, policy: Any, episodes: int, seed: int = 0) -> Iterator[Episode]:
    """``episodes`` episodes of ``policy`` in ``env``, the i-th from ``env.reset(seed=seed + i)``
    (a policy with a ``reset`` method is reset before each)."""
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        if hasattr(policy, "reset"):
            policy.reset()
        total, steps, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            steps += 1
            done = terminated or truncated
        yield Episode(total, steps, bool(terminated), bool(truncated), info)


def evaluate(env: gym.Env, policy: Any, episodes: int, seed: int = 0) -> dict[str, Any]:
    """Run ``episodes`` episodes (:func:`play`); mean and standard deviation of the return,
    success rate, and, for the cleaner, mean coverage."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    returns, lengths, successes, coverage = [], [], [], []
    for episode in play(env, policy, episodes, seed):
        returns.append(episode.total)
        lengths.append(episode.steps)
        successes.append(episode_success(env, episode.terminated, episode.truncated))
        if "coverage" in episode.info:
            coverage.append(float(episode.info["coverage"]))
    out: dict[str, Any] = {
        "episodes": episodes,
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean(lengths)),
        "success_rate": None if successes[0] is None else float(np.mean(successes)),
    }
    if coverage:
        out["mean_coverage"] = float(np.mean(coverage))
    out["returns"] = returns
    return out
