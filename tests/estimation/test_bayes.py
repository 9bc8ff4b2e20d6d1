from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from robolab.estimation.bayes import (
    GridPosterior,
    empirical_covariances,
    estimate_bias,
    gaussian_posterior,
    linear_mmse,
    linear_mmse_from_samples,
    uniform_map,
    uniform_posterior,
)

# Z ~ N(0, sigma_Z^2) seen through three sensors Y_i = Z + N_i, N_i ~ N(0, sigma_i^2)
# independent: C_Y = sigma_Z^2 1 1^T + diag(sigma_i^2), C_YZ = sigma_Z^2 1.
SIGMA_Z2 = 2.0
SIGMA_I2 = np.array([0.5, 1.0, 4.0])


def _sensor_covariances() -> tuple[np.ndarray, np.ndarray]:
    ones = np.ones(3)
    return SIGMA_Z2 * np.outer(ones, ones) + np.diag(SIGMA_I2), SIGMA_Z2 * ones


def _sensor_closed_form() -> tuple[np.ndarray, float]:
    # By hand (Sherman-Morrison): a_i = (sigma_Z^2 / sigma_i^2) / (1 + sigma_Z^2 sum_j 1/sigma_j^2)
    # and mse = 1 / (1/sigma_Z^2 + sum_j 1/sigma_j^2).
    precision = 1.0 / SIGMA_Z2 + np.sum(1.0 / SIGMA_I2)
    a = (SIGMA_Z2 / SIGMA_I2) / (1.0 + SIGMA_Z2 * np.sum(1.0 / SIGMA_I2))
    return a, 1.0 / precision


def _sensor_samples(N: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    Z = rng.normal(0.0, math.sqrt(SIGMA_Z2), N)
    Y = Z[:, None] + rng.normal(0.0, np.sqrt(SIGMA_I2), (N, 3))
    return Y, Z


# -- linear MMSE -----------------------------------------------------------------------------
def test_linear_mmse_matches_the_closed_form() -> None:
    C_Y, C_YZ = _sensor_covariances()
    a, mse = linear_mmse(C_Y, C_YZ, SIGMA_Z2)
    a_ref, mse_ref = _sensor_closed_form()
    np.testing.assert_allclose(a, a_ref, rtol=1e-12)
    assert mse == pytest.approx(mse_ref, rel=1e-12)
    # Orthogonality principle: E[(Z - a^T Y) Y] = C_YZ - C_Y a = 0.
    np.testing.assert_allclose(C_YZ - C_Y @ a, 0.0, atol=1e-12)


def test_linear_mmse_vector_target_is_columnwise() -> None:
    C_Y, C_YZ = _sensor_covariances()
    # Z2 = 3 Z: its coefficients are 3 a, its error 9 mse, the cross error 3 mse.
    C_YZ2 = np.stack([C_YZ, 3 * C_YZ], axis=1)
    C_Z = SIGMA_Z2 * np.array([[1.0, 3.0], [3.0, 9.0]])
    a, mse = linear_mmse(C_Y, C_YZ2, C_Z)
    a_ref, mse_ref = _sensor_closed_form()
    np.testing.assert_allclose(a, np.stack([a_ref, 3 * a_ref], axis=1), rtol=1e-12)
    np.testing.assert_allclose(mse, mse_ref * np.array([[1, 3], [3, 9]]), rtol=1e-10)


def test_linear_mmse_from_samples_converges_to_the_formula() -> None:
    a_ref, mse_ref = _sensor_closed_form()
    errors = []
    for N in (1_000, 200_000):
        fit = linear_mmse_from_samples(*_sensor_samples(N, seed=1))
        errors.append(np.abs(fit.a - a_ref).max())
    # Sampling error ~ 1/sqrt(N): ~0.03 at N = 1e3, ~0.002 at N = 2e5.
    assert errors[1] < 5e-3
    assert errors[1] < errors[0] / 3
    assert fit.mse == pytest.approx(mse_ref, rel=2e-2)
    # The empirical MSE of the fitted estimator on fresh data is the formula's.
    Y, Z = _sensor_samples(200_000, seed=2)
    assert np.mean((fit.predict(Y) - Z) ** 2) == pytest.approx(mse_ref, rel=2e-2)


def test_linear_mmse_from_samples_removes_the_means() -> None:
    Y, Z = _sensor_samples(50_000, seed=3)
    shifted = linear_mmse_from_samples(Y + np.array([1.0, -2.0, 5.0]), Z + 10.0)
    plain = linear_mmse_from_samples(Y, Z)
    np.testing.assert_allclose(shifted.a, plain.a, rtol=1e-9)
    np.testing.assert_allclose(shifted.mu_Y, plain.mu_Y + np.array([1.0, -2.0, 5.0]))
    assert shifted.predict(Y[0] + np.array([1.0, -2.0, 5.0])) == pytest.approx(
        plain.predict(Y[0]) + 10.0
    )


def test_empirical_covariances_are_numpys() -> None:
    Y, Z = _sensor_samples(500, seed=4)
    m = empirical_covariances(Y, Z)
    full = np.cov(np.column_stack([Y, Z]), rowvar=False)
    np.testing.assert_allclose(m.C_Y, full[:3, :3])
    np.testing.assert_allclose(m.C_YZ, full[:3, 3])
    assert m.sigma_Z2 == pytest.approx(full[3, 3])


def test_linear_mmse_is_the_gaussian_posterior_mean() -> None:
    # r_i = a + n_i, a ~ N(0, sigma_a^2): jointly Gaussian, so LMMSE = MMSE.
    sigma_a, sigma_n, N = 0.7, 1.3, 5
    r = np.random.default_rng(5).normal(0.4, sigma_n, N)
    C_Y = sigma_a**2 * np.ones((N, N)) + sigma_n**2 * np.eye(N)
    a, mse = linear_mmse(C_Y, sigma_a**2 * np.ones(N), sigma_a**2)
    mean, var = gaussian_posterior(r, sigma_a, sigma_n)
    assert a @ r == pytest.approx(mean, rel=1e-12)
    assert mse == pytest.approx(var, rel=1e-12)


def test_linear_mmse_rejects_bad_covariances() -> None:
    C_Y, C_YZ = _sensor_covariances()
    with pytest.raises(ValueError, match="positive definite"):
        linear_mmse(np.array([[1.0, 2.0], [2.0, 1.0]]), np.ones(2), 1.0)
    with pytest.raises(ValueError, match="symmetric"):
        linear_mmse(C_Y + np.triu(np.ones((3, 3)), 1), C_YZ, 1.0)
    with pytest.raises(ValueError, match="C_YZ"):
        linear_mmse(C_Y, np.ones(2), 1.0)
    with pytest.raises(ValueError, match="sigma_Z2"):
        linear_mmse(C_Y, C_YZ, np.eye(2))


# -- closed forms ----------------------------------------------------------------------------
def test_gaussian_mmse_is_the_shrunk_sample_mean() -> None:
    sigma_a, sigma_n, N = 0.5, 2.0, 8
    r = np.random.default_rng(6).normal(0.3, sigma_n, N)
    mean, var = gaussian_posterior(r, sigma_a, sigma_n)
    assert mean == pytest.approx(sigma_a**2 / (sigma_a**2 + sigma_n**2 / N) * r.mean(), rel=1e-14)
    assert var == pytest.approx(1.0 / (1.0 / sigma_a**2 + N / sigma_n**2), rel=1e-14)
    # With a prior mean: the precision-weighted average of prior and data.
    mean, _ = gaussian_posterior(r, sigma_a, sigma_n, mu_a=1.0)
    w_prior, w_data = 1.0 / sigma_a**2, N / sigma_n**2
    assert mean == pytest.approx((w_prior * 1.0 + w_data * r.mean()) / (w_prior + w_data))


def test_uniform_map_clips_the_sample_mean() -> None:
    assert uniform_map(np.array([0.2, 0.4]), 1.0) == pytest.approx(0.3)
    assert uniform_map(np.array([1.5, 2.5]), 1.0) == 1.0
    assert uniform_map(np.array([-3.0]), 0.5) == -0.5


# -- grid posterior --------------------------------------------------------------------------
@pytest.mark.parametrize("mu_a", [0.0, -0.8])
@pytest.mark.parametrize("N", [1, 10, 1000])
def test_grid_posterior_matches_the_gaussian_closed_form(N: int, mu_a: float) -> None:
    sigma_a, sigma_n = 0.4, 0.5
    r = np.random.default_rng(N).normal(0.3, sigma_n, N)
    mean, var = gaussian_posterior(r, sigma_a, sigma_n, mu_a)
    post = GridPosterior.gaussian(r, sigma_a, sigma_n, mu_a)
    # A Gaussian posterior: mean = median = mode.
    assert post.mmse() == pytest.approx(mean, abs=1e-4 * math.sqrt(var))
    assert post.mmae() == pytest.approx(mean, abs=1e-4 * math.sqrt(var))
    assert post.map() == pytest.approx(mean, abs=1e-4 * math.sqrt(var))
    assert post.var() == pytest.approx(var, rel=1e-4)


@pytest.mark.parametrize("r_bar", [0.3, 0.95, 1.2, -3.0])
def test_grid_posterior_matches_truncnorm_for_the_uniform_prior(r_bar: float) -> None:
    A0, sigma_n, N = 1.0, 0.5, 10
    noise = np.random.default_rng(7).normal(0.0, sigma_n, N)
    r = noise - noise.mean() + r_bar  # sample mean exactly r_bar
    exact = uniform_posterior(r, A0, sigma_n)
    post = GridPosterior.uniform(r, A0, sigma_n)
    assert post.mmse() == pytest.approx(exact.mean(), abs=1e-4)
    assert post.mmae() == pytest.approx(exact.median(), abs=1e-4)
    assert post.var() == pytest.approx(exact.var(), rel=1e-4)
    assert post.map() == pytest.approx(float(np.clip(r_bar, -A0, A0)), abs=1e-4)
    assert post.map() == pytest.approx(uniform_map(r, A0), abs=1e-4)
    # The truncation pulls the mean inside [-A0, A0]; it differs from the clipped mean.
    assert -A0 < post.mmse() < A0


def test_grid_posterior_laplace_prior_map_is_the_soft_threshold() -> None:
    # p(a) ∝ exp(-|a| / b): MAP = argmin N (a - r_bar)^2 / (2 sigma_n^2) + |a| / b
    #                           = sign(r_bar) max(|r_bar| - sigma_n^2 / (N b), 0).
    sigma_n, N, b = 1.0, 4, 0.5
    threshold = sigma_n**2 / (N * b)
    for r_bar in (1.3, -0.9, 0.2):
        r = np.full(N, r_bar)
        post = GridPosterior.gaussian_noise(r, sigma_n, lambda a: np.exp(-np.abs(a) / b))
        expected = math.copysign(max(abs(r_bar) - threshold, 0.0), r_bar)
        spacing = post.grid[1] - post.grid[0]
        assert post.map() == pytest.approx(expected, abs=max(1e-9, spacing if expected == 0 else 0))


def test_grid_posterior_skewed_estimates_differ() -> None:
    # An exponential prior on a > 0 skews the posterior: mode < median < mean.
    r = np.array([0.05, -0.1, 0.2])
    post = GridPosterior.gaussian_noise(
        r, 0.5, lambda a: np.where(a >= 0, np.exp(-a), 0.0), grid=np.linspace(0, 5, 20_001)
    )
    assert post.map() < post.mmae() < post.mmse()
    assert post.cdf[0] == 0.0 and post.cdf[-1] == 1.0


def test_grid_posterior_rejects_bad_input() -> None:
    ll = lambda a: -(a**2)  # noqa: E731
    flat = lambda a: np.ones_like(a)  # noqa: E731
    with pytest.raises(ValueError, match="increasing"):
        GridPosterior(np.array([0.0, 2.0, 1.0]), flat, ll)
    with pytest.raises(ValueError, match="at least 3"):
        GridPosterior(np.array([0.0, 1.0]), flat, ll)
    with pytest.raises(ValueError, match="zero everywhere"):
        GridPosterior(np.linspace(0, 1, 11), lambda a: np.zeros_like(a), ll)
    with pytest.raises(ValueError, match=">= 0"):
        GridPosterior(np.linspace(0, 1, 11), lambda a: -np.ones_like(a), ll)
    with pytest.raises(ValueError, match="shape"):
        GridPosterior(np.linspace(0, 1, 11), lambda a: np.ones(3), ll)
    with pytest.raises(ValueError, match="sigma_n"):
        gaussian_posterior(np.ones(3), 1.0, 0.0)
    with pytest.raises(ValueError, match="non-empty"):
        gaussian_posterior(np.array([]), 1.0, 1.0)
    with pytest.raises(ValueError, match="estimator"):
        GridPosterior.gaussian(np.ones(3), 1.0, 1.0).estimate("mean")


# -- bias estimation -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "prior, scale", [("gaussian", 0.1), ("uniform", 0.2), ("flat", 1.0), ("laplace", 0.1)]
)
@pytest.mark.parametrize("estimator", ["mmse", "mmae", "map"])
def test_estimate_bias_recovers_a_known_bias(prior: str, scale: float, estimator: str) -> None:
    bias, sigma_n, N = 0.05, 0.02, 200
    readings = bias + np.random.default_rng(8).normal(0.0, sigma_n, N)
    if prior == "laplace":
        prior = lambda b: np.exp(-np.abs(b) / scale)  # noqa: E731
    est = estimate_bias(readings, sigma_n, prior, scale=scale, estimator=estimator)
    assert abs(est.bias - bias) < 3 * est.std
    # The data dominate these weak priors: the posterior std is about sigma_n / sqrt(N).
    assert est.std == pytest.approx(sigma_n / math.sqrt(N), rel=0.05)


def test_estimate_bias_per_axis_and_prior_pull() -> None:
    bias = np.array([0.01, -0.03, 0.0])
    sigma_n = np.array([0.01, 0.02, 0.05])
    readings = bias + np.random.default_rng(9).normal(0.0, sigma_n, (400, 3))
    est = estimate_bias(readings, sigma_n, "uniform", scale=0.1)
    assert est.bias.shape == est.std.shape == (3,)
    assert np.all(np.abs(est.bias - bias) < 3 * est.std)
    # A tight prior at 0 pulls a short record's estimate towards 0 (shrinkage), exactly.
    few = readings[:4, 1]
    tight = estimate_bias(few, 0.02, "gaussian", scale=0.005)
    assert tight.bias == pytest.approx(0.005**2 / (0.005**2 + 0.02**2 / 4) * few.mean())
    assert abs(tight.bias) < abs(few.mean())


def test_estimate_bias_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="prior"):
        estimate_bias(np.zeros(3), 1.0, "cauchy")
    with pytest.raises(ValueError, match="estimator"):
        estimate_bias(np.zeros(3), 1.0, estimator="median")
    with pytest.raises(ValueError, match="scale"):
        estimate_bias(np.zeros(3), 1.0, "uniform", scale=0.0)


def test_uniform_posterior_is_a_truncated_normal() -> None:
    r = np.array([0.9, 1.4, 1.1])
    exact = uniform_posterior(r, 1.0, 0.3)
    s = 0.3 / math.sqrt(3)
    a = np.linspace(-1, 1, 5)
    expected = scipy.stats.norm.pdf(a, r.mean(), s) / (
        scipy.stats.norm.cdf(1, r.mean(), s) - scipy.stats.norm.cdf(-1, r.mean(), s)
    )
    np.testing.assert_allclose(exact.pdf(a), expected, rtol=1e-10)


def test_grid_posterior_accepts_a_constant_prior_and_0d_arguments() -> None:
    r = np.array([0.1, 0.3])
    post = GridPosterior.gaussian_noise(r, np.float64(0.2), lambda a: 1.0)
    # A flat prior: the posterior is the likelihood, N(r_bar, sigma_n^2 / N).
    assert post.mmse() == pytest.approx(0.2, abs=1e-9)
    assert post.var() == pytest.approx(0.2**2 / 2, rel=1e-6)
    assert gaussian_posterior(r, np.array(1.0), 0.2)[0] == pytest.approx(
        gaussian_posterior(r, 1.0, 0.2)[0]
    )


def test_sensor_bias_of_the_cart_pole_estimated_from_readings_at_rest() -> None:
    # The testbed's application: the robot stands still (upright, at rest: an equilibrium),
    # its encoders carry an unknown constant bias, and the MMSE / MAP / MMAE of the bias
    # come from N readings minus the known true value.
    import gymnasium as gym

    import robolab  # noqa: F401
    from robolab.sensors import SensorModel

    env = gym.make("robolab/CartPoleContinuous-v0").unwrapped
    env.reset(seed=0)
    env.set_state(np.zeros(4))
    true_bias = {"cart_position": 0.004, "pole_angle": -0.003}
    sensors = SensorModel(env.model, names=list(true_bias), bias=true_bias, seed=5)
    readings = np.array([sensors.read(env.data) for _ in range(300)])
    truth = sensors.read_true(env.data)
    for name in ("mmse", "map", "mmae"):
        est = estimate_bias(readings - truth, sensors.sigma, "gaussian", scale=0.01, estimator=name)
        assert np.all(np.abs(est.bias - np.array(list(true_bias.values()))) < 3 * est.std)
        assert np.all(
            est.std < 0.0002
        )  # 0.002 / sqrt(300) = 0.000115, shrunk a little by the prior
