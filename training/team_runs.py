"""Team runs: the env of a team run's config, its policy for the whole team, and a
video of it, for either kind of team run.

A team run is an ordinary run directory whose ``env`` is a team id (:mod:`robolab.team`):
independent tabular learners on ``robolab/TeamGrid-v0`` (:mod:`training.team_tabular`, one
table per robot) or parameter-shared PPO on ``robolab/TeamCleaner-v0`` (:mod:`training.deep`,
one SB3 model for every robot). ``robolab evaluate``, ``render`` and ``report`` reach both
through here; :func:`evaluate_team` scores a team policy over episodes (a team PPO run's
periodic evaluations, ``eval.csv``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robolab.team import make_team, team_episode
from training import runs
from training.config import DEEP_ALGOS, ConfigError

__all__ = ["evaluate_team", "make_team_env", "record_team_video", "team_run_policy"]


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


def team_run_policy(
    run: str | Path, env: Any, which: str = "best", seed: int = 0, *, trust_pickles: bool = False
):
    """The team policy of a team run acting in ``env`` (observations dict -> actions dict):
    its tables' greedy actions (a tabular run) or its shared model for every robot (deep,
    read as :class:`training.policies.DeepPolicy` reads it: code-free unless ``trust_pickles``)."""
    config = runs.load_config(run)
    if config.get("algo") in DEEP_ALGOS:
        from training.deep import TeamPolicy
        from training.policies import DeepPolicy

        return TeamPolicy(
            DeepPolicy(Path(run), which=which, seed=seed, trust_pickles=trust_pickles)
        )
    from training.team_tabular import load_team_agents

    return GreedyTeam(env, load_team_agents(run, which, trust_pickles=trust_pickles)[1])


def record_team_video(
    env: Any,
    policy: Any,
    out: str | Path,
    *,
    episodes: int = 1,
    seed: int = 0,
    overlay: bool = True,
    label: str = "",
    max_steps: int | None = None,
) -> dict[str, Any]:
    """``episodes`` of a team policy in ``env`` (made with ``render_mode="rgb_array"``) into a
    video: each robot's trail in its colour. Returns the file, frames and each episode's
    figures (:func:`robolab.team.team_episode`)."""
    from robolab.render import VideoWriter, overlay_text

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    frames, rows = 0, []
    robots = len(env.possible_agents)
    with VideoWriter(out, fps=env.metadata["render_fps"]) as writer:

        def emit(frame: np.ndarray, step: int, team_return: float, coverage: float) -> None:
            nonlocal frames
            if overlay:
                head = f"{label}  " if label else ""
                frame = overlay_text(
                    frame,
                    [
                        f"{head}{robots} robots  step {step}",
                        f"coverage {coverage:.2f}  return {team_return:.1f}",
                    ],
                )
            writer.write(frame)
            frames += 1

        for e in range(episodes):
            rows.append(team_episode(env, policy, seed + e, on_frame=emit, max_steps=max_steps))
    return {
        "path": str(out),
        "frames": frames,
        "coverage": rows[-1]["coverage"],
        "returns": [r["team_return"] for r in rows],
        "episodes": rows,
    }
