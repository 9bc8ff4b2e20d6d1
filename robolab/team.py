"""Teams of robots as PettingZoo environments: ``make_team(env_id, **kwargs)``.

Team envs are PettingZoo ``ParallelEnv`` s (all robots act at once), not Gymnasium envs, so
they have their own small registry. ``import robolab`` does not import PettingZoo; this module
does when an env is made.
"""

from __future__ import annotations

import difflib
import importlib
from typing import Any

__all__ = ["TEAM_ENVS", "aec", "make_team", "team_env_id"]

# id -> "module:class"; ids are also accepted with the "robolab/" prefix.
TEAM_ENVS: dict[str, str] = {
    "TeamGrid-v0": "robolab.envs.team_grid:TeamGridEnv",
    "TeamCleaner-v0": "robolab.envs.team_cleaner:TeamCleanerEnv",
}
_PREFIX = "robolab/"


def team_env_id(env_id: str) -> str | None:
    """The registry id of ``env_id`` (with or without ``robolab/``), or None if it is not one."""
    if not isinstance(env_id, str):
        return None
    name = env_id[len(_PREFIX) :] if env_id.startswith(_PREFIX) else env_id
    return name if name in TEAM_ENVS else None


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
