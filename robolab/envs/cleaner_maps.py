"""The learning cleaner: ``CleanerEnv`` with multi-scale egocentric maps and a coverage reward."""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from robolab.checks import check_rewards
from robolab.envs.cleaner import DEFAULT_REWARDS, RANGE_MAX, CleanerEnv
from robolab.envs.coverage_maps import OBSTACLE_MODES, CoverageMaps, TotalVariation
from robolab.layouts import Layout

__all__ = ["DEFAULT_REWARDS_V1", "OBSERVATIONS", "CleanerMapsEnv"]

OBSERVATIONS = ("maps", "flat")
# See the class docstring (Rewards) for the measurement behind these weights.
DEFAULT_REWARDS_V1 = {**DEFAULT_REWARDS, "tv": 0.1}
_RANGE_RADIUS = 0.171  # m: the rangefinder sites' distance from the robot's centre


class CleanerMapsEnv(CleanerEnv):
    """
    ## Description
    The cleaner of :class:`robolab.envs.cleaner.CleanerEnv` (same robot, rooms, actions and
    episode end) with what a learner needs to cover a room it may never have seen: the
    robot's own maps in its own frame at several scales (Jonnarth, Zhao and Felsberg, ICML
    2024; :mod:`robolab.envs.coverage_maps`), and a reward with a total-variation term against
    leaving small uncleaned holes.

    ## Action Space
    As ``CleanerEnv``: ``Box(-1, 1, (2,), float32)`` wheel speeds (``action_type="continuous"``,
    ``robolab/CleanerMaps-v0``), the macro-actions with ``action_type="discrete"``, or the tile
    moves with ``action_type="tiles"`` (``robolab/CleanerTiles-v0``: ``Discrete(4)``).

    ## Observation Space
    ``observation="maps"`` (default): ``Dict`` with

    * ``"maps"``: ``Box(0, 255, (3 * map_scales, map_size, map_size), uint8)``, for each scale
      ``i`` (pixel ``map_factor**i`` coverage cells; 0.125 m at scale 0 by default) the
      channels coverage (fraction cleaned), obstacle (walls and no-entry tiles; with
      ``obstacles="seen"`` only cells where a rangefinder ray ended; outside the map always),
      frontier (cells believed free, not cleaned, next to a cleaned one; with ``"seen"`` a wall
      no ray has hit yet is believed free, so frontier can lie along it). Row 0 is ahead of
      the robot, column 0 to its left. Default 12 x 16 x 16: scale 0 sees 2 m across at
      0.125 m a pixel, scale 3 16 m at 1 m. Chosen for the training budget: a PPO-sized
      gradient step (batch 256, ``robolab.training.deep.extractors.MapsExtractor`` and a 128-128 head) cost
      46 / 80 / 162 CPU ms at 16 / 24 / 32 pixels on a busy 2-core machine, 1.8 / 3.1 / 6.3
      CPU s of updates per 1,000 env steps at the PPO config's 10 epochs
      (``python benchmarks/cleaner_maps.py --only update``).
    * ``"vector"``: ``Box(-1, 1, (n + 4 + t + p,), float32)``, ``t`` = 1 with tile moves
      (``action_type="tiles"``, ``robolab/CleanerTiles-v0``), else 0; ``p`` = 3 with
      ``tile_pose=True``, else 0:

      | Num          | Observation                                   | Unit                  |
      |--------------|-----------------------------------------------|-----------------------|
      | 0 .. n-1     | rangefinders `range_0..`, noisy               | / 5 m                 |
      | n, n+1       | forward and leftward body velocity (clipped)  | / 0.4 m/s (top speed) |
      | n+2          | yaw rate (clipped)                            | / 3.5 rad/s (top rate)|
      | n+3          | fraction of the free floor cleaned            | -                     |
      | n+4          | (t = 1) 1 if the last tile move was blocked   | -                     |
      | n+4+t, n+5+t | (p = 3) the centre of the robot's tile, ahead of and to the left of the robot | / tile size |
      | n+6+t        | (p = 3) heading from the nearest of east, north, west, south (counter-clockwise) | / (pi / 4) rad |

      ``tile_pose`` gives the pose within the tile grid that the maps show only to a pixel
      (0.125 m) and a few degrees: what a policy that drives the wheels from tile centre to
      tile centre (a tile-move controller's commands, distilled) needs to know when to turn.

    ``observation="flat"``: the ``Box`` observation of ``Cleaner-v0`` (pose, velocities,
    rangefinders, coverage patch, coverage), with this env's reward.

    ## Rewards
    Per step, each term in ``info``, adding up to the reward: ``reward_clean``,
    ``reward_collision``, ``reward_time`` and ``reward_complete`` as ``Cleaner-v0``, and
    ``reward_tv`` = ``-rewards["tv"]`` x the change in total variation of the cleaned floor
    (the length of the boundary between cleaned-or-blocked and uncleaned floor, in tile
    edges: :class:`robolab.envs.coverage_maps.TotalVariation`). A new lane in the open adds
    two edges of boundary per tile of length and earns ``2 x tv`` less than one beside a
    cleaned lane; closing a hole removes its perimeter and earns it back. Over an episode
    the term sums to ``tv`` x (boundary at the start - boundary at the end), the boundary
    being 0 at full coverage: it is the difference of a potential, so it shapes the path
    without a new optimum for an undiscounted return.

    Defaults: clean 1.0, tv 0.1, collision -0.1, time -0.01, complete 10.0 (v0's, and tv).
    Measured on ``seed-room-a`` (``python benchmarks/cleaner_maps.py --only terms``): over the
    exact-walk follower's episode (1061 steps to 95.2 %) the terms sum to clean 28.75, time
    -10.61, complete 10, tv 2.45, and the magnitudes of tv's steps add up to 13.05; over random
    bounce (3000 steps, 34.5 %) clean 9.94, collision -3.1, time -30, tv 1.1 (magnitudes 4.2).
    At tv 0.25 the tv steps' magnitudes (32.6) outweighed the clean term (28.75) on the exact
    walk, so step by step the shaping was louder than the task; at 0.1 it is 0.45 of it,
    and a hole of one tile left uncleaned still costs 0.4 tile of reward on top of its area.
    These weights are chosen by the terms' scales, not yet by training runs against each other.

    ## Starting State, Episode End
    As ``CleanerEnv`` (``CleanerMaps-v0`` is registered with 3000 control steps of 0.05 s).

    ## Arguments
    Every argument of ``CleanerEnv``, and:

    | Name          | Type | Default   | Meaning                                                |
    |---------------|------|-----------|--------------------------------------------------------|
    | `observation` | str  | `"maps"`  | `"maps"` (Dict) or `"flat"` (the v0 Box)               |
    | `obstacles`   | str  | `"known"` | `"known"`: the layout's; `"seen"`: where rays ended     |
    | `map_size`    | int  | 16        | pixels along a map edge                                |
    | `map_scales`  | int  | 4         | scales                                                 |
    | `map_factor`  | int  | 2         | pixel growth from one scale to the next (linear)       |
    | `tile_pose`   | bool | False     | add the pose within the tile grid to the vector        |
    | `rewards`     | dict | see above | weights to override: clean, tv, collision, time, complete |

    ``info`` also has ``total_variation`` (tile edges of boundary left).

    With a pose estimator (``CleanerEnv.set_pose_estimator``, tile moves in MuJoCo) the maps'
    coverage and frontier come from the robot's believed coverage grid (swept at the
    believed poses), the maps are drawn at the believed pose (with ``obstacles="seen"`` the
    rays are marked from it too) and the vector's cleaned fraction is the believed one; the
    total-variation term, like every reward term, is the truth's.

    ## Version History
    * v0: initial version (robolab 0.1 named it ``robolab/Cleaner-v1``; that id is a
      deprecated alias in 0.2).
    """

    def __init__(
        self,
        layout: str | Path | Layout = "seed-room-a",
        *,
        observation: str = "maps",
        obstacles: str = "known",
        map_size: int = 16,
        map_scales: int = 4,
        map_factor: int = 2,
        tile_pose: bool = False,
        rewards: dict[str, float] | None = None,
        **kwargs: Any,
    ) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        if not isinstance(tile_pose, (bool, np.bool_)):
            raise ValueError(f"tile_pose must be True or False, got {tile_pose!r}")
        if tile_pose and observation != "maps":
            raise ValueError(
                "tile_pose adds to the maps observation's vector; use observation='maps'"
            )
        if obstacles not in OBSTACLE_MODES:
            raise ValueError(f"obstacles must be one of {OBSTACLE_MODES}, got {obstacles!r}")
        weights = check_rewards(rewards, DEFAULT_REWARDS_V1)
        tv = weights.pop("tv")
        super().__init__(layout, rewards=weights, **kwargs)
        self._observation = observation
        self._tv_weight = float(tv)
        self._map_args = {"size": map_size, "scales": map_scales, "factor": map_factor}
        self._obstacles = obstacles
        self._bind_maps()
        if observation == "maps":
            n = len(self._range_adr)
            # Tile moves: one more entry, whether the last move was blocked (it did not reach
            # its tile), so that a blocked move changes the observation.
            self._vector_extra = 1 if self.action_type == "tiles" else 0
            self._tile_pose = bool(tile_pose)
            size = n + 4 + self._vector_extra + (3 if self._tile_pose else 0)
            self.observation_space = spaces.Dict(
                {
                    "maps": spaces.Box(
                        0, 255, shape=(3 * map_scales, map_size, map_size), dtype=np.uint8
                    ),
                    "vector": spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32),
                }
            )
            angles = 2 * math.pi * np.arange(n) / n
            self._ray_angles = angles
            top_speed = self.wheel_radius * self.max_wheel_speed
            self._velocity_scale = np.array(
                [1 / top_speed, 1 / top_speed, self.track / (2 * top_speed)]
            )

    _REWARD_TERMS = (*CleanerEnv._REWARD_TERMS, "reward_tv")

    def _bind_maps(self) -> None:
        """The total variation and the maps over this room's coverage grid (in ``__init__``
        and after every change of room; their sizes follow the room, the observation not)."""
        grid = self.coverage
        self._tv = TotalVariation(grid.free)
        self._tv_edges_per_tile = grid.k  # cell edges along one tile edge
        self._maps: CoverageMaps | None = None
        if self._observation == "maps":
            self._maps = CoverageMaps(
                grid.free, grid.cell, obstacles=self._obstacles, **self._map_args
            )

    def _new_room(self, layout: Layout) -> None:
        super()._new_room(layout)
        self._bind_maps()

    # -- read-only settings --------------------------------------------------------------
    @property
    def observation_kind(self) -> str:
        """``"maps"`` (the Dict observation) or ``"flat"`` (the v0 Box)."""
        return self._observation

    @property
    def tile_pose(self) -> bool:
        """Whether the vector ends with the pose within the tile grid (``tile_pose``)."""
        return self._observation == "maps" and self._tile_pose

    @property
    def obstacle_mode(self) -> str:
        return self._obstacles

    @property
    def maps(self) -> CoverageMaps | None:
        """The robot's maps (None with ``observation="flat"``)."""
        return self._maps

    # -- state -----------------------------------------------------------------------------
    def _reset_model(self) -> None:
        super()._reset_model()
        cleaned = self.coverage.cleaned
        self._tv.reset()
        self._tv.add(*np.nonzero(cleaned))
        if self._maps is not None:
            self._maps.reset()
            self._maps.sync(self._observed_coverage().cleaned)

    def _sweep(self, x0: float, y0: float, x1: float, y1: float, terms: dict[str, float]) -> int:
        new = super()._sweep(x0, y0, x1, y1, terms)
        if not new:
            return new
        change, iy, ix = self._tv.add_swept(self.coverage, x0, y0, x1, y1)
        terms["reward_tv"] -= self._tv_weight * change / self._tv_edges_per_tile
        if self._maps is not None and self.coverage_believed is None:
            self._maps.add_cleaned(iy, ix)
        return new

    def _get_obs(self) -> Any:
        if self._maps is None:
            return super()._get_obs()
        x, y, h = self.believed_pose()
        grid = self._observed_coverage()
        if self.coverage_believed is not None:
            self._maps.sync(grid.cleaned)  # the robot's own grid, swept at believed poses
        ranges = self.rangefinder_readings()
        if self._obstacles == "seen":
            hit = ranges < RANGE_MAX - 1e-6  # a ray that saw nothing marks nothing
            if hit.any():
                angle = h + self._ray_angles[hit]
                # Half a cell past the surface: the cell the ray ended in, not the one before.
                reach = _RANGE_RADIUS + ranges[hit] + 0.5 * self.coverage.cell
                self._maps.mark_obstacles(x + reach * np.cos(angle), y + reach * np.sin(angle))
        n = len(ranges)
        vector = np.empty(self.observation_space["vector"].shape[0], dtype=np.float32)
        vector[:n] = ranges / RANGE_MAX
        vector[n : n + 3] = np.clip(
            np.asarray(self.body_velocity()) * self._velocity_scale, -1.0, 1.0
        )
        vector[n + 3] = grid.fraction
        if self._vector_extra:
            vector[n + 4] = float(self._move_blocked)
        if self._tile_pose:
            vector[n + 4 + self._vector_extra :] = self._pose_in_tile(x, y, h)
        return {"maps": self._maps.observe(x, y, h), "vector": vector}

    def _pose_in_tile(self, x: float, y: float, h: float) -> tuple[float, float, float]:
        """``tile_pose``: the centre of the tile under (x, y) ahead of and to the left of the
        robot, in tile sizes, and the heading from the nearest cardinal, in units of pi / 4."""
        cx, cy = self.frame.center(self.frame.tile_at(x, y))
        dx, dy = (cx - x) / self._tile_size, (cy - y) / self._tile_size
        ch, sh = math.cos(h), math.sin(h)
        off = h - round(h / (math.pi / 2)) * (math.pi / 2)
        return (
            max(-1.0, min(1.0, dx * ch + dy * sh)),
            max(-1.0, min(1.0, -dx * sh + dy * ch)),
            max(-1.0, min(1.0, off / (math.pi / 4))),
        )

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        info = super()._info(terms)
        info["total_variation"] = self._tv.value / self._tv_edges_per_tile
        return info


def _signature() -> inspect.Signature:
    """This class's own arguments and every ``CleanerEnv`` argument it passes on, so that tools
    reading the signature (the ``robolab`` CLI's argument check) see them all."""
    own = list(inspect.signature(CleanerMapsEnv.__init__).parameters.values())[1:-1]
    names = {p.name for p in own}
    inherited = [
        p.replace(kind=inspect.Parameter.KEYWORD_ONLY)
        for p in list(inspect.signature(CleanerEnv.__init__).parameters.values())[1:]
        if p.name not in names
    ]
    return inspect.Signature([*own, *inherited])


CleanerMapsEnv.__signature__ = _signature()
