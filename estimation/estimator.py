"""The one interface of every estimator: the cart-pole's filters and the cleaner's localisers.

An :class:`Estimator` holds a belief ``(x, P)`` of an n-dimensional state. Each control step
a caller (a Monte Carlo comparison, a video, an env wrapper that lets a policy observe the
estimate) does::

    est.reset(x0, P0)              # once per episode: the prior
    est.predict(u)                 # the control (or odometry input) applied over the step
    est.update(z)                  # the readings at the step's end; NaN entries or None: none
    x, P = est.x, est.P            # copies; or x, P = est.step(u, z) for both calls

``u`` and ``z`` are what that estimator's env gives: the cart-pole's motor command and
encoder readings (:mod:`robolab.estimation.filters`), or the cleaner's odometry input
(:func:`robolab.estimation.odometry.odometry_input` of two sensor read-outs) and rangefinder
readings (:mod:`robolab.estimation.localization`). The estimator checks them and raises ValueError
naming what is wrong; ``step`` checks ``z`` before it predicts, so a bad ``z`` changes
nothing. ``predict`` or ``update`` before ``reset`` raise RuntimeError.

An estimate never silently becomes NaN: a step that would make it non-finite raises
:class:`EstimateError` (a FloatingPointError and a ValueError; reset the estimator after
it: the localisers keep the estimate of before the failing call, the cart-pole's filters do
not), and an update an estimator refuses (a non-positive-definite
result, say) is counted in ``rejected`` and leaves the prediction standing.

Counters since :meth:`Estimator.reset`: ``steps`` (predictions), ``updates`` (updates that
used at least one reading), ``skipped`` (reading entries not used), ``skipped_updates``
(updates without a single usable entry), ``rejected``. ``nis`` is the normalised innovation
squared ``y^T S^-1 y`` of the last update (None without one) over ``nis_dof`` readings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["EstimateError", "Estimator", "check_covariance", "check_prior"]

# Relative tolerance on |M - M^T| for a covariance to count as symmetric.
_SYMMETRY_RTOL = 1e-9


class EstimateError(FloatingPointError, ValueError):
    """The estimate would become non-finite (the input is not a plausible step)."""


def check_covariance(name: str, M: Any, n: int, *, definite: bool = True) -> np.ndarray:
    """``M`` as a float (n, n) array if it is a symmetric positive (semi-)definite
    covariance, else ValueError naming the problem.

    Symmetric: ``|M - M^T| <= 1e-9 max|M|``. Positive definite: a Cholesky factorisation
    exists. Semi-definite (``definite=False``): one exists for ``M + 1e-12 max|M| I``.
    """
    M = np.array(M, dtype=float)
    if M.ndim == 0 and n == 1:
        M = M.reshape(1, 1)
    if M.shape != (n, n):
        raise ValueError(
            f"{name} must have shape ({n}, {n}), a {n} x {n} covariance, got {M.shape}"
        )
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be finite (it holds NaN or inf)")
    scale = float(np.abs(M).max(initial=0.0))
    if np.abs(M - M.T).max(initial=0.0) > _SYMMETRY_RTOL * max(scale, 1e-300):
        raise ValueError(
            f"{name} must be symmetric; it is not symmetric (|{name} - {name}^T| is too large)"
        )
    jitter = 0.0 if definite else 1e-12 * max(scale, 1e-300)
    try:
        np.linalg.cholesky(M + jitter * np.eye(n))
    except np.linalg.LinAlgError:
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(
            f"{name} must be {kind}; it is not {kind} "
            f"(eigenvalues {np.linalg.eigvalsh(M).tolist()})"
        ) from None
    return 0.5 * (M + M.T)


def check_prior(
    x0: Any, P0: Any, n: int, state_names: tuple[str, ...] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, P0)`` as float arrays (n,), (n, n) if ``x0`` is finite and ``P0`` a symmetric
    positive definite covariance, else ValueError naming the problem."""
    x = np.array(x0, dtype=float)
    if x.shape != (n,):
        names = f" [{', '.join(state_names)}]" if state_names else ""
        raise ValueError(f"x0 must have shape ({n},){names}, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be finite, got {x.tolist()}")
    return x, check_covariance("P0", P0, n)


class Estimator:
    """The common interface (see the module notes); subclasses write the hooks.

    Attributes:
        name: the estimator's short name (``"kf"``, ``"ekf"``, ...).
        n: the state dimension; state_names: its components.
        x: (n,) the current estimate; P: (n, n) its error covariance (copies).
        nis, nis_dof, steps, updates, skipped, skipped_updates, rejected: see the module.

    Hooks: ``_check_u(u)`` and ``_check_z(z)`` (checked forms, ValueError otherwise),
    ``_predict(u)`` and ``_correct(z)`` (on ``self._x``, ``self._P``), ``_reset()``.
    """

    name = ""
    state_names: tuple[str, ...] = ()

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._x = np.zeros(self.n)
        self._P = np.eye(self.n)
        self._ready = False
        self._zero_counters()

    def _zero_counters(self) -> None:
        self.nis: float | None = None
        self.nis_dof = 0
        self.steps = 0
        self.updates = 0
        self.skipped = 0
        self.skipped_updates = 0
        self.rejected = 0

    @property
    def x(self) -> np.ndarray:
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        return self._P.copy()

    def reset(self, x0: Any, P0: Any) -> None:
        """Start from the prior ``x0`` (n,), ``P0`` (n, n) symmetric positive definite."""
        self._x, self._P = check_prior(x0, P0, self.n, self.state_names)
        self._zero_counters()
        self._ready = True
        self._reset()

    def predict(self, u: Any) -> None:
        """Propagate the belief over one control step with the input ``u``."""
        self._require_reset()
        self._predict(self._check_u(u))
        self.steps += 1
        self.nis, self.nis_dof = None, 0

    def update(self, z: Any) -> None:
        """Correct the belief with the readings ``z``; NaN entries (or None) are skipped."""
        self._require_reset()
        self._correct(self._check_z(z))

    def step(self, u: Any, z: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """``predict(u)`` then ``update(z)`` (``z`` checked first); returns ``(x, P)``."""
        self._require_reset()
        z = self._check_z(z)
        self.predict(u)
        self._correct(z)
        return self._x.copy(), self._P.copy()

    def _require_reset(self) -> None:
        if not self._ready:
            raise RuntimeError(f"{type(self).__name__}.step before reset(x0, P0)")

    # -- hooks ------------------------------------------------------------------------
    def _reset(self) -> None:
        pass

    def _check_u(self, u: Any) -> Any:
        raise NotImplementedError

    def _check_z(self, z: Any) -> Any:
        raise NotImplementedError

    def _predict(self, u: Any) -> None:
        raise NotImplementedError

    def _correct(self, z: Any) -> None:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, x={self._x.tolist()})"
