"""Team runs: the env of a team run's config, its policy for the whole team, and a
video of it, for either kind of team run.

A team run is an ordinary run directory whose ``env`` is a team id (:mod:`robolab.team`):
independent tabular learners on ``robolab/TeamGrid-v0`` (:mod:`robolab.training.tabular.team`, one
table per robot) or parameter-shared PPO on ``robolab/TeamCleaner-v0`` (:mod:`robolab.training.deep.run`,
one SB3 model for every robot). ``robolab evaluate``, ``render`` and ``report`` reach both
through here; :func:`evaluate_team` scores a team policy over episodes (a team PPO run's
periodic evaluations, ``eval.csv``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from robolab.team import make_team, team_episode
from robolab.training.config import ConfigError

__all__ = ["GreedyTeam", "evaluate_team", "make_team_env"]


def make_team_env(config: dict[str, Any], **extra: Any):
    """The team env of a run's config: its ``env_kwargs`` with ``extra`` over them; the run's
    ``max_episode_steps`` is the team's ``max_steps`` (both, and different, is a ConfigError).
    Arguments the env does not take are a ConfigError."""
    kwargs = dict(config.get("env_kwargs") or {})
    steps = kwargs.pop("max_episode_steps", None) or config.get("max_episode_steps")
    if steps:
        if kwargs.get("max_steps", steps) != steps:
            raise ConfigError(
                f"{config['env']}: max_episode_steps={steps} and env_kwargs.max_steps="
                f"{kwargs['max_steps']} both set the team's time limit; set max_episode_steps only"
            )
        kwargs["max_steps"] = steps
    kwargs.update(extra)
    try:
        return make_team(config["env"], **kwargs)
    except TypeError as err:
        raise ConfigError(f"{config['env']}: {err}") from None


def evaluate_team(env: Any, policy: Any, seeds: Sequence[int]) -> dict[str, Any]:
    """One episode of a team policy (observations dict -> actions dict) in the team env
    ``env`` per seed (:func:`robolab.team.team_episode`), summed up in ``eval.csv``'s terms:
    ``mean_return``, ``std_return`` (of the team's return: the sum of the robots' rewards of an
    episode), ``success_rate`` (the fraction of episodes whose coverage reached the env's
    ``coverage_goal``; None for an env without one), ``mean_coverage`` (the team's coverage at
    the episode's end), and ``episodes``, ``steps`` (team steps played), ``returns``."""
    if not seeds:
        raise ValueError("evaluate_team needs at least one seed")
    rows = [team_episode(env, policy, int(seed)) for seed in seeds]
    returns = [float(r["team_return"]) for r in rows]
    coverage = [float(r["coverage"]) for r in rows]
    goal = getattr(getattr(env, "unwrapped", env), "coverage_goal", None)
    return {
        "episodes": len(rows),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "success_rate": None if goal is None else float(np.mean([c >= goal for c in coverage])),
        "mean_coverage": float(np.mean(coverage)),
        "steps": int(sum(r["steps"] for r in rows)),
        "returns": returns,
    }


class GreedyTeam:
    """Every robot's greedy action from its own table: observations dict -> actions dict."""

    def __init__(self, env: Any, agents: list[Any]) -> None:
        self.names = list(env.possible_agents)
        self.agents = agents

    def __call__(self, observations: dict[str, Any]) -> dict[str, int]:
        return {a: self.agents[self.names.index(a)].greedy(int(o)) for a, o in observations.items()}
