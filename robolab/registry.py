"""robolab's Gymnasium ids, and the old ids that stay for a release as deprecated aliases.

Each id follows Gymnasium's versioning: a version is a revision of one env, so every env
has a name of its own starting at ``-v0``. Two ids that once named other envs under the same
name (``robolab/Cleaner-v1``, the maps env, beside ``robolab/Cleaner-v0``, the vector env;
``robolab/CleanerTiles-v1`` without a v0) are aliases until robolab 0.3: making one warns
(``FutureWarning``, which users see) and makes the env its new id names, with that id's time
limit and settings. An alias is kept out of Gymnasium's version lookup, so that making
``robolab/Cleaner-v0`` is not taken for an out-of-date version of the maps env.
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

from gymnasium.envs.registration import load_env_creator, register, registry

__all__ = ["DEPRECATED_IDS", "ENV_IDS", "canonical_id", "register_envs"]

# id -> (entry point, max_episode_steps, kwargs)
ENV_IDS: dict[str, tuple[str, int, dict[str, Any]]] = {
    "robolab/CartPole-v0": (
        "robolab.envs.cartpole:CartPoleEnv",
        500,
        {"task": "balance", "action_type": "discrete"},
    ),
    "robolab/CartPoleContinuous-v0": (
        "robolab.envs.cartpole:CartPoleEnv",
        500,
        {"task": "balance", "action_type": "continuous"},
    ),
    "robolab/CartPoleSwingup-v0": (
        "robolab.envs.cartpole:CartPoleEnv",
        1000,
        {"task": "swingup", "action_type": "continuous"},
    ),
    "robolab/Cleaner-v0": (
        "robolab.envs.cleaner:CleanerEnv",
        3000,
        {"action_type": "continuous"},
    ),
    # The learning cleaner: multi-scale egocentric maps (Dict) and a total-variation reward.
    "robolab/CleanerMaps-v0": ("robolab.envs.cleaner_maps:CleanerMapsEnv", 3000, {}),
    # The learning cleaner on tile moves (forward, left, right, back to a neighbour tile's
    # centre, driven in MuJoCo); a time limit in moves (about 1,300 s for the slowest moves).
    "robolab/CleanerTiles-v0": (
        "robolab.envs.cleaner_maps:CleanerMapsEnv",
        1000,
        {"action_type": "tiles"},
    ),
    "robolab/CleanerDiscrete-v0": (
        "robolab.envs.cleaner:CleanerEnv",
        500,
        {"action_type": "discrete"},
    ),
    "robolab/GridRoom-v0": ("robolab.envs.grid_room:GridRoomEnv", 1000, {}),
}

# old id -> the id of the same env now
DEPRECATED_IDS: dict[str, str] = {
    "robolab/Cleaner-v1": "robolab/CleanerMaps-v0",
    "robolab/CleanerTiles-v1": "robolab/CleanerTiles-v0",
}


def canonical_id(env_id: Any) -> Any:
    """The current id of ``env_id`` (itself unless it is a deprecated alias)."""
    return DEPRECATED_IDS.get(env_id, env_id) if isinstance(env_id, str) else env_id


def _make_alias(old: str, new: str, **kwargs: Any) -> Any:
    """The env of ``new``, made through the deprecated id ``old`` (a FutureWarning)."""
    warnings.warn(
        f"{old} is deprecated and goes in robolab 0.3: use {new}, the same env",
        FutureWarning,
        stacklevel=3,
    )
    entry, _, defaults = ENV_IDS[new]
    return load_env_creator(entry)(**{**defaults, **kwargs})


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` and the aliases of :data:`DEPRECATED_IDS` (once)."""
    for env_id, (entry, steps, kwargs) in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry, max_episode_steps=steps, kwargs=kwargs)
    for old, new in DEPRECATED_IDS.items():
        if old in registry:
            continue
        register(
            id=old,
            entry_point=functools.partial(_make_alias, old, new),
            max_episode_steps=ENV_IDS[new][1],
        )
        # Gymnasium takes every registered "Name-vN" for a version of Name and warns that a
        # lower one "is out of date"; the alias is not a version of the env now at v0.
        registry[old].name = f"{registry[old].name}-deprecated-alias"
