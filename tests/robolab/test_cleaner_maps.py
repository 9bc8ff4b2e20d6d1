from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import robolab  # noqa: F401
from robolab.envs.cleaner_maps import DEFAULT_REWARDS_V1, CleanerMapsEnv
from robolab.envs.coverage_maps import frontier_mask

TERMS = ("reward_clean", "reward_collision", "reward_time", "reward_complete", "reward_tv")


def _random_steps(env: gym.Env, steps: int, seed: int = 0) -> list[tuple[float, dict]]:
    env.action_space.seed(seed)
    out = []
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((reward, info))
        if terminated or truncated:
            break
    return out


def test_dict_observation_space_and_values() -> None:
    env = gym.make("robolab/CleanerMaps-v0")
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict)
    assert space["maps"].shape == (12, 16, 16) and space["maps"].dtype == np.uint8
    assert space["vector"].shape == (8 + 4,) and space["vector"].dtype == np.float32
    obs, info = env.reset(seed=0)
    assert space.contains(obs)
    # At the start the robot has cleaned its footprint: the centre pixels are cleaned.
    assert obs["maps"][0, 7:9, 7:9].min() == 255
    assert obs["vector"][-1] == pytest.approx(info["coverage"])
    for _ in range(20):
        obs, *_ = env.step(np.ones(2, dtype=np.float32))
        assert space.contains(obs)
    assert obs["vector"][8] > 0.5  # driving forward at most of its top speed


def test_tile_pose_is_the_pose_within_the_tile_grid() -> None:
    env = CleanerMapsEnv(layout="empty-6x6", tile_pose=True, reset_noise_scale=0.0)
    assert env.tile_pose and env.observation_space["vector"].shape == (8 + 4 + 3,)
    env.reset(seed=0)
    x, y = env.frame.center((3, 3))
    # 0.1 m east and 0.05 m north of the centre, facing north turned 0.2 rad to the left:
    # the centre lies behind and to the right.
    env.set_pose(x + 0.1, y + 0.05, math.pi / 2 + 0.2)
    ahead, left, offset = env._get_obs()["vector"][-3:]
    h = math.pi / 2 + 0.2
    assert ahead == pytest.approx((-0.1 * math.cos(h) - 0.05 * math.sin(h)) / 0.5, abs=1e-5)
    assert left == pytest.approx((0.1 * math.sin(h) - 0.05 * math.cos(h)) / 0.5, abs=1e-5)
    assert offset == pytest.approx(0.2 / (math.pi / 4), abs=1e-5)
    assert env.observation_space.contains(env._get_obs())
    # the tile moves' vector keeps its blocked flag first
    tiles = CleanerMapsEnv(layout="empty-6x6", action_type="tiles", tile_pose=True)
    assert tiles.observation_space["vector"].shape == (8 + 4 + 1 + 3,)
    with pytest.raises(ValueError, match="tile_pose must be True or False"):
        CleanerMapsEnv(tile_pose="yes")
    with pytest.raises(ValueError, match="tile_pose adds to the maps observation"):
        CleanerMapsEnv(observation="flat", tile_pose=True)


def test_checkers_pass_in_seen_mode() -> None:
    env = CleanerMapsEnv(obstacles="seen", map_size=16, map_scales=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3: 16 x 16 is below its default CNN's minimum
        gym_check_env(env)
        sb3_check_env(CleanerMapsEnv(obstacles="seen"), warn=True)


@pytest.mark.parametrize("observation", ["maps", "flat"])
def test_reward_terms_add_up_and_tv_is_a_potential_difference(observation: str) -> None:
    env = gym.make("robolab/CleanerMaps-v0", observation=observation, rewards={"tv": 0.3})
    _, info = env.reset(seed=1)
    start = info["total_variation"]
    rng = np.random.default_rng(1)
    # Into the room, a spin, then random wheel speeds.
    actions = [(1.0, 1.0)] * 40 + [(-0.5, 0.5)] * 20 + list(rng.uniform(-1, 1, (200, 2)))
    tv_terms = []
    for action in actions:
        _, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        assert set(TERMS) <= set(info)
        assert reward == pytest.approx(sum(info[k] for k in TERMS), abs=1e-12)
        tv_terms.append(info["reward_tv"])
        assert not (terminated or truncated)
    assert sum(t != 0 for t in tv_terms) >= 5  # a new row of 0.125 m cells every ~6 steps
    assert min(tv_terms) < 0 < max(tv_terms)
    # The term sums to weight x (boundary at the start - boundary now), in tile edges.
    assert sum(tv_terms) == pytest.approx(0.3 * (start - info["total_variation"]), abs=1e-9)
    raw = env.unwrapped
    assert info["total_variation"] * raw.coverage.k == raw._tv.recompute()


def test_maps_follow_the_coverage_grid() -> None:
    env = gym.make("robolab/CleanerMaps-v0", sensor_noise=0.0)
    env.reset(seed=3)
    _random_steps(env, 200, seed=3)
    raw = env.unwrapped
    np.testing.assert_array_equal(raw.maps.cleaned, raw.coverage.cleaned)
    np.testing.assert_array_equal(
        raw.maps.frontier, frontier_mask(raw.coverage.cleaned, raw.coverage.free)
    )
    np.testing.assert_array_equal(raw.maps.obstacle, ~raw.coverage.free)


def test_seen_mode_marks_the_cells_where_rays_end() -> None:
    env = CleanerMapsEnv(layout="empty-10x10", obstacles="seen", sensor_noise=0.0)
    env.reset(seed=0)
    # Facing the far north-east corner (about 7 m away): ray 0 reads 5 m, "nothing".
    env.set_pose(1.0, 1.0, math.pi / 4)
    env.maps.reset()
    obs = env._get_obs()
    ranges = obs["vector"][:8] * 5.0
    assert ranges[0] == pytest.approx(5.0)
    hits = int((ranges < 5.0 - 1e-6).sum())
    marked = env.maps.obstacle
    assert 1 <= marked.sum() <= hits == 7
    # Every marked cell is wall (this room has no obstacles inside).
    assert not (marked & env.coverage.free).any()
    # The obstacle channel of scale 0 shows the wall behind the robot (rays 3..5).
    assert env.maps.observe(1.0, 1.0, math.pi / 4)[1].max() == 255


def test_flat_observation_is_v0s() -> None:
    v1 = gym.make("robolab/CleanerMaps-v0", observation="flat")
    v0 = gym.make("robolab/Cleaner-v0")
    assert v1.observation_space == v0.observation_space
    a, _ = v1.reset(seed=4)
    b, _ = v0.reset(seed=4)
    np.testing.assert_array_equal(a, b)


def test_v0_keeps_its_defaults() -> None:
    env = gym.make("robolab/Cleaner-v0")
    assert env.observation_space.shape == (8 + 8 + 7 * 7,)
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert "reward_tv" not in info and "total_variation" not in info
    assert DEFAULT_REWARDS_V1["tv"] == 0.1


def test_bad_arguments_say_what_to_change() -> None:
    with pytest.raises(ValueError, match="observation must be one of"):
        CleanerMapsEnv(observation="image")
    with pytest.raises(ValueError, match="obstacles must be one of"):
        CleanerMapsEnv(obstacles="all")
    with pytest.raises(ValueError, match=r"unknown reward weight 'tvv' \(did you mean 'tv'\?\)"):
        CleanerMapsEnv(rewards={"tvv": 1.0})
    with pytest.raises(ValueError, match="map_size|size must be"):
        CleanerMapsEnv(map_size=1)


def test_signature_lists_the_inherited_arguments() -> None:
    import inspect

    params = inspect.signature(CleanerMapsEnv).parameters
    assert {"observation", "obstacles", "map_size", "sensor_noise", "frame_skip"} <= set(params)
    assert "kwargs" not in params
    env = CleanerMapsEnv(sensor_noise=0.0, rangefinders=6)
    assert env.sensor_noise == 0.0
    assert env.observation_space["vector"].shape == (6 + 4,)


# -- the pose estimator hook (CleanerEnv.set_pose_estimator) -------------------------------
class _TruePose:
    """A pose estimator that knows the truth (the hook must then change nothing)."""

    def reset(self, env, start):
        return (*env.robot_position(), env.robot_heading())

    def update(self, env):
        return (*env.robot_position(), env.robot_heading())


class _OffsetPose(_TruePose):
    """Believes it is ``dx`` metres east of where it is."""

    def __init__(self, dx: float) -> None:
        self.dx = dx

    def reset(self, env, start):
        x, y, h = super().reset(env, start)
        return x + self.dx, y, h

    def update(self, env):
        return self.reset(env, None)


MOVES = [0, 0, 2, 0, 0, 1, 0, 3, 0, 2]


def test_a_true_pose_estimator_changes_nothing() -> None:
    plain = gym.make("robolab/CleanerTiles-v0").unwrapped
    hooked = gym.make("robolab/CleanerTiles-v0").unwrapped
    hooked.set_pose_estimator(_TruePose())
    a, _ = plain.reset(seed=3)
    b, info = hooked.reset(seed=3)
    assert info["position_error"] == 0.0 and info["pose_true"] == info["pose_believed"]
    for move in MOVES:
        np.testing.assert_array_equal(a["maps"], b["maps"])
        np.testing.assert_array_equal(a["vector"], b["vector"])
        a, ra, *_ = plain.step(move)
        b, rb, _, _, info = hooked.step(move)
        assert ra == rb
    np.testing.assert_array_equal(hooked.coverage_believed.cleaned, hooked.coverage.cleaned)
    assert info["coverage_believed"] == info["coverage"] > 0.1


def test_the_robot_steers_by_its_belief_and_sweeps_its_own_grid() -> None:
    env = CleanerMapsEnv("empty-10x10", action_type="tiles", reset_noise_scale=0.0)
    env.set_pose_estimator(_OffsetPose(0.1))
    env.reset(seed=0)
    cx, _ = env.frame.center(env.layout.entrance)
    for _ in range(5):  # north, up the entrance's column
        obs, _, _, _, info = env.step(0)
        tx, ty = env.frame.center(env.move_tile)
        bx, by, _ = info["pose_believed"]
        x, y, _ = info["pose_true"]
        # it ends where it believes the tile centre is: 0.1 m west of it in truth
        assert math.hypot(bx - tx, by - ty) < 0.06
        assert abs(x - (cx - 0.1)) < 0.02 and abs(bx - cx) < 0.02
        assert info["position_error"] == pytest.approx(0.1)
    # the believed grid is the true one 0.1 m east; the maps and the vector show it
    assert not np.array_equal(env.coverage_believed.cleaned, env.coverage.cleaned)
    np.testing.assert_array_equal(env.maps.cleaned, env.coverage_believed.cleaned)
    assert obs["vector"][-2] == pytest.approx(env.coverage_believed.fraction)
    np.testing.assert_array_equal(obs["maps"], env.maps.observe(*info["pose_believed"]))
    # the true grid is cleaned 0.1 m further west: a column of cells (0.125 m) west of the
    # believed grid's westmost one
    west = lambda grid: np.flatnonzero(grid.cleaned.any(axis=0)).min()  # noqa: E731
    assert west(env.coverage) == west(env.coverage_believed) - 1


def test_pose_estimator_refusals() -> None:
    with pytest.raises(ValueError, match="action_type='tiles'"):
        CleanerMapsEnv().set_pose_estimator(_TruePose())
    kinematic = CleanerMapsEnv(action_type="tiles", dynamics="kinematic")
    with pytest.raises(ValueError, match="kinematic"):
        kinematic.set_pose_estimator(_TruePose())
    kinematic.set_pose_estimator(None)  # the truth is always fine
    env = CleanerMapsEnv(action_type="tiles")
    with pytest.raises(ValueError, match="reset.*update"):
        env.set_pose_estimator(object())
    env.reset(seed=0)
    env.set_pose_estimator(_TruePose())  # takes effect at the next reset
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    env.step(0)
