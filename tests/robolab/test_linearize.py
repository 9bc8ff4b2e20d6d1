from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robolab import assets
from robolab.linearize import linearize


def _step(model: mujoco.MjModel, qpos, qvel, ctrl, nstep: int = 1) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, ctrl
    mujoco.mj_step(model, data, nstep=nstep)
    return np.concatenate([data.qpos, data.qvel])


def _fd_jacobians(model, qpos, qvel, ctrl, nstep=1, h=1e-6):
    """Central differences of the MuJoCo step (hinge and slide joints: dq = qpos difference)."""
    x0 = np.concatenate([qpos, qvel])
    n, m = x0.size, len(ctrl)
    A, B = np.zeros((n, n)), np.zeros((n, m))
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = h
        plus = _step(model, *np.split(x0 + dx, 2), ctrl, nstep)
        minus = _step(model, *np.split(x0 - dx, 2), ctrl, nstep)
        A[:, i] = (plus - minus) / (2 * h)
    for j in range(m):
        du = np.zeros(m)
        du[j] = h
        B[:, j] = (
            _step(model, qpos, qvel, ctrl + du, nstep) - _step(model, qpos, qvel, ctrl - du, nstep)
        ) / (2 * h)
    return A, B


@pytest.mark.parametrize(
    "qpos, qvel, ctrl",
    [
        ([0.0, 0.0], [0.0, 0.0], [0.0]),  # upright equilibrium
        ([0.4, 0.3], [0.5, -1.0], [0.3]),  # a moving state away from equilibrium
    ],
)
def test_linearization_matches_finite_differences_of_the_step(qpos, qvel, ctrl) -> None:
    model = assets.load_model("cartpole")
    lin = linearize(model, np.array(qpos), np.array(qvel), np.array(ctrl))
    A, B = _fd_jacobians(model, np.array(qpos), np.array(qvel), np.array(ctrl))
    np.testing.assert_allclose(lin.A, A, atol=1e-6)
    np.testing.assert_allclose(lin.B, B, atol=1e-6)
    assert lin.dt == pytest.approx(0.01)
    x0 = np.concatenate([qpos, qvel])
    np.testing.assert_allclose(lin.drift, _step(model, qpos, qvel, ctrl) - x0, atol=1e-12)


def test_control_step_model_matches_finite_differences_at_equilibrium() -> None:
    model = assets.load_model("cartpole")
    lin = linearize(model, frame_skip=2)
    A, B = _fd_jacobians(model, np.zeros(2), np.zeros(2), np.zeros(1), nstep=2)
    np.testing.assert_allclose(lin.A, A, atol=1e-6)
    np.testing.assert_allclose(lin.B, B, atol=1e-6)
    assert lin.dt == pytest.approx(0.02)


def test_sensor_matrices() -> None:
    model = assets.load_model("cartpole")
    lin = linearize(model)
    # Sensors read [x, theta, x_dot, theta_dot] directly: C = I, D = 0.
    np.testing.assert_allclose(lin.C, np.eye(4), atol=1e-6)
    np.testing.assert_allclose(lin.D, np.zeros((4, 1)), atol=1e-6)
    np.testing.assert_allclose(lin.y0, np.zeros(4))
    np.testing.assert_allclose(lin.drift, np.zeros(4), atol=1e-12)  # upright is an equilibrium


def test_upright_is_unstable_and_gravity_sign_is_right() -> None:
    lin = linearize(assets.load_model("cartpole"))
    # A lean of +theta accelerates theta further (d theta_dot / d theta > 0).
    assert lin.A[3, 1] > 0
    # Pushing +x accelerates the cart forward and tips the pole back.
    assert lin.B[2, 0] > 0 and lin.B[3, 0] < 0


def test_rk4_and_bad_shapes_are_refused() -> None:
    model = assets.load_model("cartpole")
    with pytest.raises(ValueError, match="shape"):
        linearize(model, qpos=np.zeros(3))
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    with pytest.raises(ValueError, match="RK4"):
        linearize(model)
