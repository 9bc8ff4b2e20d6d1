"""The wrappers that show a policy the estimate: by hand, truth in info, seeding, check_env,
and a run that names one (train, then evaluate from its directory)."""

from __future__ import annotations

import copy
import json
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import robolab  # noqa: F401  (registers the ids)
from robolab import planning
from robolab.cli import main
from robolab.controllers import LQRController
from robolab.estimation.filters import make_estimator
from robolab.estimation.models import ENCODERS, CartPoleModels
from robolab.estimation.observe import (
    _OBSERVE_STREAM,
    CartPoleEstimate,
    CleanerPoseEstimate,
    KalmanObservation,
    LocalizerPose,
    RawObservation,
    TilePoseEstimate,
)
from robolab.estimation.odometry import _sensor_model
from robolab.layouts import get_layout
from robolab.sensors import SensorModel
from robolab.training.policies import load_policy
from robolab.training.wrappers import resolve_wrapper


def _run(env: gym.Env, policy, steps: int, seed: int = 0) -> tuple[list, list]:
    obs, info = env.reset(seed=seed)
    observations, infos = [obs], [info]
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, infos


@pytest.mark.parametrize("observe", ["kf", "raw"])
def test_the_cartpole_observation_is_the_filter_driven_by_hand(observe) -> None:
    env = CartPoleEstimate(gym.make("robolab/CartPoleContinuous-v0"), observe=observe)
    # the same env, sensors and filter, driven here
    raw = gym.make("robolab/CartPoleContinuous-v0").unwrapped
    models = CartPoleModels(raw, ENCODERS)
    sensors = SensorModel(raw.model, ENCODERS, seed=[7, _OBSERVE_STREAM])
    est = make_estimator("fd" if observe == "raw" else "kf", models, sensors)

    obs, _ = env.reset(seed=7)
    raw.reset(seed=7)
    est.reset(*models.initial_belief())
    est.update(sensors.read(raw.data))
    np.testing.assert_array_equal(obs, est.x)
    actions = [0.3, -0.5, 1.0, 2.0, -0.2]  # 2.0 is clipped to 1 by the env: u is what it applied
    for a in actions:
        obs, *_ = env.step(np.array([a], dtype=np.float32))
        raw.step(np.array([a], dtype=np.float32))
        est.step(float(np.clip(np.float32(a), -1, 1)), sensors.read(raw.data))
        np.testing.assert_allclose(obs, est.x, rtol=0, atol=1e-12)


def test_truth_stays_in_info_and_the_filter_beats_the_raw_readings() -> None:
    lqr = LQRController(gym.make("robolab/CartPoleContinuous-v0"))
    rms = {}
    for observe in ("kf", "raw"):
        env = CartPoleEstimate(gym.make("robolab/CartPoleContinuous-v0"), observe=observe)
        observations, infos = _run(env, lqr, 200)
        assert len(observations) == 201  # LQR on the estimate balances
        for obs, info in zip(observations, infos, strict=True):
            np.testing.assert_array_equal(obs, info["estimate"])
            np.testing.assert_allclose(info["estimate_error"], obs - info["state"], atol=1e-12)
        truth = np.array([i["state"] for i in infos])
        assert np.abs(truth[:, 2:]).max() > 0.05  # the state moves: the errors mean something
        rms[observe] = np.sqrt(np.mean(np.square([i["estimate_error"] for i in infos]), axis=0))
    # measured: kf (1.0e-3, 1.2e-3, 0.016, 0.022), raw (2.1e-3, 1.9e-3, 0.15, 0.13)
    assert np.all(rms["kf"][2:] < 0.3 * rms["raw"][2:])
    assert np.all(rms["raw"][:2] < 0.01)


def test_seeded_episodes_repeat_and_other_seeds_differ() -> None:
    env = KalmanObservation(gym.make("robolab/CartPole-v0"))
    policy = [0, 1] * 10
    a, _ = _run(env, lambda obs: policy.pop() if policy else 0, 15, seed=3)
    policy = [0, 1] * 10
    b, _ = _run(env, lambda obs: policy.pop() if policy else 0, 15, seed=3)
    np.testing.assert_array_equal(np.array(a), np.array(b))
    c, _ = _run(env, lambda obs: 0, 1, seed=4)
    assert not np.allclose(a[0], c[0])


def test_bad_arguments_are_one_line() -> None:
    with pytest.raises(ValueError, match="observe must be one of"):
        CartPoleEstimate(gym.make("robolab/CartPole-v0"), observe="magic")
    with pytest.raises(ValueError, match="wraps a cart-pole env"):
        CartPoleEstimate(gym.make("robolab/Cleaner-v0"))
    with pytest.raises(ValueError, match="continuous cleaner"):
        CleanerPoseEstimate(gym.make("robolab/CleanerDiscrete-v0"))
    with pytest.raises(ValueError, match="pose_source must be one of"):
        CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source="gps")
    with pytest.raises(ValueError, match="needs the cleaner's own Box observation"):
        CleanerPoseEstimate(gym.wrappers.TimeAwareObservation(gym.make("robolab/Cleaner-v0")))


@pytest.mark.parametrize(
    "make",
    [
        lambda: KalmanObservation(gym.make("robolab/CartPole-v0")),
        lambda: RawObservation(gym.make("robolab/CartPoleSwingup-v0")),
        lambda: CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source="ekf"),
    ],
)
def test_check_env(make) -> None:
    with pytest.warns(UserWarning):  # gymnasium's note that a wrapper is checked
        check_env(make(), skip_render_check=True)


def _drive(obs: np.ndarray) -> np.ndarray:
    return np.array([0.5, 0.6], dtype=np.float32)  # a gentle left curve


def test_the_cleaner_with_the_true_pose_is_the_env_itself() -> None:
    plain, _ = _run(gym.make("robolab/Cleaner-v0"), _drive, 30, seed=2)
    wrapped, infos = _run(
        CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), "true"), _drive, 30, 2
    )
    np.testing.assert_array_equal(np.array(plain), np.array(wrapped))
    for obs, info in zip(wrapped, infos, strict=True):
        x, y, h = info["pose_true"]
        np.testing.assert_allclose(obs[:4], (x, y, np.cos(h), np.sin(h)), atol=1e-12)


@pytest.mark.parametrize("source", ["ekf", "dead-reckoning"])
def test_the_cleaner_sees_its_localiser_and_the_truth_stays_in_info(source) -> None:
    env = CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source=source)
    observations, infos = _run(env, _drive, 60, seed=1)
    raw = env.unwrapped
    x = env.estimator.x
    obs, info = observations[-1], infos[-1]
    np.testing.assert_allclose(obs[:4], (x[0], x[1], np.cos(x[2]), np.sin(x[2])), atol=1e-12)
    np.testing.assert_allclose(
        info["pose_true"], (*raw.robot_position(), raw.robot_heading()), atol=1e-12
    )
    error = np.array([i["estimate_error"] for i in infos])
    moved = np.hypot(*(infos[-1]["pose_true"][:2] - infos[0]["pose_true"][:2]))
    assert moved > 0.5
    # an estimate, not the truth: off by a little, not by nothing and not by much
    assert 1e-5 < np.abs(error[1:, :2]).max() < 0.1
    # the patch and the cleaned fraction are the robot's own map, close to the true one
    assert info["coverage_believed"] == obs[-1]
    assert abs(info["coverage_believed"] - info["coverage"]) < 0.02


def test_a_run_names_the_wrapper_and_evaluate_rebuilds_it(tmp_path, capsys) -> None:
    argv = ["train", "--runs", str(tmp_path / "runs"), "--json", "--env", "robolab/CartPole-v0"]
    argv += ["--algo", "q-learning", "--episodes", "6", "--seed", "1", "eval_every=3"]
    argv += ["eval_episodes=1", "env_wrapper=robolab.estimation.observe:RawObservation"]
    assert main(argv) == 0
    run = Path(json.loads(capsys.readouterr().out)["run"])
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["env_wrapper"] == "robolab.estimation.observe:RawObservation"
    env, _ = load_policy(run)
    inner = env
    while not isinstance(inner, CartPoleEstimate):
        inner = inner.env
    assert inner.observe == "raw"
    assert main(["evaluate", str(run), "--episodes", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 2 and result["mean_return"] > 0


def test_a_bad_wrapper_fails_before_training(tmp_path, capsys) -> None:
    argv = ["train", "--runs", str(tmp_path / "runs"), "--env", "robolab/CartPole-v0"]
    argv += ["--algo", "q-learning", "env_wrapper=robolab.estimation.observe:NoSuchWrapper"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "NoSuchWrapper" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


# -- the tile cleaner on its own pose estimate (TilePoseEstimate) ----------------------------
def _walk_moves(layout: str, heading: int) -> list[int]:
    """The exact minimum covering walk of ``layout`` as tile moves from ``heading``."""
    tiles = planning.exact_coverage(get_layout(layout).without_push_tiles()).tiles
    cardinal = {(0, 1): 0, (-1, 0): 1, (0, -1): 2, (1, 0): 3}
    moves = []
    for a, b in zip(tiles, tiles[1:], strict=False):
        d = cardinal[(b[0] - a[0], b[1] - a[1])]
        moves.append({0: 0, 1: 1, 3: 2, 2: 3}[(d - heading) % 4])  # forward, left, right, back
        heading = d
    return moves


def _tiles(pose_source: str, layout: str = "seed-room-a", **kwargs) -> TilePoseEstimate:
    return TilePoseEstimate(
        gym.make("robolab/CleanerTiles-v0", layout=layout), pose_source=pose_source, **kwargs
    )


def _tile_episode(env: gym.Env, moves: list[int], seed: int = 0) -> tuple[list, list]:
    obs, info = env.reset(seed=seed)
    observations, infos = [obs], [info]
    for move in moves:
        obs, _, terminated, truncated, info = env.step(move)
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, infos


@pytest.fixture(scope="module")
def tile_episodes() -> dict[str, tuple]:
    """20 moves of seed-room-a's exact walk under each pose source (seed 0)."""
    out = {}
    for source in ("true", "ekf", "dead-reckoning"):
        env = _tiles(source)
        moves = _walk_moves("seed-room-a", 1)[:20]  # the entrance faces north
        out[source] = (env, *_tile_episode(env, moves))
    return out


def test_tiles_with_the_true_pose_are_the_env_itself(tile_episodes) -> None:
    plain = gym.make("robolab/CleanerTiles-v0", layout="seed-room-a")
    observations, infos = _tile_episode(plain, _walk_moves("seed-room-a", 1)[:20])
    assert plain.unwrapped.move_heading == tile_episodes["true"][0].unwrapped.move_heading
    _, wrapped, winfos = tile_episodes["true"]
    assert len(wrapped) == len(observations) == 21
    for a, b in zip(observations, wrapped, strict=True):
        np.testing.assert_array_equal(a["maps"], b["maps"])
        np.testing.assert_array_equal(a["vector"], b["vector"])
    assert winfos[-1]["coverage"] == infos[-1]["coverage"]
    assert all(i["position_error"] == 0.0 for i in winfos)


def test_tiles_on_the_ekf_stay_within_a_few_cm_and_believe_their_own_coverage(
    tile_episodes,
) -> None:
    env, observations, infos = tile_episodes["ekf"]
    raw = env.unwrapped
    errors = np.array([i["position_error"] for i in infos])
    # measured 2.9 mm mean, 10.7 mm max over these 20 moves
    assert len(infos) == 21 and 5e-4 < errors.mean() and errors.max() < 0.02
    last, obs = infos[-1], observations[-1]
    x = env.estimator.x
    assert last["pose_believed"] == pytest.approx(tuple(x), abs=1e-12)
    assert last["pose_true"] == pytest.approx((*raw.robot_position(), raw.robot_heading()))
    # the robot's own grid, swept at its believed poses: a grid apart from the truth's, and
    # with the EKF's millimetres of error (cells are 0.125 m) within a few cells of it
    believed, true = raw.coverage_believed, raw.coverage
    assert believed is not true and believed.cleaned is not true.cleaned
    assert last["coverage_believed"] == believed.fraction
    assert np.count_nonzero(believed.cleaned != true.cleaned) <= 0.01 * true.count
    assert obs["vector"][-2] == pytest.approx(believed.fraction)
    np.testing.assert_array_equal(raw.maps.cleaned, believed.cleaned)
    np.testing.assert_array_equal(obs["maps"], raw.maps.observe(*last["pose_believed"]))
    # it steers by the estimate: the true path leaves the true-pose one
    _, _, true_infos = tile_episodes["true"]
    assert last["pose_true"] != true_infos[-1]["pose_true"]
    assert np.all(last["estimate_std"] > 0) and "estimate_failed" not in last


def test_dead_reckoning_drifts_more_than_the_ekf(tile_episodes) -> None:
    ekf = np.array([i["position_error"] for i in tile_episodes["ekf"][2]])
    dr = np.array([i["position_error"] for i in tile_episodes["dead-reckoning"][2]])
    # measured over these 20 moves: EKF 2.9 / 10.7 mm (mean / max), dead reckoning 72 / 131 mm
    assert dr.mean() > 5 * ekf.mean() and dr.max() > 0.03
    headings = [abs(i["heading_error"]) for i in tile_episodes["dead-reckoning"][2]]
    assert max(headings) > 0.01
    # its believed coverage leaves the truth (measured: 16 cells of 281, 0.579 against 0.567)
    raw = tile_episodes["dead-reckoning"][0].unwrapped
    differ = np.count_nonzero(raw.coverage_believed.cleaned != raw.coverage.cleaned)
    assert differ > 0.05 * raw.coverage.count
    last = tile_episodes["dead-reckoning"][2][-1]
    assert last["coverage_believed"] != last["coverage"]


def test_tile_estimates_are_seeded_and_copies_step_identically() -> None:
    moves = [0, 0, 2, 0, 1, 0]
    a = _tiles("ekf")
    _, infos_a = _tile_episode(a, moves[:3], seed=5)
    copy_ = copy.deepcopy(a)
    unpickled = pickle.loads(pickle.dumps(a))
    for env in (a, copy_, unpickled):
        assert env.unwrapped.pose_estimator is env.localizer
    rest = [[env.step(m)[4]["pose_believed"] for m in moves[3:]] for env in (a, copy_, unpickled)]
    assert rest[0] == rest[1] == rest[2]
    _, infos_b = _tile_episode(_tiles("ekf"), moves[:3], seed=5)
    _, infos_c = _tile_episode(_tiles("ekf"), moves[:3], seed=6)
    assert [i["pose_believed"] for i in infos_a] == [i["pose_believed"] for i in infos_b]
    assert infos_a[-1]["pose_believed"] != infos_c[-1]["pose_believed"]


def test_tile_pose_estimate_passes_check_env() -> None:
    with pytest.warns(UserWarning):  # gymnasium's note that a wrapper is checked
        check_env(_tiles("ekf"), skip_render_check=True)
    sb3_check_env(_tiles("dead-reckoning"), warn=True)


def test_tile_pose_estimate_refusals_and_env_wrapper_spec() -> None:
    with pytest.raises(ValueError, match="kinematic"):
        TilePoseEstimate(gym.make("robolab/CleanerTiles-v0", dynamics="kinematic"))
    TilePoseEstimate(gym.make("robolab/CleanerTiles-v0", dynamics="kinematic"), "true")
    with pytest.raises(ValueError, match="CleanerPoseEstimate"):
        TilePoseEstimate(gym.make("robolab/CleanerMaps-v0"))
    with pytest.raises(ValueError, match="pose_source must be one of"):
        _tiles("gps")
    with pytest.raises(ValueError, match="pose_source must be one of"):
        LocalizerPose("true")
    # as a run's env_wrapper names it
    wrap = resolve_wrapper({"robolab.estimation.observe:TilePoseEstimate": {"pose_source": "ukf"}})
    env = wrap(gym.make("robolab/CleanerTiles-v0"))
    assert env.pose_source == "ukf" and type(env.estimator).__name__ == "UKFLocalization"
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert 0 < info["position_error"] < 0.02


def test_random_rooms_rebuild_the_localiser() -> None:
    env = _tiles("ekf", layout="random-5x5")
    env.reset(seed=0)
    first = env.estimator.range_model.boxes.copy()
    env.step(0)
    env.reset(seed=1)
    second = env.estimator.range_model.boxes
    assert env.unwrapped.layout.name != "random-5x5"
    # the sensors are read with the new room's model (mj_forward on the old one would read
    # the new data with another room's sizes)
    assert _sensor_model(env.unwrapped, 1.0).model is env.unwrapped.model
    assert first.shape != second.shape or not np.array_equal(first, second)
    _, _, _, _, info = env.step(0)
    assert info["position_error"] < 0.02


# -- the particle filter, not told the start -------------------------------------------------
def test_the_cleaner_on_a_particle_filter_finds_itself_and_maps_only_when_sure() -> None:
    env = CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source="pf")
    assert env.start == "unknown"
    obs, info = env.reset(seed=2)
    # the uniform belief: its mean anywhere, its spread the room's; nothing mapped yet
    assert info["position_error"] > 0.3 and info["estimate_std"][0] > 0.5
    assert info["coverage_believed"] == 0.0
    errors = []
    for _ in range(60):
        obs, _, terminated, truncated, info = env.step(_drive(obs))
        errors.append(info["position_error"])
    # measured (seed 2): within 1 cm after 0.35 s, 2.4 mm at the end
    assert max(errors[-40:]) < 0.02
    assert abs(info["coverage_believed"] - info["coverage"]) < 0.02
    # seeded: the same episode again; told the start, the filter starts there
    again = CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source="pf")
    _, first = again.reset(seed=2)
    assert first["estimate"] == pytest.approx(_run_first(env, 2)["estimate"])
    told = CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source="pf", start="known")
    _, info = told.reset(seed=2)
    assert info["position_error"] < 0.05 and info["coverage_believed"] > 0
    with pytest.raises(ValueError, match="start must be one of"):
        CleanerPoseEstimate(gym.make("robolab/Cleaner-v0"), pose_source="pf", start="maybe")


def _run_first(env: gym.Env, seed: int) -> dict:
    return env.reset(seed=seed)[1]


def test_tiles_on_a_particle_filter_not_told_the_start() -> None:
    env = _tiles("pf")
    assert env.localizer.start == "unknown"
    _, info = env.reset(seed=0)
    raw = env.unwrapped
    # the spread belief is not sure: the robot's own coverage map stays empty
    assert not env.localizer.sure and raw.coverage_believed.fraction == 0.0
    _, infos = _tile_episode(env, _walk_moves("seed-room-a", 1)[:6])
    errors = np.array([i["position_error"] for i in infos[1:]])
    # measured (seed 0): 3.5 mm at the end of the first move, 4.9 mm at worst after it
    assert errors.max() < 0.03 and env.localizer.sure
    assert abs(infos[-1]["coverage_believed"] - infos[-1]["coverage"]) < 0.05
