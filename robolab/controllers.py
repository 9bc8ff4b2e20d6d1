"""Classical controllers, usable as policies (``obs -> action``) on robolab's environments."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.linalg

from robolab.linearize import LinearModel, linearize

BUILTIN_POLICIES = ("random", "lqr")


class LQRController:
    """Infinite-horizon discrete LQR for the cart-pole, about the upright equilibrium.

    The linear model comes from :func:`robolab.linearize.linearize` (``mjd_transitionFD``) on the
    env's own MJCF and control step; the gain from ``scipy.linalg.solve_discrete_are``:
    ``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q``, ``K = (R + B'PB)^-1 B'PA``, ``u = -K x``.

    Called with an observation it returns an action for the env it was built for: on the
    continuous envs the control clipped to [-1, 1]; on the discrete env the force level
    nearest to it (with two levels, the sign of the LQR force).

    State order ``[x, theta, x_dot, theta_dot]``. ``Q`` and ``R`` default to
    ``diag(1, 10, 1, 1)`` and ``0.1`` (control in units of the actuator gear).
    """

    def __init__(
        self,
        env: gym.Env,
        Q: np.ndarray | None = None,
        R: np.ndarray | float | None = None,
    ) -> None:
        from robolab.envs.cartpole import CartPoleEnv

        raw = env.unwrapped
        if not isinstance(raw, CartPoleEnv):
            raise ValueError(f"LQRController works on the cart-pole envs, not {type(raw).__name__}")
        self.env = raw
        self.Q = np.diag([1.0, 10.0, 1.0, 1.0]) if Q is None else np.asarray(Q, dtype=float)
        self.R = np.atleast_2d(0.1 if R is None else np.asarray(R, dtype=float))
        lin = linearize(raw.model, frame_skip=raw._frame_skip)
        idx = self.state_indices(raw)
        self.A = lin.A[np.ix_(idx, idx)]
        self.B = lin.B[idx][:, [raw._act]]
        self.linear_model: LinearModel = lin
        self.P = scipy.linalg.solve_discrete_are(self.A, self.B, self.Q, self.R)
        # K = (R + B'PB)^-1 B'PA
        self.K = np.linalg.solve(self.R + self.B.T @ self.P @ self.B, self.B.T @ self.P @ self.A)
        self._levels = np.asarray(raw._levels) if raw._levels else None

    @staticmethod
    def state_indices(raw: Any) -> list[int]:
        """Where ``[x, theta, x_dot, theta_dot]`` sit in MuJoCo's state vector (dq, qvel)."""
        nv = raw.model.nv
        return [raw._xd_adr, raw._thetad_adr, nv + raw._xd_adr, nv + raw._thetad_adr]

    def control(self, state: np.ndarray) -> float:
        """The LQR control ``-K x`` for a state ``[x, theta, x_dot, theta_dot]``, clipped to [-1, 1]."""
        x = np.asarray(state, dtype=float).copy()
        x[1] = math.remainder(x[1], 2.0 * math.pi)
        return float(np.clip(-(self.K @ x)[0], -1.0, 1.0))

    def __call__(self, obs: np.ndarray) -> Any:
        obs = np.asarray(obs, dtype=float)
        state = (
            obs
            if obs.shape == (4,)
            else np.array((obs[0], math.atan2(obs[2], obs[1]), obs[3], obs[4]))
        )
        u = self.control(state)
        if self._levels is not None:
            return int(np.argmin(np.abs(self._levels - u)))
        return np.array([u], dtype=np.float32)


class RandomPolicy:
    """Uniform random actions from the env's action space, seeded."""

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        self.space = env.action_space
        self.space.seed(seed)

    def __call__(self, obs: np.ndarray) -> Any:
        return self.space.sample()


def builtin_policy(name: str, env: gym.Env, seed: int | None = None) -> Callable[[np.ndarray], Any]:
    """A built-in policy by name: ``random`` or ``lqr``."""
    if name == "random":
        return RandomPolicy(env, seed)
    if name == "lqr":
        return LQRController(env)
    raise ValueError(
        f"unknown policy {name!r}: built-in policies are {', '.join(BUILTIN_POLICIES)}"
    )
