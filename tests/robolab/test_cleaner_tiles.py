"""The cleaner's tile moves (action_type="tiles") in MuJoCo and in their kinematic twin."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import robolab  # noqa: F401  (registers the ids)
from robolab import planning
from robolab.envs.cleaner import TILE_MOVES, CleanerEnv
from robolab.envs.cleaner_maps import CleanerMapsEnv

DYNAMICS = ("mujoco", "kinematic")
_DIRECTIONS = ((0, 1), (-1, 0), (0, -1), (1, 0))  # cardinal index -> (d_row, d_col)


def _moves_of(env: CleanerEnv, tiles: list) -> list[int]:
    """The tile moves (relative to the heading) that walk ``tiles`` from the start."""
    heading = env._move_heading
    moves = []
    for a, b in zip(tiles, tiles[1:], strict=False):
        d = _DIRECTIONS.index((b[0] - a[0], b[1] - a[1]))
        moves.append({0: 0, 1: 1, 3: 2, 2: 3}[(d - heading) % 4])
        heading = d
    return moves


def _walk(dynamics: str, layout: str = "seed-room-a") -> tuple[CleanerMapsEnv, dict, int]:
    env = CleanerMapsEnv(layout, action_type="tiles", dynamics=dynamics)
    env.reset(seed=0)
    plan = planning.exact_coverage(env.layout.without_push_tiles())
    info: dict = {}
    n = 0
    for move in _moves_of(env, plan.tiles):
        _, _, terminated, truncated, info = env.step(move)
        n += 1
        if terminated or truncated:
            break
    return env, info, n


def test_the_registered_tile_cleaner() -> None:
    env = gym.make("robolab/CleanerTiles-v0")
    assert env.action_space == gym.spaces.Discrete(len(TILE_MOVES))
    assert env.spec.max_episode_steps == 1000
    n = len(env.unwrapped.range_sensor_names)
    assert env.observation_space["vector"].shape == (n + 5,)  # + the blocked flag
    env.close()


def test_the_kinematic_twin_needs_tile_moves() -> None:
    with pytest.raises(ValueError, match="needs action_type='tiles'"):
        CleanerEnv("seed-room-a", dynamics="kinematic")
    with pytest.raises(ValueError, match="dynamics must be one of"):
        CleanerEnv("seed-room-a", action_type="tiles", dynamics="fast")


def test_the_exact_walk_as_tile_moves_in_mujoco_and_in_the_twin() -> None:
    # The twin's clock and coverage are MuJoCo's within 2 % and 0.01 on the same walk.
    physics, info_p, n_p = _walk("mujoco")
    twin, info_k, n_k = _walk("kinematic")
    assert info_p["coverage"] >= 0.95 and info_k["coverage"] >= 0.95
    assert n_p == n_k == 32  # 95 % reached two moves before the walk's 34th
    assert physics.data.time == pytest.approx(twin.data.time, rel=0.02)
    assert abs(info_p["coverage"] - info_k["coverage"]) < 0.01
    assert info_p["collisions"] == info_k["collisions"] == 0
    # As fast as the continuous exact-walk follower (53.1 s to 95 % on this room).
    assert physics.data.time < 53.1


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_a_move_reaches_the_next_tile_centre(dynamics: str) -> None:
    env = CleanerMapsEnv("seed-room-a", action_type="tiles", dynamics=dynamics)
    obs, _ = env.reset(seed=0)
    start = env.robot_tile()
    obs, reward, _, _, info = env.step(0)  # forward, into the room
    assert env.robot_tile() == (start[0] - 1, start[1])
    x, y = env.robot_position()
    cx, cy = env.frame.center(env.robot_tile())
    assert math.hypot(x - cx, y - cy) < 0.07
    assert obs["vector"][-1] == 0.0  # not blocked
    terms = [k for k in info if k.startswith("reward_")]
    assert set(terms) == set(env._REWARD_TERMS)
    assert reward == pytest.approx(sum(info[k] for k in terms))
    assert info["reward_clean"] > 0.5 and info["reward_collision"] == 0.0


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_a_move_out_through_the_entrance_is_refused(dynamics: str) -> None:
    env = CleanerMapsEnv("seed-room-a", action_type="tiles", dynamics=dynamics)
    env.reset(seed=0)
    start = env.robot_tile()
    t0 = env.data.time
    obs, _, _, _, info = env.step(3)  # back: off the map
    assert env.robot_tile() == start
    assert obs["vector"][-1] == 1.0  # blocked
    assert info["collisions"] == 0 and info["reward_collision"] == 0.0
    assert 1.0 < env.data.time - t0 < 2.5  # a half turn and the wait
    assert env.heading_index() == 3  # it faces out (south) now
    obs, _, _, _, _ = env.step(3)  # back again: into the room
    assert env.robot_tile() == (start[0] - 1, start[1]) and obs["vector"][-1] == 0.0


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_a_move_into_a_wall_is_a_collision_and_the_robot_stays(dynamics: str) -> None:
    env = CleanerMapsEnv("seed-room-a", action_type="tiles", dynamics=dynamics)
    env.reset(seed=0)
    env.step(0)  # onto (6, 3); ahead, (5, 3) is a wall
    obs, _, _, _, info = env.step(0)
    assert env.robot_tile() == (6, 3)
    assert info["collisions"] == 1 and info["reward_collision"] < 0
    assert obs["vector"][-1] == 1.0
    x, y = env.robot_position()
    cx, cy = env.frame.center((6, 3))
    assert math.hypot(x - cx, y - cy) < 0.1  # back on its tile
    obs, _, _, _, _ = env.step(1)  # and it can go on: left, west
    assert env.robot_tile() == (6, 2) and obs["vector"][-1] == 0.0


def test_a_push_tile_is_reached_anywhere_on_it() -> None:
    # seed-room-wind's row 6 has a push-left tile at (6, 2): entering it from (6, 3) ends on it
    # (or pushed past it), not after the 4 s time-out.
    env = CleanerMapsEnv("seed-room-wind", action_type="tiles")
    env.reset(seed=0)
    env.step(0)  # onto (6, 3), facing north
    t0 = env.data.time
    env.step(1)  # left: west, onto the push tile (6, 2)
    assert env.data.time - t0 < 3.0
    assert env.robot_tile() in ((6, 2), (6, 1))
    assert env._move_tile == env.robot_tile() or env._move_tile == (6, 2)


def test_the_twin_copies_and_steps_like_the_original() -> None:
    import copy

    env = CleanerMapsEnv("random", action_type="tiles", dynamics="kinematic")
    env.reset(seed=3)
    for move in (0, 0, 1, 0):
        env.step(move)
    twin = copy.deepcopy(env)
    rng = np.random.default_rng(0)
    for move in rng.integers(0, 4, size=10):
        a = env.step(int(move))
        b = twin.step(int(move))
        np.testing.assert_array_equal(a[0]["maps"], b[0]["maps"])
        assert a[1] == b[1] and a[4]["coverage"] == b[4]["coverage"]


@pytest.mark.parametrize("then, lands, blocked", [(0, (6, 1), False), (1, (6, 2), True)])
def test_the_twin_pushes_as_mujoco_does(then: int, lands: tuple, blocked: bool) -> None:
    # seed-room-wind's push-left tile (6, 2), entered from the east: straight on (west, with
    # the push) the robot leaves it; left (south: a wall) it cannot: in both dynamics alike.
    ends = {}
    for dynamics in DYNAMICS:
        env = CleanerMapsEnv("seed-room-wind", action_type="tiles", dynamics=dynamics)
        env.reset(seed=0)
        x, y = env.frame.center((6, 3))
        env.set_pose(x, y, math.pi)  # on (6, 3) facing west
        env._move_tile, env._move_heading = (6, 3), 2
        env.step(0)  # onto the push tile
        assert env._move_tile == (6, 2)
        t0 = env.data.time
        obs, _, _, _, _ = env.step(then)
        ends[dynamics] = (env._move_tile, bool(obs["vector"][-1]), env.data.time - t0)
    for tile, flag, _ in ends.values():
        assert (tile, flag) == (lands, blocked)
    assert ends["kinematic"][2] == pytest.approx(ends["mujoco"][2], abs=0.6)
