"""Teams of robots as PettingZoo environments: ``make_team(env_id, **kwargs)``.

Team envs are PettingZoo ``ParallelEnv`` s (all robots act at once), not Gymnasium envs, so
they have their own small registry. ``import robolab`` does not import PettingZoo; this module
does when an env is made.
"""

from __future__ import annotations

import difflib
import importlib
from pathlib import Path
from typing import Any

import numpy as np

from robolab.registry import ENV_IDS

__all__ = [
    "SINGLE_ROBOT_ENVS",
    "TEAM_ENVS",
    "TeamPolicy",
    "aec",
    "check_env_id",
    "check_env_kwargs",
    "env_arguments",
    "env_class",
    "make_team",
    "record_team_video",
    "single_robot_env",
    "team_env_id",
    "team_episode",
    "unknown_env_message",
]

# id -> "module:class"; ids are also accepted with the "robolab/" prefix.
TEAM_ENVS: dict[str, str] = {
    "TeamGrid-v0": "robolab.envs.team_grid:TeamGridEnv",
    "TeamCleaner-v0": "robolab.envs.team_cleaner:TeamCleanerEnv",
    # The team on tile moves with CleanerTiles-v0's maps: its single policy drives every robot.
    "TeamCleanerTiles-v0": "robolab.envs.team_tiles:TeamCleanerTilesEnv",
}
_PREFIX = "robolab/"
# A team env whose every robot acts in exactly a single-robot env's spaces: a policy trained
# on that env (e.g. models/pretrained/cleaner) drives every robot of the team unchanged.
SINGLE_ROBOT_ENVS: dict[str, str] = {"TeamCleanerTiles-v0": "robolab/CleanerTiles-v0"}


def team_env_id(env_id: str) -> str | None:
    """The registry id of ``env_id`` (with or without ``robolab/``), or None if it is not one."""
    if not isinstance(env_id, str):
        return None
    name = env_id[len(_PREFIX) :] if env_id.startswith(_PREFIX) else env_id
    return name if name in TEAM_ENVS else None


def single_robot_env(env_id: str) -> str | None:
    """The Gymnasium id whose policies drive every robot of team env ``env_id``, or None."""
    name = team_env_id(env_id)
    return None if name is None else SINGLE_ROBOT_ENVS.get(name)


def _known_ids() -> list[str]:
    return list(ENV_IDS) + [_PREFIX + k for k in TEAM_ENVS]


def unknown_env_message(env_id: Any) -> str:
    """The one-line error for an id that is neither a Gymnasium nor a team env, with the
    nearest of both kinds ("did you mean ...?") and the list of robolab's ids."""
    known = _known_ids()
    near = difflib.get_close_matches(str(env_id), known, n=1, cutoff=0.5)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return f"unknown env {env_id!r}{hint}; robolab's envs are: {', '.join(known)}"


def check_env_id(env_id: Any) -> str:
    """What ``env_id`` names: ``"team"`` (a PettingZoo team env of :data:`TEAM_ENVS`, made by
    :func:`make_team`) or ``"gym"`` (an id in Gymnasium's registry, made by ``gymnasium.make``).

    The one place that tells the two apart: ``robolab train``, ``evaluate``, ``render``,
    ``report`` and ``sweep`` all ask here. Anything else is a ValueError naming the nearest id
    of either kind.
    """
    if team_env_id(env_id) is not None:
        return "team"
    if isinstance(env_id, str):
        import gymnasium as gym

        if env_id in gym.registry:
            return "gym"
    raise ValueError(unknown_env_message(env_id))


def env_class(env_id: str) -> Any:
    """The class (or factory) that makes ``env_id``, a Gymnasium or a team id."""
    if check_env_id(env_id) == "team":
        entry: Any = TEAM_ENVS[team_env_id(env_id)]  # type: ignore[index]
    else:
        import gymnasium as gym

        entry = gym.registry[env_id].entry_point
    if isinstance(entry, str):
        module, _, name = entry.partition(":")
        entry = getattr(importlib.import_module(module), name)
    return entry


def env_arguments(env_id: str) -> list[str] | None:
    """The keyword arguments env ``env_id`` takes (None: any)."""
    from robolab.checks import accepted_arguments

    return accepted_arguments(env_class(env_id))


# What the makers take besides an env's own arguments: gymnasium.make's time limit (a run's
# team env takes it as its max_steps, robolab.training.team_runs.make_team_env).
MAKE_ARGUMENTS = ("max_episode_steps",)


def check_env_kwargs(env_id: str, kwargs: Any, setting: str = "env_kwargs") -> None:
    """A ValueError naming ``setting`` unless ``kwargs`` are arguments that ``env_id``'s
    constructor takes, or :data:`MAKE_ARGUMENTS` (the nearest name for one that is not)."""
    from robolab.checks import check_kwargs

    try:
        check_kwargs(env_class(env_id), kwargs, env_id, also=MAKE_ARGUMENTS)
    except ValueError as err:
        raise ValueError(f"{setting}: {err}") from None


def make_team(env_id: str, **kwargs: Any):
    """The team env ``env_id`` (e.g. ``"TeamGrid-v0"`` or ``"robolab/TeamGrid-v0"``) built with
    ``kwargs``: a ``pettingzoo.ParallelEnv``. An unknown id is a ValueError with the nearest."""
    name = team_env_id(env_id)
    if name is None:
        known = list(TEAM_ENVS) + [_PREFIX + k for k in TEAM_ENVS]
        near = difflib.get_close_matches(str(env_id), known, n=1, cutoff=0.5)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ValueError(f"unknown team env {env_id!r}; {hint}team envs: {', '.join(TEAM_ENVS)}")
    module, cls = TEAM_ENVS[name].split(":")
    try:
        found = importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name != module:
            raise  # a dependency is missing: its own message says which
        raise RuntimeError(f"{name} is registered but {module} is not in this install") from None
    return getattr(found, cls)(**kwargs)


def aec(env):
    """The AEC (one robot at a time) form of a parallel team env, by PettingZoo's own conversion."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(env)


def team_episode(
    env: Any,
    policy: Any,
    seed: int,
    *,
    on_frame: Any = None,
    max_steps: int | None = None,
    milestone: float = 0.95,
) -> dict[str, Any]:
    """One episode of a team policy (observations dict -> actions dict, with an optional
    ``reset()``) in a team env: what the team reached. ``on_frame(frame, step, team_return,
    coverage)`` gets every rendered frame (``render_mode="rgb_array"``).

    Returns ``steps``, ``coverage`` (the team's, from ``infos``), ``steps_to_<milestone>``
    (the first step with coverage >= ``milestone``, else None) and ``team_return``; an env
    with a control step ``dt`` (TeamCleaner) adds ``seconds`` and ``time_to_<milestone>`` in
    simulated seconds (from its ``clock`` if it has one: TeamCleanerTiles' steps are moves), and one with ``collision_counts()`` its ``robot_collisions`` (each
    contact once) and ``collisions``.
    """
    if hasattr(policy, "reset"):
        policy.reset()
    obs, infos = env.reset(seed=seed)
    coverage = max((float(i["coverage"]) for i in infos.values()), default=0.0)
    team_return, steps, reached = 0.0, 0, None
    # A team whose steps take different times (tile moves) keeps its own clock.
    clock = (lambda: env.clock) if hasattr(env, "clock") else None
    reached_at = None
    if on_frame is not None:
        on_frame(env.render(), steps, team_return, coverage)
    while env.agents and (max_steps is None or steps < max_steps):
        obs, rewards, _, _, infos = env.step(policy(obs))
        steps += 1
        team_return += float(sum(rewards.values()))
        coverage = max((float(i["coverage"]) for i in infos.values()), default=coverage)
        if reached is None and coverage >= milestone:
            reached = steps
            reached_at = None if clock is None else clock()
        if on_frame is not None:
            on_frame(env.render(), steps, team_return, coverage)
    percent = round(100 * milestone)
    out: dict[str, Any] = {"steps": steps}
    dt = getattr(env, "dt", None)
    if clock is not None:
        out["seconds"] = round(clock(), 3)
    elif dt is not None:
        out["seconds"] = round(steps * dt, 3)
    out["coverage"] = coverage
    if clock is not None:
        out[f"time_to_{percent}"] = None if reached_at is None else round(reached_at, 3)
    elif dt is not None:
        out[f"time_to_{percent}"] = None if reached is None else round(reached * dt, 3)
    out[f"steps_to_{percent}"] = reached
    if hasattr(env, "collision_counts"):
        out["robot_collisions"], out["collisions"] = env.collision_counts()
    out["team_return"] = team_return
    return out


class TeamPolicy:
    """A policy for one robot (``obs -> action``, e.g. a deep run's) acting for every robot
    of a team: observations dict -> actions dict, the robots' observations in one batch."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def reset(self) -> None:
        pass

    def __call__(self, observations: dict[str, Any]) -> dict[str, Any]:
        agents = list(observations)
        if not agents:
            return {}
        first = observations[agents[0]]
        if isinstance(first, dict):  # a Dict observation (the maps): one batch per key
            batch: Any = {k: np.stack([observations[a][k] for a in agents]) for k in first}
        else:
            batch = np.stack([observations[a] for a in agents])
        actions = self.policy(batch)
        return {a: np.asarray(actions[i]) for i, a in enumerate(agents)}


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
