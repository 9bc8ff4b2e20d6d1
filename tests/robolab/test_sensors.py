from __future__ import annotations

import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import robolab  # noqa: F401  (registers the env ids)
from robolab import assets
from robolab.sensors import SensorModel, SensorObservation

ALL = ("cart_position", "pole_angle", "cart_velocity", "pole_angular_velocity")
MJCF_SIGMA = np.array([0.002, 0.002, 0.02, 0.02])  # the noise attributes of cartpole.xml
STATE = np.array([0.3, -0.1, 0.5, 1.2])  # [x, theta, x_dot, theta_dot]


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return assets.load_model("cartpole")


@pytest.fixture
def data(model: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = STATE[:2], STATE[2:]
    mujoco.mj_forward(model, d)
    return d


def _reads(sensors: SensorModel, data: mujoco.MjData, n: int) -> np.ndarray:
    return np.array([sensors.read(data, forward=False) for _ in range(n)])


def test_defaults_read_every_sensor_with_the_mjcf_sigma(model, data) -> None:
    sensors = SensorModel(model, seed=0)
    assert sensors.names == ALL and sensors.size == 4
    np.testing.assert_allclose(sensors.sigma, MJCF_SIGMA)
    np.testing.assert_allclose(sensors.read_true(data), STATE)
    y = _reads(sensors, data, 20_000)
    # sample std within 3 % (its own relative error is 1/sqrt(2N) = 0.5 %); unbiased mean
    np.testing.assert_allclose(y.std(axis=0), MJCF_SIGMA, rtol=0.03)
    assert np.all(np.abs(y.mean(axis=0) - STATE) < 4 * MJCF_SIGMA / np.sqrt(len(y)))
    np.testing.assert_allclose(np.diag(sensors.noise_covariance()), MJCF_SIGMA**2)


def test_noise_scale_scalar_and_per_sensor(model, data) -> None:
    assert np.allclose(SensorModel(model, noise_scale=2.5).sigma, 2.5 * MJCF_SIGMA)
    sensors = SensorModel(model, noise_scale={"pole_angle": 3.0, "cart_velocity": 0.0}, seed=1)
    np.testing.assert_allclose(sensors.sigma, MJCF_SIGMA * [1, 3, 0, 1])
    y = _reads(sensors, data, 5_000)
    np.testing.assert_allclose(y.std(axis=0)[[0, 1, 3]], sensors.sigma[[0, 1, 3]], rtol=0.05)
    assert np.all(y[:, 2] == STATE[2])  # no noise: the exact reading
    silent = SensorModel(model, noise_scale=0.0)
    np.testing.assert_array_equal(silent.read(data), STATE)


def test_subset_and_order_of_names(model, data) -> None:
    sensors = SensorModel(model, names=["pole_angular_velocity", "cart_position"], noise_scale=0)
    assert sensors.names == ("pole_angular_velocity", "cart_position")
    np.testing.assert_array_equal(sensors.read(data), STATE[[3, 0]])
    np.testing.assert_allclose(sensors.sigma, MJCF_SIGMA[[3, 0]] * 0)


def test_bias_shifts_the_mean(model, data) -> None:
    bias = {"cart_position": 0.01, "pole_angular_velocity": -0.3}
    sensors = SensorModel(model, bias=bias, seed=2)
    y = _reads(sensors, data, 10_000)
    expected = STATE + [0.01, 0.0, 0.0, -0.3]
    assert np.all(np.abs(y.mean(axis=0) - expected) < 4 * MJCF_SIGMA / np.sqrt(len(y)))
    np.testing.assert_allclose(sensors.bias, [0.01, 0, 0, -0.3])


def test_quantization_rounds_to_the_resolution(model, data) -> None:
    q = {"cart_position": 0.001, "pole_angle": 2 * np.pi / 4096}
    exact = SensorModel(model, noise_scale=0.0, quantization=q)
    y = exact.read(data)
    np.testing.assert_allclose(
        y[:2], np.round(STATE[:2] / exact.quantization[:2]) * exact.quantization[:2]
    )
    assert y[0] == pytest.approx(0.3) and abs(y[1] - STATE[1]) <= np.pi / 4096
    np.testing.assert_array_equal(y[2:], STATE[2:])
    noisy = SensorModel(model, quantization=q, seed=3)
    Y = _reads(noisy, data, 2_000)
    steps = Y[:, :2] / noisy.quantization[:2]
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    # the effective variance adds the rounding error, q^2 / 12
    R = noisy.noise_covariance()
    assert R[1, 1] == pytest.approx(0.002**2 + (2 * np.pi / 4096) ** 2 / 12)


def test_dropout_makes_whole_readings_nan_at_the_given_rate(model, data) -> None:
    sensors = SensorModel(model, dropout=0.2, seed=4)
    y = _reads(sensors, data, 10_000)
    rate = np.isnan(y).mean(axis=0)
    # binomial standard error sqrt(0.2 * 0.8 / 1e4) = 0.004
    np.testing.assert_allclose(rate, 0.2, atol=0.02)
    finite = y[~np.isnan(y[:, 0]), 0]
    assert finite.std() == pytest.approx(0.002, rel=0.05)
    # independent per sensor: both missing about 0.2^2 of the time
    assert np.mean(np.isnan(y[:, 0]) & np.isnan(y[:, 1])) == pytest.approx(0.04, abs=0.01)
    only = SensorModel(model, dropout={"pole_angle": 0.5}, seed=4)
    y = _reads(only, data, 2_000)
    assert not np.isnan(y[:, [0, 2, 3]]).any()
    assert np.isnan(y[:, 1]).mean() == pytest.approx(0.5, abs=0.05)


def test_seeded_reproducibility(model, data) -> None:
    a = _reads(SensorModel(model, dropout=0.1, seed=7), data, 50)
    b = _reads(SensorModel(model, dropout=0.1, seed=7), data, 50)
    c = _reads(SensorModel(model, dropout=0.1, seed=8), data, 50)
    np.testing.assert_array_equal(a, b)  # NaN in the same places too
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))
    sensors = SensorModel(model, seed=7)
    first = _reads(sensors, data, 5)
    sensors.seed(7)
    np.testing.assert_array_equal(_reads(sensors, data, 5), first)
    copy = sensors.copy(seed=7)
    np.testing.assert_array_equal(_reads(copy, data, 5), first)
    assert copy.copy(dropout=0.5).dropout.tolist() == [0.5] * 4


def test_read_refreshes_the_stale_sensordata_after_a_step(model) -> None:
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = [0.0, 0.1], [0.2, -0.5], [0.7]
    twin = mujoco.MjData(model)
    twin.qpos[:], twin.qvel[:], twin.ctrl[:] = d.qpos, d.qvel, d.ctrl
    sensors = SensorModel(model, noise_scale=0.0)
    for _ in range(5):
        mujoco.mj_step(model, d, nstep=2)
        mujoco.mj_step(model, twin, nstep=2)
        # MuJoCo's sensordata lag one physics step behind the state after mj_step ...
        assert not np.allclose(d.sensordata[:2], d.qpos)
        # ... and read() reports the current state
        np.testing.assert_array_equal(sensors.read(d), np.concatenate([d.qpos, d.qvel]))
    # the mj_forward in read() changed nothing: the trajectories are identical
    np.testing.assert_array_equal(d.qpos, twin.qpos)
    np.testing.assert_array_equal(d.qvel, twin.qvel)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"names": ["cart_position", "wheel"]}, "unknown sensor(s) 'wheel'"),
        ({"names": ["pole_angle", "pole_angle"]}, "more than once"),
        ({"names": []}, "no sensors"),
        ({"noise_scale": -1.0}, "noise_scale must be >= 0"),
        ({"noise_scale": {"pole_angle": -0.5}}, "noise_scale must be >= 0"),
        ({"noise_scale": {"gyro": 1.0}}, "not read: 'gyro'"),
        ({"noise_scale": float("nan")}, "must be finite"),
        ({"bias": {"pole_angle": [1.0, 2.0]}}, "must be a number or 1 numbers"),
        ({"quantization": -0.1}, "quantization must be >= 0"),
        ({"dropout": 1.0}, "dropout must be a probability in [0, 1)"),
        ({"dropout": -0.1}, "dropout must be a probability in [0, 1)"),
        ({"dropout": {"cart_velocity": 1.5}}, "cart_velocity: 1.5"),
        ({"names": ["pole_angle"], "bias": {"cart_position": 1.0}}, "not read: 'cart_position'"),
    ],
)
def test_bad_arguments(model, kwargs, message) -> None:
    with pytest.raises(ValueError) as err:
        SensorModel(model, **kwargs)
    assert message in str(err.value)


def test_unknown_names_list_the_available_sensors(model) -> None:
    with pytest.raises(ValueError, match="'cart_velocity', 'pole_angular_velocity'"):
        SensorModel(model, names=["tachometer"])


# -- the wrapper ----------------------------------------------------------------------------
def _wrapped(**kwargs) -> SensorObservation:
    return SensorObservation(gym.make("robolab/CartPoleContinuous-v0"), **kwargs)


def test_wrapper_spaces_and_info() -> None:
    env = _wrapped(names=["cart_position", "pole_angle"])
    assert env.observation_space.shape == (2,)
    assert env.observation_space.dtype == np.float64
    assert _wrapped().observation_space.shape == (4,)
    obs, info = env.reset(seed=3)
    assert obs.shape == (2,) and env.observation_space.contains(obs)
    truth = info["state"]
    np.testing.assert_allclose(info["sensors_true"], truth[:2])
    assert np.all(np.abs(obs - truth[:2]) < 5 * 0.002) and not np.array_equal(obs, truth[:2])
    for _ in range(10):
        obs, _, _, _, info = env.step(np.array([0.3]))
        raw = env.unwrapped
        np.testing.assert_allclose(info["state"], raw.state())
        np.testing.assert_allclose(info["sensors_true"], raw.state()[:2])  # current, not stale
        assert np.all(np.abs(obs - info["sensors_true"]) < 5 * 0.002)


def test_wrapper_is_seeded_by_reset() -> None:
    a, b = _wrapped(dropout=0.2), _wrapped(dropout=0.2)
    runs = []
    for env, seed in ((a, 5), (b, 5), (b, 6)):
        obs, _ = env.reset(seed=seed)
        seq = [obs] + [env.step(np.array([0.1]))[0] for _ in range(20)]
        runs.append(np.nan_to_num(np.array(seq), nan=99.0))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    assert (runs[0] == 99.0).any()  # some readings were dropped


def test_wrapper_passes_gymnasiums_env_checker() -> None:
    env = _wrapped(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # infinite Box bounds, checking a wrapped env
        check_env(env, skip_render_check=True)


def test_wrapper_needs_a_mujoco_env_and_valid_arguments() -> None:
    with pytest.raises(ValueError, match="needs a MuJoCo env"):
        SensorObservation(gym.make("robolab/GridRoom-v0"))
    with pytest.raises(ValueError, match="dropout"):
        _wrapped(dropout=1.0)
