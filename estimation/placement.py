"""Where the localisation runs put the robot, and what an estimator that is not told starts from.

* :func:`random_free_pose`: a pose on a random free tile (any heading), clear of the walls
  around it whatever they are: where a cleaner is switched on, or put down after being
  carried off.
* :func:`place_robot`: put the robot there at rest (the simulator's ``set_pose``); the
  wheel encoders keep their counts, so the odometry sees no motion and no estimator is told.
* :func:`uninformed_prior`: the mean and covariance of the uniform belief over the free
  floor and every heading, the best a Gaussian estimator can be given for an unknown start;
  :func:`reset_unknown` starts an estimator from it (a particle filter from the uniform
  belief itself, :meth:`robolab.estimation.particle.ParticleLocalization.reset_global`).
* :class:`LoopingWalk`: the walk follower that goes round its closed covering walk again
  and again, and can be told that the robot now stands on another tile of it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robolab.envs.cleaner import ROBOT_RADIUS

__all__ = [
    "LoopingWalk",
    "place_robot",
    "random_free_pose",
    "reset_unknown",
    "uninformed_prior",
]

# How far from a tile's centre a random pose may lie (m): the robot stays on its tile,
# 1 cm clear of the tile's edges, so it touches no wall whatever the neighbours are.
_MARGIN = 0.01


def random_free_pose(
    raw: Any, rng: np.random.Generator, avoid: tuple[int, int] | None = None
) -> tuple[np.ndarray, tuple[int, int]]:
    """``(pose, tile)``: a free tile drawn uniformly (other than ``avoid``), a centre uniform
    within ``tile_size / 2 - robot radius - 1 cm`` of the tile's centre, a heading uniform
    on ``[-pi, pi)``."""
    tiles = [t for t in raw.layout.free_tiles if t != avoid]
    tile = tiles[int(rng.integers(len(tiles)))]
    cx, cy = raw.frame.center(tile)
    half = max(raw.frame.tile_size / 2 - ROBOT_RADIUS - _MARGIN, 0.0)
    dx, dy = rng.uniform(-half, half, size=2)
    heading = rng.uniform(-math.pi, math.pi)
    return np.array((cx + dx, cy + dy, heading)), tile


def place_robot(raw: Any, pose: Any, obs: np.ndarray | None = None) -> np.ndarray | None:
    """Put the robot of ``raw`` at rest at ``pose``; with ``obs`` (Cleaner-v0's vector) the
    same observation with the pose, velocities and rangefinders of the new place (the
    coverage entries are the env's, unchanged), for the policy's next action."""
    x, y, heading = (float(v) for v in pose)
    raw.set_pose(x, y, heading)
    if obs is None:
        return None
    obs = np.array(obs, copy=True)
    n = len(raw.range_sensor_names)
    obs[0:4] = (x, y, math.cos(heading), math.sin(heading))
    obs[4:7] = 0.0
    obs[7 : 7 + n] = raw.rangefinder_readings()
    return obs


def uninformed_prior(raw: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, P0)`` of the uniform belief over the free tiles' area and every heading: the
    tiles' mean centre, their covariance plus a tile's own ``s^2 / 12`` on each axis, and
    a heading of mean 0 and variance ``pi^2 / 3`` (uniform on ``[-pi, pi)``)."""
    centres = np.array([raw.frame.center(t) for t in raw.layout.free_tiles])
    s = raw.frame.tile_size
    x0 = np.zeros(3)
    x0[:2] = centres.mean(axis=0)
    P0 = np.zeros((3, 3))
    P0[:2, :2] = np.cov(centres.T, bias=True) + (s * s / 12.0) * np.eye(2)
    P0[2, 2] = math.pi**2 / 3.0
    return x0, P0


def reset_unknown(estimator: Any, raw: Any) -> None:
    """Start ``estimator`` knowing nothing of the pose: the uniform belief for one that can
    hold it (``reset_global``), else :func:`uninformed_prior`."""
    if hasattr(estimator, "reset_global"):
        estimator.reset_global()
    else:
        estimator.reset(*uninformed_prior(raw))


class LoopingWalk:
    """A :class:`robolab.controllers.TileWalkFollower` on a closed walk (the exact covering
    walk starts and ends at the entrance) that starts the walk again when it ends, and
    :meth:`jump` on to the walk's next tile after a tile the robot was put on."""

    def __init__(self, follower: Any) -> None:
        self.follower = follower
        self.tiles = list(follower.tiles)
        self.finished = False  # it never finishes

    def reset(self) -> None:
        self.follower.reset()

    def jump(self, tile: tuple[int, int]) -> None:
        """Drive on from ``tile`` (its first visit on the walk) to the walk's next tile."""
        self.follower.index = self.tiles.index(tuple(tile)) + 1

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.follower.finished:
            self.follower.index = 1
        return self.follower(obs)
