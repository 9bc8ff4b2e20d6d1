"""Discretisation: bins for observations, levels for actions, as Gymnasium wrappers.

:class:`Bins` maps a continuous vector to a tuple of bin indices (values outside the bounds
fall into the end bins) and to one flat state index; :class:`DiscretizeObservation` turns a
Box env into a Discrete one; :class:`DiscretizeAction` turns a continuous action into n
levels per dimension; :class:`CleanerTileObservation` gives CleanerDiscrete's tabular state
(tile, heading, the status of the four neighbouring tiles). :data:`DEFAULT_BINS` holds bins
that make Q-learning work on each cart-pole id.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from robolab.training.wrappers import resolve_wrapper

__all__ = [
    "make_run_env",
    "DEFAULT_BINS",
    "Bins",
    "CleanerTileObservation",
    "DiscretizeAction",
    "DiscretizeObservation",
    "tabular_env",
    "uses_bins",
]


class Bins:
    """Per-dimension bin edges. ``edges[i]`` are the inner edges of dimension i: ``k`` edges make
    ``k + 1`` bins, the first and last open-ended (so out-of-range values are clipped into them).
    """

    def __init__(self, edges: Sequence[Sequence[float]]) -> None:
        self.edges = [np.asarray(e, dtype=np.float64) for e in edges]
        for i, e in enumerate(self.edges):
            if e.ndim != 1 or np.any(np.diff(e) <= 0):
                raise ValueError(
                    f"bin edges of dimension {i} must be a strictly increasing list, got {e.tolist()}"
                )
        self.shape = tuple(len(e) + 1 for e in self.edges)
        self.n = int(np.prod(self.shape))
        # Fast path when every dimension is uniform: index = floor((x - low) / width).
        self._strides = np.array(
            [int(np.prod(self.shape[i + 1 :])) for i in range(len(self.shape))]
        )
        # Uniform bins index by arithmetic, in plain Python: several times faster than a
        # searchsorted per dimension, and this runs on every step of tabular training.
        self._uniform: list[tuple[float, float, int, int]] | None = None

    @classmethod
    def uniform(cls, low: Sequence[float], high: Sequence[float], bins: Sequence[int]) -> Bins:
        """``bins[i]`` equal bins between ``low[i]`` and ``high[i]`` (end bins extend to +-inf)."""
        if not len(low) == len(high) == len(bins):
            raise ValueError(
                f"low, high and bins must have one entry per dimension, got {len(low)}, {len(high)}, {len(bins)}"
            )
        edges = []
        for i, (lo, hi, k) in enumerate(zip(low, high, bins, strict=True)):
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
                raise ValueError(f"bins[{i}] must be an integer >= 1, got {k!r}")
            if k > 1 and not hi > lo:
                raise ValueError(f"high[{i}] must exceed low[{i}], got low {lo}, high {hi}")
            edges.append(np.linspace(lo, hi, k + 1)[1:-1])
        result = cls(edges)
        strides = result._strides.tolist()
        result._uniform = [
            (float(lo), (k / (hi - lo)) if k > 1 else 0.0, int(k) - 1, stride)
            for lo, hi, k, stride in zip(low, high, bins, strides, strict=True)
        ]
        return result

    def digitize(self, x: np.ndarray) -> tuple[int, ...]:
        """Bin index per dimension."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (len(self.edges),):
            raise ValueError(f"expected a vector of {len(self.edges)} values, got shape {x.shape}")
        if self._uniform is not None:
            return tuple(self._uniform_bins(x))
        return tuple(
            int(np.searchsorted(e, v, side="right")) for e, v in zip(self.edges, x, strict=True)
        )

    def index(self, x: np.ndarray) -> int:
        """The flat state index of ``x`` (row-major over the bin tuple)."""
        if self._uniform is not None and len(x) == len(self._uniform):
            return sum(i * u[3] for i, u in zip(self._uniform_bins(x), self._uniform, strict=True))
        return int(np.dot(self.digitize(x), self._strides))

    def _uniform_bins(self, x: np.ndarray) -> list[int]:
        # floor((x - low) / width), clipped to [0, k - 1]; a value exactly on an inner edge
        # may land on either side by rounding.
        assert self._uniform is not None
        out = []
        for v, (lo, inv_width, last, _) in zip(x.tolist(), self._uniform, strict=True):
            i = int((v - lo) * inv_width) if v > lo else 0  # int() truncates: floor for v > lo
            out.append(i if i < last else last)
        return out

    def ravel(self, bins: Sequence[int]) -> int:
        return int(np.ravel_multi_index(tuple(bins), self.shape))

    def unravel(self, index: int) -> tuple[int, ...]:
        return tuple(int(i) for i in np.unravel_index(index, self.shape))

    def to_config(self) -> list[list[float]]:
        return [e.tolist() for e in self.edges]


# Bins for the cart-pole ids (observation [x, theta, x_dot, theta_dot]; swing-up uses
# [x, cos, sin, x_dot, theta_dot]). Coarse in x and x_dot, fine in the pole's angle and rate.
DEFAULT_BINS: dict[str, dict[str, list]] = {
    "robolab/CartPole-v0": {
        "low": [-2.4, -0.21, -2.0, -2.0],
        "high": [2.4, 0.21, 2.0, 2.0],
        "bins": [3, 6, 3, 12],
    },
    "robolab/CartPoleContinuous-v0": {
        "low": [-2.4, -0.21, -2.0, -2.0],
        "high": [2.4, 0.21, 2.0, 2.0],
        "bins": [3, 6, 3, 12],
    },
    "robolab/CartPoleSwingup-v0": {
        "low": [-2.0, -1.0, -1.0, -3.0, -10.0],
        "high": [2.0, 1.0, 1.0, 3.0, 10.0],
        "bins": [3, 8, 8, 3, 8],
    },
}


class DiscretizeObservation(gym.ObservationWrapper):
    """A Box-observation env seen through :class:`Bins`: ``Discrete(bins.n)``."""

    def __init__(self, env: gym.Env, bins: Bins) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Box) or env.observation_space.shape != (
            len(bins.edges),
        ):
            raise ValueError(
                f"bins have {len(bins.edges)} dimensions but the observation is "
                f"{env.observation_space}: give bins one entry per observation value"
            )
        self.bins = bins
        self.observation_space = spaces.Discrete(bins.n)

    def observation(self, observation: np.ndarray) -> int:
        return self.bins.index(observation)


def uses_bins(env: gym.Env) -> bool:
    """Whether ``env``'s tabular state comes from :class:`Bins` (a :class:`DiscretizeObservation`
    among its wrappers)."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, DiscretizeObservation):
            return True
        env = env.env
    return False


class DiscretizeAction(gym.ActionWrapper):
    """A Box-action env driven by ``levels`` evenly spaced values per dimension.

    Action ``i`` of ``Discrete(levels ** dims)`` is the row-major combination of levels,
    from ``low`` to ``high`` of the Box.
    """

    def __init__(self, env: gym.Env, levels: int) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Box):
            raise ValueError(f"DiscretizeAction needs a Box action space, got {space}")
        if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2:
            raise ValueError(f"levels must be an integer >= 2, got {levels!r}")
        grids = [
            np.linspace(lo, hi, levels)
            for lo, hi in zip(space.low.ravel(), space.high.ravel(), strict=True)
        ]
        mesh = np.meshgrid(*grids, indexing="ij")
        self.table = (
            np.stack([m.ravel() for m in mesh], axis=1)
            .astype(space.dtype)
            .reshape(-1, *space.shape)
        )
        self.action_space = spaces.Discrete(len(self.table))

    def action(self, action: int) -> np.ndarray:
        return self.table[int(action)]


class CleanerTileObservation(gym.ObservationWrapper):
    """CleanerDiscrete as a tabular problem: state = (tile, heading, 4 neighbour statuses).

    The neighbour status of the tiles ahead-of-north, south, west, east of the robot's tile
    is 0 blocked, 1 not yet cleaned, 2 cleaned (more than half its coverage cells clean).
    ``Discrete(n_free * 4 * 81)``; the index is ``((tile * 4) + heading) * 81 + code``.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        from robolab.envs.cleaner import CleanerEnv

        raw = env.unwrapped
        if not isinstance(raw, CleanerEnv):
            raise ValueError("CleanerTileObservation wraps the cleaner envs")
        self.raw = raw
        self.layout = raw.layout
        self.observation_space = spaces.Discrete(len(self.layout.free_tiles) * 4 * 81)

    def _tile_status(self, tile: tuple[int, int]) -> int:
        if not self.layout.is_free(tile):
            return 0
        grid = self.raw.coverage
        k = grid.k
        r, c = tile
        iy = (self.layout.height - 1 - r) * k
        cleaned = grid.cleaned[iy : iy + k, c * k : (c + 1) * k].mean()
        return 2 if cleaned > 0.5 else 1

    def observation(self, observation: np.ndarray) -> int:
        tile = self.raw.robot_tile()
        index = self.layout.index.get(tile)
        if index is None:  # pushed or stuck on a blocked tile's edge: use the nearest free tile
            index = min(self.layout.index.items(), key=lambda kv: math.dist(kv[0], tile))[1]
        r, c = tile
        code = 0
        for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            code = code * 3 + self._tile_status(nb)
        return (index * 4 + self.raw.heading_index()) * 81 + code


def tabular_env(
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    bins: dict | None = None,
    action_levels: int | None = None,
    wrapper: Callable[[gym.Env], gym.Env] | None = None,
    **make_kwargs: Any,
) -> gym.Env:
    """``gymnasium.make(env_id)`` wrapped into a Discrete-observation, Discrete-action env;
    ``wrapper`` (e.g. a run's ``env_wrapper``) goes around the env before the bins."""
    env = gym.make(env_id, **(env_kwargs or {}), **make_kwargs)
    if wrapper is not None:
        env = wrapper(env)
    if isinstance(env.observation_space, spaces.Box):
        if env_id.startswith("robolab/Cleaner"):
            env = CleanerTileObservation(env)
        else:
            spec = bins or DEFAULT_BINS.get(env_id)
            if spec is None:
                raise ValueError(
                    f"no default bins for {env_id}; give bins (low, high, bins) in the config"
                )
            edges = spec.get("edges")
            env = DiscretizeObservation(
                env, Bins(edges) if edges else Bins.uniform(spec["low"], spec["high"], spec["bins"])
            )
    if isinstance(env.action_space, spaces.Box):
        env = DiscretizeAction(env, action_levels or 2)
    return env


def make_run_env(config: dict[str, Any], *, trusted: bool = True, **make_kwargs: Any) -> gym.Env:
    """The env of a run's config: its ``env_wrapper`` (if any), then the tabular wrappers.
    Not ``trusted`` (a run from someone else), the wrappers must be robolab's or the
    libraries' (:func:`robolab.training.wrappers.resolve_wrapper`)."""
    kwargs = dict(make_kwargs)
    if config.get("max_episode_steps"):
        kwargs.setdefault("max_episode_steps", config["max_episode_steps"])
    return tabular_env(
        config["env"],
        env_kwargs=config.get("env_kwargs") or {},
        bins=config.get("bins"),
        action_levels=config.get("action_levels"),
        wrapper=resolve_wrapper(config.get("env_wrapper"), trusted=trusted),
        **kwargs,
    )
