from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats

import robolab  # noqa: F401  (registers the env ids)
from robolab.estimation.bayes import empirical_covariances, linear_mmse
from robolab.estimation.compare import run_estimator
from robolab.estimation.estimator import check_covariance
from robolab.estimation.filters import (
    ESTIMATORS,
    FiniteDifference,
    KalmanFilter,
    LinearMMSEWindow,
    make_estimator,
)
from robolab.estimation.models import ENCODERS, CartPoleModels, simulate
from robolab.sensors import SensorModel

RESET_NOISE = 0.01  # the linear regime: states within a few mm and mrad of upright
SIGMA_FORCE = 1.0
RUNS, STEPS, BURN_IN = 50, 300, 100
N = 4


@pytest.fixture(scope="module")
def env() -> gym.Env:
    return gym.make("robolab/CartPoleContinuous-v0")


@pytest.fixture(scope="module")
def models(env) -> CartPoleModels:
    return CartPoleModels(env)


@pytest.fixture(scope="module")
def sensors(models) -> SensorModel:
    return SensorModel(models.model, names=ENCODERS, seed=1)


@pytest.fixture(scope="module")
def prior(models) -> tuple[np.ndarray, np.ndarray]:
    return models.initial_belief(RESET_NOISE)


@pytest.fixture(scope="module")
def trajectories(models, sensors):
    """LQR on the true state, a known random force on the cart, the two encoders."""
    return simulate(
        models, sensors, RUNS, STEPS, sigma_force=SIGMA_FORCE, reset_noise=RESET_NOISE, seed=11
    )


@pytest.fixture(scope="module")
def kf_run(models, sensors, trajectories, prior):
    kf = make_estimator("kf", models, sensors, sigma_force=SIGMA_FORCE)
    return kf, run_estimator(kf, trajectories, *prior)


# -- models -----------------------------------------------------------------------------------
def _central_jacobians(models: CartPoleModels, x: np.ndarray, u: float, h: float = 1e-6):
    F = np.column_stack(
        [(models.f(x + h * e, u) - models.f(x - h * e, u)) / (2 * h) for e in np.eye(N)]
    )
    B = ((models.f(x, u + h) - models.f(x, u - h)) / (2 * h))[:, None]
    return F, B


def test_linear_model_matches_a_finite_difference_of_the_mujoco_step(models) -> None:
    F, B = _central_jacobians(models, np.zeros(N), 0.0)
    np.testing.assert_allclose(models.A, F, atol=1e-7)
    np.testing.assert_allclose(models.B, B, atol=1e-7)
    assert models.dt == pytest.approx(0.02)
    np.testing.assert_allclose(models.H, np.eye(N)[:2], atol=1e-8)
    # at upright the composed Jacobians are the linear model
    F0, B0 = models.jacobians(np.zeros(N), 0.0)
    np.testing.assert_allclose(F0, models.A, atol=1e-12)
    np.testing.assert_allclose(B0, models.B, atol=1e-12)


def test_jacobians_at_a_moving_state_compose_the_physics_steps(models) -> None:
    x, u = np.array([0.4, 0.3, 0.5, -1.0]), 0.3
    F, B = models.jacobians(x, u)
    Fn, Bn = _central_jacobians(models, x, u)
    np.testing.assert_allclose(F, Fn, atol=1e-6)
    np.testing.assert_allclose(B, Bn, atol=1e-6)
    # away from equilibrium they are not the upright model
    assert np.abs(F - models.A).max() > 1e-3


def test_f_equals_stepping_the_env(env, models) -> None:
    raw = env.unwrapped
    env.reset(seed=0)
    x = np.array([0.1, 0.05, -0.2, 0.3])
    raw.set_state(x)
    for u in (0.4, -0.7, 1.0):
        env.step(np.array([u]))  # float64: the env uses the same number
        x = models.f(x, u)
        np.testing.assert_allclose(raw.state(), x, rtol=0, atol=1e-12)
    # u is clipped as the env clips it
    np.testing.assert_array_equal(models.f(x, 3.0), models.f(x, 1.0))


def test_force_disturbance_enters_like_the_motor(env, models) -> None:
    """A force w (N) on the cart acts as the control w / gear: G = B / gear, Q = G G^T s^2."""
    raw = env.unwrapped
    env.reset(seed=0)
    x = np.array([0.0, 0.02, 0.1, -0.1])
    raw.set_state(x)
    models.apply_force(raw.data, 2.5)
    env.step(np.array([0.0]))
    models.apply_force(raw.data, 0.0)
    np.testing.assert_allclose(raw.state(), models.f(x, 2.5 / models.gear), atol=1e-12)
    np.testing.assert_allclose(models.G, models.B / 10.0)
    Q = models.process_noise(0.5)
    np.testing.assert_allclose(Q, 0.25 * models.G @ models.G.T)
    assert np.linalg.matrix_rank(Q) == 1


def test_simulate_is_the_env_with_the_disturbance(env, models, sensors) -> None:
    traj = simulate(models, sensors, 1, 30, sigma_force=2.0, reset_noise=0.02, seed=5)
    raw = env.unwrapped
    env.reset(seed=0)
    raw.set_state(traj.states[0, 0])
    for t in range(30):
        models.apply_force(raw.data, traj.forces[0, t])
        env.step(np.array([traj.controls[0, t]]))
        np.testing.assert_allclose(raw.state(), traj.states[0, t + 1], atol=1e-12)
    models.apply_force(raw.data, 0.0)
    np.testing.assert_allclose(traj.readings_true[0], traj.states[0, :, :2])
    again = simulate(models, sensors, 1, 30, sigma_force=2.0, reset_noise=0.02, seed=5)
    np.testing.assert_array_equal(again.readings, traj.readings)


# -- the Kalman filter on the linear regime ---------------------------------------------------
def test_kf_rmse_matches_the_riccati_steady_state(models, sensors, kf_run) -> None:
    _, run = kf_run
    sskf = make_estimator("sskf", models, sensors, sigma_force=SIGMA_FORCE)
    e2 = run.errors[:, BURN_IN:] ** 2  # (runs, steps, n)
    per_run = e2.mean(axis=1)  # the runs are independent
    mse = per_run.mean(axis=0)
    se = per_run.std(axis=0, ddof=1) / np.sqrt(RUNS)
    P_ss = np.diag(sskf.P_post)
    # within three Monte Carlo standard errors, and within 5 %
    assert np.all(np.abs(mse - P_ss) < 3 * se), (mse, P_ss, se)
    np.testing.assert_allclose(np.sqrt(mse), np.sqrt(P_ss), rtol=0.05)
    # the filter's own P has converged to the steady state
    np.testing.assert_allclose(run.P[:, -1], np.broadcast_to(sskf.P_post, (RUNS, N, N)), rtol=1e-6)


def test_kf_is_consistent_nees_inside_the_chi_square_band(kf_run) -> None:
    _, run = kf_run
    lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], RUNS * N) / RUNS
    per_step = run.nees()[:, BURN_IN:].mean(axis=0)  # ANEES over the runs, each step
    assert lo < per_step.mean() < hi
    inside = np.mean((per_step > lo) & (per_step < hi))
    assert inside > 0.9, inside
    # NIS: chi-square with m = 2 degrees of freedom on average
    assert np.nanmean(run.nis[:, BURN_IN:]) == pytest.approx(2.0, rel=0.05)


def test_kf_beats_finite_differences_on_velocities(models, sensors, trajectories, prior, kf_run):
    _, kf = kf_run
    fd = run_estimator(make_estimator("fd", models, sensors), trajectories, *prior)
    assert np.all(kf.rmse(BURN_IN)[2:] * 3 < fd.rmse(BURN_IN)[2:])
    assert np.all(kf.rmse(BURN_IN)[:2] < fd.rmse(BURN_IN)[:2])
    # the difference formula: Var(v) = 2 sigma^2 / dt^2 per encoder
    np.testing.assert_allclose(fd.P[0, -1, 2, 2], 2 * 0.002**2 / 0.02**2)
    np.testing.assert_allclose(fd.rmse(BURN_IN)[2:], np.sqrt(2) * 0.002 / 0.02, rtol=0.05)


def test_steady_state_kf_matches_the_kf_once_converged(
    models, sensors, trajectories, prior, kf_run
):
    _, kf = kf_run
    sskf = make_estimator("sskf", models, sensors, sigma_force=SIGMA_FORCE)
    run = run_estimator(sskf, trajectories, *prior)
    np.testing.assert_allclose(run.x_hat[:, -1], kf.x_hat[:, -1], atol=1e-6)
    np.testing.assert_allclose(run.P[:, -1], kf.P[:, -1], rtol=1e-6)
    # started at the steady state, P never moves
    sskf.reset(np.zeros(N), sskf.P_post)
    x, P = sskf.step(0.1, np.array([0.001, -0.002]))
    np.testing.assert_array_equal(P, sskf.P_post)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_ekf_and_ukf_track_as_well_as_the_kf_near_upright(
    name, models, sensors, trajectories, prior, kf_run
) -> None:
    short = simulate(models, sensors, 10, 200, reset_noise=RESET_NOISE, seed=12)
    kf = run_estimator(kf_run[0], short, *prior)
    run = run_estimator(
        make_estimator(name, models, sensors, sigma_force=SIGMA_FORCE), short, *prior
    )
    np.testing.assert_allclose(run.rmse(BURN_IN), kf.rmse(BURN_IN), rtol=0.02)
    assert run.anees(BURN_IN) == pytest.approx(kf.anees(BURN_IN), rel=0.02)


def test_dropped_readings_are_skipped_counted_and_estimates_stay_finite(models, sensors, prior):
    lossy = sensors.copy(seed=3, dropout=0.3)
    traj = simulate(models, lossy, 10, 150, reset_noise=RESET_NOISE, seed=13)
    missing = np.isnan(traj.readings).sum(axis=(1, 2))
    assert missing.sum() > 500
    training = simulate(models, sensors, 20, 150, reset_noise=RESET_NOISE, seed=14)
    for name in ESTIMATORS:
        kw = {"training": training, "k": 5} if name == "lmmse" else {}
        est = make_estimator(name, models, lossy, **kw)
        run = run_estimator(est, traj, *prior)
        assert np.all(np.isfinite(run.x_hat)) and np.all(np.isfinite(run.P)), name
        np.testing.assert_array_equal(run.skipped, missing)
        if name in ("kf", "sskf", "ekf", "ukf"):
            # still consistent, with a larger P than with every reading
            assert 3.0 < run.anees(20) < 5.0, (name, run.anees(20))


def test_nan_and_none_readings_on_single_steps(models, sensors, prior) -> None:
    kf = make_estimator("kf", models, sensors)
    kf.reset(*prior)
    kf.step(0.0, np.array([0.001, np.nan]))
    assert kf.skipped == 1 and kf.skipped_updates == 0 and kf.nis is not None
    P_before = kf.P
    x, P = kf.step(0.0, None)
    assert kf.skipped == 3 and kf.skipped_updates == 1 and kf.nis is None
    assert np.all(np.isfinite(x)) and np.trace(P) > np.trace(P_before)  # predicted only
    kf.step(0.0, [np.nan, np.inf])
    assert kf.skipped == 5 and kf.skipped_updates == 2
    kf.reset(*prior)
    assert kf.skipped == 0


# -- the linear MMSE window -------------------------------------------------------------------
@pytest.fixture(scope="module")
def lmmse(models, sensors):
    training = simulate(models, sensors, 100, STEPS, reset_noise=RESET_NOISE, seed=21)
    return LinearMMSEWindow(models, sensors, 10, training=training), training


def test_lmmse_coefficients_are_linear_mmse_on_its_training_data(lmmse) -> None:
    est, training = lmmse
    Y, Z = LinearMMSEWindow.windows(training, 10)
    assert Y.shape == (100 * (STEPS + 2 - 10), 10 * 2 + 9) and Z.shape == (Y.shape[0], N)
    m = empirical_covariances(Y, Z)
    a, mse = linear_mmse(m.C_Y, m.C_YZ, m.sigma_Z2)
    np.testing.assert_allclose(est.a, a, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(est.theoretical_mse, np.diag(mse), rtol=1e-10)
    # the window's layout: the first training window is z_0..z_9, u_0..u_8, for x_9
    np.testing.assert_array_equal(Y[0, :20], training.readings[0, :10].reshape(-1))
    np.testing.assert_array_equal(Y[0, 20:], training.controls[0, :9])
    np.testing.assert_array_equal(Z[0], training.states[0, 9])


def test_lmmse_empirical_mse_on_fresh_data_matches_its_theoretical_mse(
    lmmse, trajectories, prior
) -> None:
    est, _ = lmmse
    run = run_estimator(est, trajectories, *prior)  # fresh: another seed
    mse = run.rmse(est.k - 1) ** 2
    np.testing.assert_allclose(mse, est.theoretical_mse, rtol=0.1)
    # its reported P for a full window is the theoretical error covariance
    np.testing.assert_allclose(run.P[0, -1], est.mse)


def test_lmmse_uses_what_is_there_before_the_window_fills(lmmse, models, prior) -> None:
    est, _ = lmmse
    est.reset(*prior)
    est.update(np.array([0.001, 0.0]))
    P1 = est.P
    for _ in range(12):
        est.step(0.0, np.array([0.001, 0.0]))
    assert np.all(np.diag(est.P) <= np.diag(P1) + 1e-15)
    assert np.all(np.diag(est.P) < np.diag(P1))  # more readings, smaller error
    np.testing.assert_allclose(est.P, est.mse)


# -- bad input --------------------------------------------------------------------------------
def test_unknown_estimator_lists_the_names(models, sensors) -> None:
    with pytest.raises(ValueError, match="fd, kf, sskf, ekf, ukf, lmmse"):
        make_estimator("particle", models, sensors)


def test_sensors_must_match_the_models(models) -> None:
    all_four = SensorModel(models.model)
    with pytest.raises(ValueError, match="the models measure"):
        make_estimator("kf", models, all_four)


@pytest.mark.parametrize(
    "P0, message",
    [
        (np.diag([1.0, 1.0, 1.0, -1.0]), "P0 must be positive definite"),
        (np.zeros((4, 4)), "P0 must be positive definite"),
        (np.eye(4) + np.triu(np.ones((4, 4)), 1) * 0.1, "P0 must be symmetric"),
        (np.eye(3), "P0 must have shape (4, 4)"),
        (np.full((4, 4), np.nan), "P0 must be finite"),
    ],
)
@pytest.mark.parametrize("name", ESTIMATORS[:5])
def test_bad_prior_covariance(name, models, sensors, P0, message) -> None:
    est = make_estimator(name, models, sensors)
    with pytest.raises(ValueError) as err:
        est.reset(np.zeros(N), P0)
    assert message in str(err.value)


def test_bad_noise_covariances(models, sensors) -> None:
    Q = models.process_noise(1.0)
    R = sensors.noise_covariance()
    with pytest.raises(ValueError, match="R must be positive definite"):
        KalmanFilter(models, np.diag([1e-6, 0.0]), Q)
    with pytest.raises(ValueError, match="R must be symmetric"):
        KalmanFilter(models, R + [[0, 1e-6], [0, 0]], Q)
    with pytest.raises(ValueError, match="R must have shape"):
        FiniteDifference(models, np.eye(3))
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        KalmanFilter(models, R, -Q)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        KalmanFilter(models, R, Q + np.triu(np.ones((4, 4)), 1) * 1e-3)
    # noise-free sensors give a singular R
    silent = SensorModel(models.model, names=ENCODERS, noise_scale=0.0)
    with pytest.raises(ValueError, match="R must be positive definite"):
        make_estimator("ekf", models, silent)
    # the rank-1 force Q is accepted, a strict check would refuse it
    check_covariance("Q", Q, 4, definite=False)
    with pytest.raises(ValueError, match="Q must be positive definite"):
        check_covariance("Q", Q, 4)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_bad_measurement_and_control(name, models, sensors, prior, lmmse) -> None:
    kw = {"training": lmmse[1]} if name == "lmmse" else {}
    est = make_estimator(name, models, sensors, **kw)
    est.reset(*prior)
    with pytest.raises(ValueError, match=r"z must have shape \(2,\)"):
        est.update(np.zeros(3))
    with pytest.raises(ValueError, match="u must be finite"):
        est.predict(np.nan)
    with pytest.raises(ValueError, match="u must be one number"):
        est.predict(np.zeros(2))
    with pytest.raises(ValueError, match="x0 must have shape"):
        est.reset(np.zeros(3), prior[1])
    x, P = est.step(0.0, np.array([0.0, 0.001]))
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(P)) and np.allclose(P, P.T)
