from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from robolab.controllers import LQRController
from robolab.estimation.identify import (
    Transitions,
    balance_test,
    collect_transitions,
    compare_to_physics,
    fit_linear_model,
    lasso_coordinate_descent,
    lqr_from_model,
    physics_model,
)

ENV_ID = "robolab/CartPoleContinuous-v0"


def _synthetic(T: int = 400, noise: float = 0.0, seed: int = 0):
    """A random stable-ish (A, B) and T transitions from random states and controls."""
    rng = np.random.default_rng(seed)
    A = np.eye(4) + 0.1 * rng.standard_normal((4, 4))
    B = rng.standard_normal((4, 2))
    X = rng.standard_normal((T, 4))
    U = rng.standard_normal((T, 2))
    X_next = X @ A.T + U @ B.T + noise * rng.standard_normal((T, 4))
    return A, B, X, U, X_next


# -- regression on synthetic data ------------------------------------------------------------
@pytest.mark.parametrize("increment", [True, False])
def test_least_squares_recovers_a_noise_free_linear_model(increment: bool) -> None:
    A, B, X, U, X_next = _synthetic()
    A_hat, B_hat = fit_linear_model(X, U, X_next, "ls", increment=increment)
    np.testing.assert_allclose(A_hat, A, atol=1e-12)
    np.testing.assert_allclose(B_hat, B, atol=1e-12)


def test_ridge_is_the_augmented_least_squares_and_shrinks() -> None:
    A, B, X, U, X_next = _synthetic(noise=0.1)
    T = X.shape[0]
    Phi, Y = np.hstack([X, U]), X_next - X
    norms = []
    for alpha in (0.0, 0.01, 0.1, 1.0, 100.0):
        A_hat, B_hat = fit_linear_model(X, U, X_next, "ridge", alpha, standardize=False)
        W = np.vstack([(A_hat - np.eye(4)).T, B_hat.T])
        # 1/(2T)||Y - Phi W||^2 + alpha/2 ||W||^2 is least squares on [Phi; sqrt(T alpha) I].
        Phi_aug = np.vstack([Phi, np.sqrt(T * alpha) * np.eye(6)])
        W_ref = np.linalg.lstsq(Phi_aug, np.vstack([Y, np.zeros((6, 4))]), rcond=None)[0]
        np.testing.assert_allclose(W, W_ref, atol=1e-10)
        norms.append(np.linalg.norm(W))
    assert all(a > b for a, b in zip(norms, norms[1:], strict=False))
    A_ls, B_ls = fit_linear_model(X, U, X_next, "ls")
    assert norms[0] == pytest.approx(np.linalg.norm(np.vstack([(A_ls - np.eye(4)).T, B_ls.T])))
    assert norms[-1] < 0.02 * norms[0]  # towards A = I, B = 0
    # Without the increment form ridge shrinks A itself towards 0.
    A0, _ = fit_linear_model(X, U, X_next, "ridge", 100.0, increment=False, standardize=False)
    assert np.linalg.norm(A0) < 0.02 * np.linalg.norm(A)


def test_lasso_soft_thresholds_an_orthonormal_design() -> None:
    # With Phi^T Phi / T = I the LASSO solution is S(Phi^T Y / T, alpha), coordinate by coordinate.
    rng = np.random.default_rng(1)
    T = 64
    Q, _ = np.linalg.qr(rng.standard_normal((T, 5)))
    Phi = np.sqrt(T) * Q
    Y = rng.standard_normal((T, 3))
    c = Phi.T @ Y / T
    for alpha in (0.0, 0.05, 0.2, 10.0):
        W = lasso_coordinate_descent(Phi, Y, alpha)
        np.testing.assert_allclose(W, np.sign(c) * np.maximum(np.abs(c) - alpha, 0), atol=1e-12)


def test_lasso_zeros_an_irrelevant_coefficient() -> None:
    # x_{t+1} does not depend on the second control at all (B[:, 1] = 0).
    rng = np.random.default_rng(2)
    T = 300
    A = np.array([[0.9, 0.2], [-0.1, 0.8]])
    B = np.array([[1.0, 0.0], [0.5, 0.0]])
    X, U = rng.standard_normal((T, 2)), rng.standard_normal((T, 2))
    X_next = X @ A.T + U @ B.T + 0.05 * rng.standard_normal((T, 2))
    _, B_ls = fit_linear_model(X, U, X_next, "ls")
    assert np.all(B_ls[:, 1] != 0)  # noise leaks into least squares
    alpha = 0.01
    A_l, B_l = fit_linear_model(X, U, X_next, "lasso", alpha)
    np.testing.assert_array_equal(B_l[:, 1], 0.0)
    assert np.all(np.abs(B_l[:, 0] - B[:, 0]) < 0.05)
    np.testing.assert_allclose(A_l, A, atol=0.05)
    # KKT conditions of the (standardised) problem: |gradient| <= alpha, = alpha where W != 0.
    Phi = np.hstack([X, U])
    s = np.sqrt(np.mean(Phi**2, axis=0))
    Z = Phi / s
    W = np.vstack([(A_l - np.eye(2)).T, B_l.T]) * s[:, None]
    grad = Z.T @ (X_next - X - Z @ W) / T
    assert np.all(np.abs(grad) <= alpha + 1e-9)
    np.testing.assert_allclose(grad[W != 0], alpha * np.sign(W[W != 0]), atol=1e-9)


def test_fit_linear_model_rejects_bad_input() -> None:
    _, _, X, U, X_next = _synthetic(T=10)
    with pytest.raises(ValueError, match="method"):
        fit_linear_model(X, U, X_next, "elastic")
    with pytest.raises(ValueError, match="alpha"):
        fit_linear_model(X, U, X_next, "ridge", -1.0)
    with pytest.raises(ValueError, match="X_next"):
        fit_linear_model(X, U, X_next[:, :3])
    with pytest.raises(ValueError, match="U"):
        fit_linear_model(X, U[:5], X_next)


# -- the cart-pole ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def data() -> tuple[Transitions, Transitions]:
    """Training (seed 0) and held-out (seed 1) exploration around upright."""
    return collect_transitions(ENV_ID, 3000, seed=0), collect_transitions(ENV_ID, 2000, seed=1)


def test_collect_transitions_is_seeded_and_stays_near_upright(data) -> None:
    train, _ = data
    assert train.X.shape == train.X_next.shape == (3000, 4) and train.U.shape == (3000, 1)
    again = collect_transitions(ENV_ID, 300, seed=0)
    np.testing.assert_array_equal(again.X, train.X[:300])
    np.testing.assert_array_equal(again.U, train.U[:300])
    assert np.all(np.abs(train.U) <= 1.0)
    assert np.abs(train.X[:, 1]).max() < 0.1  # |theta| < 6 deg: the linear regime
    # Within an episode x_{t+1} is the next row's x_t (the 500-step episodes are reset).
    follows = np.all(train.X_next[:-1] == train.X[1:], axis=1)
    assert follows.sum() == 3000 - 1 - 5


def test_physics_model_is_the_lqr_controllers() -> None:
    A, B = physics_model(ENV_ID)
    lqr = LQRController(gym.make(ENV_ID))
    np.testing.assert_array_equal(A, lqr.A)
    np.testing.assert_array_equal(B, lqr.B)
    np.testing.assert_allclose(lqr_from_model(A, B), lqr.K, rtol=1e-12)


def test_identified_model_is_close_to_mjd_transitionFD(data) -> None:
    train, test = data
    A, B = fit_linear_model(train.X, train.U, train.X_next, "ls")
    c = compare_to_physics(A, B, ENV_ID, test)
    # The data are noise-free: what separates the least-squares fit from the Jacobian is the
    # dynamics' cubic terms (theta^3, theta^2 u, ...), of relative size theta^2 <= 0.05^2 =
    # 2.5e-3 at the reset states (the largest |theta| in the data). Measured: 2.8e-4 for
    # [A B], 1.8e-3 for A - I (the theta -> theta_dot entry, 0.316, is 0.18 % high), 2e-5 for B.
    # A wrong model is far off: a doubled time step gives ~0.15 for [A B] and 1.0 for A - I.
    assert c.rel_error < 1e-3
    assert c.rel_error_dynamics < 1e-2
    assert c.rel_error_B < 1e-3
    # One-step prediction on held-out data: as good as MuJoCo's own linearisation (better,
    # in fact: it is the best linear fit over the data, the Jacobian is the tangent at 0).
    assert c.rmse is not None and c.rmse_physics is not None
    assert np.all(c.rmse < 1e-4)
    assert np.all(c.rmse <= 1.1 * c.rmse_physics)


def test_identification_error_is_the_nonlinearity(data) -> None:
    # Shrinking the excursions (|theta| <= ~0.01 instead of 0.05) shrinks the error like
    # theta^2: measured 8.5e-5 for A - I, against 1.8e-3 above.
    small = collect_transitions(
        ENV_ID, 3000, seed=0, action_noise=0.1, env_kwargs={"reset_noise_scale": 0.01}
    )
    A, B = fit_linear_model(small.X, small.U, small.X_next, "ls")
    assert compare_to_physics(A, B, ENV_ID).rel_error_dynamics < 3e-4


def test_ridge_and_lasso_models_of_the_cartpole(data) -> None:
    train, test = data
    A_r, B_r = fit_linear_model(train.X, train.U, train.X_next, "ridge", 1e-4)
    A_l, B_l = fit_linear_model(train.X, train.U, train.X_next, "lasso", 1e-5)
    # Measured: [A B] 3.5e-4 (ridge) and 2.0e-3 (lasso).
    assert compare_to_physics(A_r, B_r, ENV_ID, test).rel_error < 2e-3
    assert compare_to_physics(A_l, B_l, ENV_ID, test).rel_error < 1e-2
    # The cart's position enters nothing (translation invariance: A - I has a zero first
    # column); LASSO finds that exactly, least squares only approximately.
    np.testing.assert_array_equal(A_l[:, 0] - np.eye(4)[:, 0], 0.0)
    A_ls, _ = fit_linear_model(train.X, train.U, train.X_next, "ls")
    assert np.all(A_ls[1:, 0] != 0)


def test_lqr_on_the_identified_model_balances(data) -> None:
    train, _ = data
    A, B = fit_linear_model(train.X, train.U, train.X_next, "ls")
    K = lqr_from_model(A, B)
    K_phys = LQRController(gym.make(ENV_ID)).K
    assert np.linalg.norm(K - K_phys) / np.linalg.norm(K_phys) < 1e-2  # measured 8e-4
    assert balance_test(K, ENV_ID, episodes=20, seed=0) >= 19 / 20


def test_balance_test_fails_without_control() -> None:
    assert balance_test(np.zeros((1, 4)), ENV_ID, episodes=3, seed=0) == 0.0
    # A gain with the wrong sign pushes the pole over.
    K = LQRController(gym.make(ENV_ID)).K
    assert balance_test(-K, ENV_ID, episodes=3, seed=0) == 0.0


def test_lqr_from_model_rejects_bad_shapes() -> None:
    A, B = physics_model(ENV_ID)
    with pytest.raises(ValueError, match="B must"):
        lqr_from_model(A, B[:3])
    with pytest.raises(ValueError, match="R must"):
        lqr_from_model(A, B, R=np.eye(2))
    with pytest.raises(ValueError, match="stabilising"):
        lqr_from_model(A, np.zeros((4, 1)))
    with pytest.raises(ValueError, match="K must"):
        balance_test(np.zeros(3), ENV_ID)
