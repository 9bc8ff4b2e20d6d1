from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from robolab.controllers import RandomBounce, TileWalkFollower, builtin_policy
from robolab.envs.cleaner import ROBOT_RADIUS, CleanerEnv
from robolab.layouts import get_layout, parse
from robolab.planning import boustrophedon


def _cleaner(**kwargs) -> CleanerEnv:
    kwargs.setdefault("sensor_noise", 0.0)
    env = CleanerEnv(**kwargs)
    env.reset(seed=0)
    return env


def _drive(env: CleanerEnv, left: float, right: float, steps: int) -> list[dict]:
    infos = []
    for _ in range(steps):
        _, reward, _, _, info = env.step(np.array([left, right], dtype=np.float32))
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms), abs=1e-12)
        infos.append(info)
    return infos


def _restart_coverage(env: CleanerEnv) -> None:
    env.coverage.reset()


def test_driving_straight_cleans_the_swept_band() -> None:
    env = _cleaner(layout="empty-10x10")
    x0, y0 = 1.5, 3.0
    env.set_pose(x0, y0, 0.0)
    _restart_coverage(env)
    _drive(env, 1.0, 1.0, 60)  # 3 s at up to 0.4 m/s
    x1, y1 = env.robot_position()
    assert x1 - x0 > 0.9 and abs(y1 - y0) < 0.02
    grid, cell, r = env.coverage, env.coverage.cell, env.coverage.radius
    iy, ix = np.nonzero(grid.cleaned)
    xs, ys = (ix + 0.5) * cell, (iy + 0.5) * cell
    # The band runs from x0 - r to x1 + r and is 2 r wide, to within one cell.
    assert xs.min() == pytest.approx(x0 - r, abs=cell)
    assert xs.max() == pytest.approx(x1 + r, abs=cell)
    assert ys.min() == pytest.approx(y0 - r, abs=cell)
    assert ys.max() == pytest.approx(y0 + r, abs=cell)
    expected = (2 * r * (x1 - x0) + math.pi * r * r) / cell**2
    assert grid.count == pytest.approx(expected, rel=0.1)


def test_turning_in_place_cleans_only_the_footprint() -> None:
    env = _cleaner(layout="empty-10x10")
    env.set_pose(2.0, 2.0, 0.0)
    _restart_coverage(env)
    _drive(env, -1.0, 1.0, 40)  # two seconds of spinning: more than a full turn
    grid, cell, r = env.coverage, env.coverage.cell, env.coverage.radius
    iy, ix = np.nonzero(grid.cleaned)
    d = np.hypot((ix + 0.5) * cell - 2.0, (iy + 0.5) * cell - 2.0)
    assert d.max() <= r + cell
    disc = math.pi * r * r / cell**2
    assert grid.count == pytest.approx(disc, rel=0.2)


def test_driving_into_a_wall_counts_one_collision_and_pays_for_contact() -> None:
    env = _cleaner(layout="empty-6x6")
    # Tile (1, 3) is next to the north wall; face north, 0.1 m from touching it.
    x, y = env.frame.center((1, 3))
    env.set_pose(x, y, math.pi / 2)
    infos = _drive(env, 0.6, 0.6, 60)
    assert infos[-1]["collisions"] == 1
    assert sum(i["reward_collision"] < 0 for i in infos) > 20
    assert infos[0]["collisions"] == 0


def test_a_push_tile_moves_the_robot() -> None:
    windy = parse("#######\n#.....#\n#..Y..#\n#.....#\n#..E..#\n")
    finals = []
    for layout in (windy, windy.without_push_tiles()):
        env = _cleaner(layout=layout)
        x, _ = env.frame.center((2, 1))
        _, y = env.frame.center((2, 1))
        env.set_pose(x, y, 0.0)  # drive east across the yellow tile (pushes south, -y)
        _drive(env, 0.5, 0.5, 120)  # 1.2 m at 0.2 m/s: over the push tile and beyond
        finals.append(env.robot_position())
    (_, y_windy), (_, y_calm) = finals
    assert y_calm - y_windy > 0.05


def test_reaching_the_coverage_goal_terminates_with_the_bonus() -> None:
    env = CleanerEnv(layout="seed-room-a", coverage_goal=0.95, sensor_noise=0.0)
    obs, _ = env.reset(seed=1)
    follower = TileWalkFollower(env, boustrophedon("seed-room-a").tiles)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(follower(obs))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert terminated and info["coverage"] >= 0.95
    assert info["reward_complete"] == 10.0
    assert info["collisions"] == 0
    assert steps < 3000


def test_return_to_entrance_requires_ending_on_the_entrance() -> None:
    layout = parse("#####\n#...#\n#...#\n##E##\n")
    env = _cleaner(layout=layout, coverage_goal=0.3, return_to_entrance=True)
    ex, ey = env.frame.center(layout.entrance)
    env.set_pose(ex, ey + 0.5, math.pi / 2)  # one tile in, facing north
    infos = _drive(env, 1.0, 1.0, 25)
    assert infos[-1]["coverage"] >= 0.3 and infos[-1]["reward_complete"] == 0.0
    env.set_pose(ex, ey, math.pi / 2)
    _, _, terminated, _, info = env.step(np.zeros(2))
    assert terminated and info["reward_complete"] > 0


def test_macro_actions_move_one_tile_and_turn_ninety_degrees() -> None:
    env = gym.make("robolab/CleanerDiscrete-v0", layout="empty-6x6", sensor_noise=0.0).unwrapped
    _, info = env.reset(seed=0)
    assert info["tile"] == (7, 3) and info["heading"] == 1  # on the entrance, facing north
    _, _, _, _, info = env.step(0)
    assert info["tile"] == (6, 3)
    x, y = env.robot_position()
    cx, cy = env.frame.center((6, 3))
    assert math.hypot(x - cx, y - cy) < 0.05
    _, _, _, _, info = env.step(1)  # turn left: now facing west
    assert info["heading"] == 2 and info["tile"] == (6, 3)
    assert abs(math.remainder(env.robot_heading() - math.pi, 2 * math.pi)) < math.radians(4)
    _, _, _, _, info = env.step(0)
    assert info["tile"] == (6, 2)
    _, _, _, _, info = env.step(2)  # turn right: north again
    assert info["heading"] == 1


def test_rangefinders_measure_the_distance_to_a_wall() -> None:
    env = _cleaner(layout="empty-6x6", rangefinders=12)
    assert env.observation_space.shape == (8 + 12 + 49,)
    x, y = env.frame.center((3, 2))
    env.set_pose(x, y, 0.0)  # facing east; the east wall's face is at x = 7 tiles * 0.5 m
    obs = env._get_obs()
    ahead = obs[7]
    assert ahead == pytest.approx(3.5 - x - 0.171, abs=0.01)
    behind = obs[7 + 6]  # range_6 of 12 looks back (west); the west wall's face is at x = 0.5
    assert behind == pytest.approx(x - 0.5 - 0.171, abs=0.01)


def test_walls_obstacles_and_markings_are_built_from_the_layout() -> None:
    env = _cleaner(layout="seed-room-b")
    model = env.model
    names = [model.geom(i).name for i in range(model.ngeom)]
    assert sum(n.startswith("obstacle_") for n in names) == 3  # seed-room-b has three X tiles
    assert sum(n.startswith("boundary_") for n in names) == 4
    wind = _cleaner(layout="seed-room-wind")
    markings = [wind.model.geom(i).name for i in range(wind.model.ngeom)]
    assert sum(n.startswith("marking_") for n in markings) == 5  # four push tiles, one entrance


def test_followers_and_bounce_need_the_continuous_cleaner() -> None:
    discrete = gym.make("robolab/CleanerDiscrete-v0")
    with pytest.raises(ValueError, match="continuous cleaner"):
        TileWalkFollower(discrete, [(7, 3)])
    with pytest.raises(ValueError, match="continuous cleaner"):
        RandomBounce(discrete)
    with pytest.raises(ValueError, match="not neighbours"):
        TileWalkFollower(gym.make("robolab/Cleaner-v0"), [(7, 3), (5, 3)])


def test_random_bounce_turns_away_from_walls() -> None:
    env = gym.make("robolab/Cleaner-v0", layout="empty-6x6", sensor_noise=0.0)
    policy = builtin_policy("bounce", env, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(600):
        obs, _, _, _, info = env.step(policy(obs))
    assert info["coverage"] > 0.3
    assert info["collisions"] <= 3


def test_the_top_view_paints_the_cleaned_floor() -> None:
    env = CleanerEnv(
        layout="empty-6x6", render_mode="rgb_array", width=320, height=240, sensor_noise=0.0
    )
    env.reset(seed=0)
    before = env.render().astype(int)
    env.coverage.cleaned[env.coverage.free] = True  # as if everything were clean
    after = env.render().astype(int)
    changed = np.abs(after - before).sum(axis=2) > 30
    assert changed.mean() > 0.2  # the room floor takes much of the frame
    env.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tile_size": 0.2}, "tile_size"),
        ({"cells_per_tile": 0}, "cells_per_tile"),
        ({"patch_size": 4}, "odd"),
        ({"coverage_goal": 1.5}, "coverage_goal"),
        ({"rewards": {"dirt": 1.0}}, "unknown reward"),
        ({"action_type": "joystick"}, "action_type"),
        ({"layout": "nowhere"}, "no layout named"),
    ],
)
def test_bad_arguments(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        CleanerEnv(**kwargs)


def test_layouts_with_push_tiles_follow_their_calm_twin() -> None:
    env = gym.make("robolab/Cleaner-v0", layout="seed-room-wind")
    policy = builtin_policy("boustrophedon", env)
    assert isinstance(policy, TileWalkFollower)
    assert policy.tiles[0] == get_layout("seed-room-wind").entrance


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rewards": {"collision": float("nan")}}, r"rewards\['collision'\] must be a finite"),
        ({"rewards": {"clean": "1"}}, r"rewards\['clean'\] must be a finite"),
        ({"rewards": [1.0]}, "rewards must be a dict"),
        ({"reset_noise_scale": 1e6}, r"reset_noise_scale must be a number in \[0, 0.08\]"),
        ({"reset_noise_scale": 0.09}, "clear of its walls"),
        ({"tile_size": 0.4, "reset_noise_scale": 0.04}, r"in \[0, 0.03\]"),
        ({"reset_noise_scale": float("nan")}, "reset_noise_scale"),
        ({"push_force": float("inf")}, "push_force"),
        ({"sensor_noise": -1.0}, "sensor_noise"),
        ({"cells_per_tile": 1000}, r"cells_per_tile must be an integer in \[1, 64\]"),
        ({"rangefinders": 8.0}, "rangefinders must be an integer"),
        ({"coverage_goal": float("nan")}, "coverage_goal"),
        ({"return_to_entrance": "yes"}, "return_to_entrance must be True or False"),
        ({"tile_size": True}, "tile_size"),
    ],
)
def test_bad_arguments_are_refused_with_their_bounds(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        CleanerEnv(**kwargs)


def test_the_largest_reset_noise_starts_clear_of_the_walls() -> None:
    env = CleanerEnv(reset_noise_scale=0.08, sensor_noise=0.0)
    # The bound assumes the bumper's radius: read it from the MJCF.
    assert env.model.geom_size[env.model.geom("body").id, 0] == pytest.approx(ROBOT_RADIUS)
    for seed in range(10):
        env.reset(seed=seed)
        assert env.robot_tile() == env.layout.entrance
        contacts = env.data.contact.geom[: env.data.ncon]
        assert not (contacts == env.model.geom("body").id).any()


@pytest.mark.parametrize("scale", [0.5, 3.0])
def test_sensor_noise_scales_the_rangefinder_sigma(scale: float) -> None:
    env = CleanerEnv(layout="empty-10x10", sensor_noise=scale)
    env.reset(seed=0)
    env.set_pose(2.5, 2.5, 0.0)  # every ray meets a wall well within range
    readings = np.array([env.rangefinder_readings() for _ in range(2000)])
    truth = CleanerEnv(layout="empty-10x10", sensor_noise=0.0)
    truth.reset(seed=0)
    truth.set_pose(2.5, 2.5, 0.0)
    exact = truth.rangefinder_readings()
    sigma = env.range_sigma  # the MJCF's, 0.01 m
    std = readings.std(axis=0, ddof=1)
    # The sample std of 2000 normal draws is within 3 x sigma/sqrt(2 n) = 4.7 % of the truth.
    np.testing.assert_allclose(std, scale * sigma, rtol=0.05)
    np.testing.assert_allclose(readings.mean(axis=0), exact, atol=4 * scale * sigma.max() / 44)


def test_the_fast_step_is_plain_mj_step_with_the_same_sensordata() -> None:
    # The env skips sensors in all but the last physics step of a control step (speed,
    # the 10 ms physics); the state and sensordata must stay those of mj_step(nstep=frame_skip).
    env = _cleaner(sensor_noise=0.0)
    env.reset(seed=3)
    twin = mujoco.MjData(env.model)
    mujoco.mj_copyData(twin, env.model, env.data)
    flags = env.model.opt.disableflags
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        env.step(a)
        twin.ctrl[:] = a.astype(np.float64) * env.max_wheel_speed
        mujoco.mj_step(env.model, twin, nstep=env.frame_skip)
        assert env.model.opt.disableflags == flags
        np.testing.assert_array_equal(env.data.qpos, twin.qpos)
        np.testing.assert_array_equal(env.data.qvel, twin.qvel)
        # The observation refreshed the position sensors (rangefinders, encoders) at the
        # current pose; the other sensors are those of the last physics step.
        mujoco.mj_kinematics(env.model, twin)
        mujoco.mj_sensorPos(env.model, twin)
        np.testing.assert_array_equal(env.data.sensordata, twin.sensordata)
