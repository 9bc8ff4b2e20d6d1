"""The cart-pole's state estimators: a belief ``(x, P)`` of the state from noisy encoders.

Each is an :class:`robolab.estimation.estimator.Estimator` (``reset``, ``predict(u)`` with the motor
command, ``update(z)`` with the readings of ``models.measured``, ``step``); NaN entries of
``z`` (or ``z = None``) are left out and counted in ``skipped``.

Symbols, as in the textbooks and filterpy (n states, m measurements, k of them finite):

=====  ========  =======================================================
x      (n,)      state estimate
P      (n, n)    its error covariance
F      (n, n)    state transition (Jacobian of f for the EKF)
B      (n, 1)    control input matrix
Q      (n, n)    process noise covariance
H      (k, n)    measurement matrix (the rows of the finite readings)
R      (k, k)    measurement noise covariance
y      (k,)      innovation ``z - H x``
S      (k, k)    innovation covariance ``H P H^T + R``
K      (n, k)    gain
=====  ========  =======================================================

The estimators (names for :func:`make_estimator` in brackets):

* :class:`FiniteDifference` ("fd"): the naive baseline; positions are the encoder readings,
  velocities the differences of successive readings over dt.
* :class:`KalmanFilter` ("kf"): filterpy's ``KalmanFilter`` on the linear model about upright.
* :class:`SteadyStateKalmanFilter` ("sskf"): the constant gain of the Riccati steady state.
* :class:`ExtendedKalmanFilter` ("ekf"): MuJoCo's step as f, its Jacobians from
  ``mjd_transitionFD`` at the estimate.
* :class:`UnscentedKalmanFilter` ("ukf"): filterpy's unscented predict (Merwe's scaled sigma
  points) through MuJoCo's step.
* :class:`LinearMMSEWindow` ("lmmse"): the linear MMSE estimate of the current state from the
  last k readings and controls, ``a = C_Y^-1 C_YZ`` learned from simulated trajectories.
* :class:`ParticleFilter` ("pf"): the bootstrap particle filter on the Kalman filter's own
  linear-Gaussian model. There the Kalman filter is the exact MMSE estimator, so the
  particle filter's error must approach the Kalman filter's as the particles grow: a check
  of a Monte Carlo estimator against theory.

Covariance updates use the Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T`` (valid for
any gain, and positive semi-definite by construction) and every P is symmetrised after it.
P0 and R must be symmetric positive definite, Q symmetric positive semi-definite (the force
disturbance's Q has rank 1).

"""

from __future__ import annotations

import math
from typing import Any

import filterpy.kalman
import numpy as np
import scipy.linalg
import scipy.stats

from robolab.checks import check_number
from robolab.estimation.bayes import empirical_covariances, linear_mmse
from robolab.estimation.estimator import EstimateError, Estimator, check_covariance
from robolab.estimation.metrics import nis
from robolab.estimation.models import (
    DEFAULT_SIGMA_FORCE,
    ENCODERS,
    STATE_NAMES,
    CartPoleModels,
    Observer,
    Trajectories,
    check_control,
    simulate,
)
from robolab.estimation.resampling import effective_sample_size, normalise, systematic_resample
from robolab.sensors import SensorModel

__all__ = [
    "ESTIMATORS",
    "CartPoleEstimator",
    "ExtendedKalmanFilter",
    "FiniteDifference",
    "KalmanFilter",
    "LinearMMSEWindow",
    "ParticleFilter",
    "SteadyStateKalmanFilter",
    "UnscentedKalmanFilter",
    "joseph_update",
    "make_estimator",
]

ESTIMATORS = ("fd", "kf", "sskf", "ekf", "ukf", "lmmse", "pf")


# -- shared equations -----------------------------------------------------------------------
def joseph_update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Kalman measurement update; returns ``(x, P, y, S)``.

    Shapes: x (n,), P (n, n), z (k,), H (k, n), R (k, k).
    """
    # y = z - H x
    y = z - H @ x
    PHt = P @ H.T
    # S = H P H^T + R
    S = H @ PHt + R
    # K = P H^T S^-1   (solved: K^T = S^-1 H P, S and P symmetric)
    K = np.linalg.solve(S, PHt.T).T
    # x = x + K y
    x = x + K @ y
    I_KH = np.eye(x.size) - K @ H
    # P = (I - K H) P (I - K H)^T + K R K^T
    P = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x, P, y, S


def _symmetric(P: np.ndarray) -> np.ndarray:
    # P = (P + P^T) / 2
    return 0.5 * (P + P.T)


# -- the cart-pole's estimators --------------------------------------------------------------
class CartPoleEstimator(Estimator):
    """:class:`~robolab.estimation.estimator.Estimator` on the cart-pole: ``u`` is the motor command
    (one number), ``z`` the readings of ``models.measured`` (m,). Subclasses write
    ``_propagate(u)`` and ``_measure(z, mask)`` (and ``_no_update``, ``_reset``); ``P`` is
    symmetrised after each, and a non-finite estimate raises :class:`EstimateError`."""

    state_names = STATE_NAMES

    def __init__(self, models: CartPoleModels) -> None:
        super().__init__(models.n)
        self.models = models
        self.m = models.m
        self.H = models.H
        self._full = True  # whether the update in progress has every reading

    def _check_u(self, u: Any) -> float:
        if isinstance(u, float) and math.isfinite(u):  # the common case (also np.float64)
            return u
        return check_control(u, "u")

    def _check_z(self, z: Any) -> np.ndarray:
        if z is None:
            return np.full(self.m, np.nan)
        z = np.asarray(z, dtype=float)
        if z.shape != (self.m,):
            raise ValueError(
                f"z must have shape ({self.m},) (the readings of "
                f"{', '.join(self.models.measured)}), got {z.shape}"
            )
        return z

    def _predict(self, u: float) -> None:
        self._propagate(u)
        self._P = _symmetric(self._P)
        self._check_finite("predict")

    def _correct(self, z: np.ndarray) -> None:
        mask = np.isfinite(z)
        used = int(np.count_nonzero(mask))
        self._full = used == self.m
        self.skipped += self.m - used
        self.nis, self.nis_dof = None, 0
        if used == 0:
            self.skipped_updates += 1
            self._no_update()
            return
        self._measure(z, mask)
        self._P = _symmetric(self._P)
        self._check_finite("update")
        self.updates += 1
        if self.nis is not None:
            self.nis_dof = self._nis_dof(mask)

    def _nis_dof(self, mask: np.ndarray) -> int:
        """How many readings the update's NIS is over."""
        return int(np.count_nonzero(mask))

    def _check_finite(self, where: str) -> None:
        # one reduction: a sum is finite only if every term is (or overflows: also an error)
        if not math.isfinite(float(self._x.sum()) + float(self._P.sum())):
            raise EstimateError(f"{self.name}: the estimate became non-finite in {where}")

    def _no_update(self) -> None:  # a hook: what a step without readings does
        pass


class _Gaussian(CartPoleEstimator):
    """An estimator with a process noise Q and a measurement noise R (checked)."""

    def __init__(self, models: CartPoleModels, R: np.ndarray, Q: np.ndarray) -> None:
        super().__init__(models)
        self.R = check_covariance("R", R, self.m)
        self.Q = check_covariance("Q", Q, self.n, definite=False)

    def _rows(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(R, H)`` of the finite readings: (k, k) and (k, n)."""
        if self._full:
            return self.R, self.H
        return self.R[np.ix_(mask, mask)], self.H[mask]


# -- finite differences ---------------------------------------------------------------------
class FiniteDifference(CartPoleEstimator):
    """The naive baseline: positions from the encoders, velocities from differences.

    For each encoder (reading ``r_t`` of the position ``p``, noise variance ``R_ii``):
    ``p_hat = r_t``, ``v_hat = (r_t - r_(t-g)) / (g dt)`` with ``r_(t-g)`` the previous reading
    (g = 1 unless readings were missing). Between readings (a missing one) the estimate is
    extrapolated, ``p_hat = r + g dt v_hat``. ``P`` is the noise of those formulas
    propagated, no more: per encoder ``Var(p_hat) = R_ii``, ``Cov = R_ii / (g dt)``,
    ``Var(v_hat) = (R_ii + Var(r_(t-g))) / (g dt)^2``. The error of the formula itself (the
    velocity changes within a step, ``a dt / 2``) is not in P: small against the encoder
    noise at the default settings, it makes P overconfident with finer encoders or larger
    pushes. ``u`` is ignored.
    Other measured sensors (velocity sensors) are not used. After ``reset(x0, P0)`` the
    prior's positions act as the previous reading.
    """

    name = "fd"

    def __init__(self, models: CartPoleModels, R: np.ndarray) -> None:
        super().__init__(models)
        self.R = check_covariance("R", R, self.m)
        missing = [s for s in ENCODERS if s not in models.measured]
        if missing:
            raise ValueError(
                f"finite differences need the encoders {ENCODERS}; {', '.join(missing)} not measured"
            )
        # measurement index of each encoder; its position is state c (0: x, 1: theta), its
        # velocity state c + 2
        self._j = [models.measured.index(s) for s in ENCODERS]
        self.dt = models.dt
        self._reset()

    def _reset(self) -> None:
        # per encoder c: last reading r, velocity v, covariance (Srr, Srv, Svv) of their
        # errors, and g, the steps since that reading (Python floats: two channels only)
        x, P = self._x, self._P
        self._r = [float(x[0]), float(x[1])]
        self._v = [float(x[2]), float(x[3])]
        self._Srr = [float(P[0, 0]), float(P[1, 1])]
        self._Srv = [float(P[0, 2]), float(P[1, 3])]
        self._Svv = [float(P[2, 2]), float(P[3, 3])]
        self._g = [0, 0]

    def _compose(self) -> None:
        pos, cov, var_p, var_v = [], [], [], []
        for c in range(2):
            h = self._g[c] * self.dt
            # p = r + g dt v
            pos.append(self._r[c] + h * self._v[c])
            # [p, v] = T [r, v], T = [[1, g dt], [0, 1]]:  P = T Sigma T^T
            var_p.append(self._Srr[c] + 2.0 * h * self._Srv[c] + h * h * self._Svv[c])
            cov.append(self._Srv[c] + h * self._Svv[c])
            var_v.append(self._Svv[c])
        self._x = np.array((pos[0], pos[1], self._v[0], self._v[1]))
        self._P = np.array(
            (
                (var_p[0], 0.0, cov[0], 0.0),
                (0.0, var_p[1], 0.0, cov[1]),
                (cov[0], 0.0, var_v[0], 0.0),
                (0.0, cov[1], 0.0, var_v[1]),
            )
        )

    def _propagate(self, u: float) -> None:
        self._g = [g + 1 for g in self._g]
        self._compose()

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        nis_ = 0.0
        used = False
        for c, j in enumerate(self._j):
            if not mask[j]:
                continue
            used = True
            zj, R = float(z[j]), float(self.R[j, j])
            # y = z - p_hat, S = Var(p_hat) + R  (the formula's own innovation)
            nis_ += (zj - self._x[c]) ** 2 / (self._P[c, c] + R)
            g = self._g[c]
            if g > 0:
                h = g * self.dt
                # v = (z - r) / (g dt)
                self._v[c] = (zj - self._r[c]) / h
                # Var(v) = (R + Var(r)) / (g dt)^2,  Cov(p, v) = R / (g dt)
                self._Svv[c] = (R + self._Srr[c]) / (h * h)
                self._Srv[c] = R / h
            else:  # a reading without a step since the last one: only the position changes
                self._Srv[c] = 0.0
            # p = z,  Var(p) = R
            self._r[c], self._Srr[c], self._g[c] = zj, R, 0
        if used:  # else only non-encoder readings came
            self.nis = float(nis_)
            self._compose()

    def _nis_dof(self, mask: np.ndarray) -> int:
        return int(np.count_nonzero(mask[self._j]))  # the encoders only


# -- Kalman filters ---------------------------------------------------------------------------
class KalmanFilter(_Gaussian):
    """The Kalman filter on the linear model about upright (filterpy's ``KalmanFilter``).

    ``x = F x + B u``, ``P = F P F^T + Q`` with ``F = A``; the update uses the rows of H and
    R of the finite readings, in Joseph form (filterpy's), then P is symmetrised.
    """

    name = "kf"

    def __init__(self, models: CartPoleModels, R: np.ndarray, Q: np.ndarray) -> None:
        super().__init__(models, R, Q)
        kf = filterpy.kalman.KalmanFilter(dim_x=self.n, dim_z=self.m, dim_u=1)
        kf.F = models.A.copy()
        kf.B = models.B.copy()
        kf.Q = self.Q
        kf.R = self.R
        kf.H = models.H.copy()
        self.kf = kf
        self._reset()

    def _reset(self) -> None:
        self.kf.x = self._x.copy()
        self.kf.P = self._P.copy()

    def _propagate(self, u: float) -> None:
        kf = self.kf
        # x = F x + B u;  P = F P F^T + Q
        kf.predict(u=np.array([u]))
        kf.P = _symmetric(kf.P)
        self._x, self._P = kf.x, kf.P

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        kf = self.kf
        # y = z - H x, S = H P H^T + R, K = P H^T S^-1, x = x + K y,
        # P = (I - K H) P (I - K H)^T + K R K^T  (filterpy's update)
        R, H = self._rows(mask)
        kf.update(z[mask], R=R, H=H)
        kf.P = _symmetric(kf.P)
        self._x, self._P = kf.x, kf.P
        # NIS = y^T S^-1 y  (filterpy keeps SI = S^-1)
        self.nis = float(kf.y @ kf.SI @ kf.y)


class SteadyStateKalmanFilter(_Gaussian):
    """The Kalman filter with its constant steady-state gain (no covariance arithmetic).

    ``P_prior`` solves the filter's Riccati equation
    ``P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q`` (``scipy.linalg.solve_discrete_are``
    on ``(F^T, H^T, Q, R)``); ``K = P_prior H^T S^-1``; ``P_post`` its Joseph update.
    In steady operation ``P`` is ``P_post`` (after an update) or ``P_prior`` (after a
    predict) without computing anything. After a reset from another P0, or a step with
    missing readings (their columns of K are dropped), the true covariance of this
    fixed-gain filter is propagated (``F P F^T + Q`` and the Joseph form, exact for any
    gain) until it is back at the steady state.
    """

    name = "sskf"

    def __init__(self, models: CartPoleModels, R: np.ndarray, Q: np.ndarray) -> None:
        super().__init__(models, R, Q)
        F, H, R = models.A, self.H, self.R
        try:
            # P_prior = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q
            P_prior = scipy.linalg.solve_discrete_are(F.T, H.T, self.Q, R)
        except (np.linalg.LinAlgError, ValueError) as err:
            raise ValueError(f"no steady-state Kalman gain for this F, H, Q, R: {err}") from None
        P_prior = _symmetric(P_prior)
        # S = H P H^T + R
        S = H @ P_prior @ H.T + R
        # K = P H^T S^-1
        K = scipy.linalg.solve(S, H @ P_prior, assume_a="pos").T
        I_KH = np.eye(self.n) - K @ H
        # P_post = (I - K H) P_prior (I - K H)^T + K R K^T
        P_post = _symmetric(I_KH @ P_prior @ I_KH.T + K @ R @ K.T)
        self.P_prior, self.P_post, self.S_ss, self.K = P_prior, P_post, S, K
        self._tolerance = 1e-9 * float(np.abs(P_post).max())
        # "prior" or "post" while P is that steady state, None while P is being tracked
        self._phase: str | None = None

    def _at(self, P: np.ndarray, phase: str) -> str | None:
        target = self.P_prior if phase == "prior" else self.P_post
        return phase if np.abs(P - target).max() <= self._tolerance else None

    def _reset(self) -> None:
        self._phase = self._at(self._P, "post") or self._at(self._P, "prior")

    def _propagate(self, u: float) -> None:
        F = self.models.A
        # x = F x + B u
        self._x = F @ self._x + self.models.B[:, 0] * u
        if self._phase == "post":
            self._P = self.P_prior.copy()
            self._phase = "prior"
        else:
            # P = F P F^T + Q
            self._P = F @ self._P @ F.T + self.Q
            self._phase = self._at(self._P, "prior")
            if self._phase is not None:  # snap to the exact steady state
                self._P = self.P_prior.copy()

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        R, H = self._rows(mask)
        K = self.K if self._full else self.K[:, mask]
        # y = z - H x
        y = z[mask] - H @ self._x
        # x = x + K y
        self._x = self._x + K @ y
        if self._phase == "prior" and self._full:
            S = self.S_ss
            self._P = self.P_post.copy()
            self._phase = "post"
        else:
            # S = H P H^T + R
            S = H @ self._P @ H.T + R
            I_KH = np.eye(self.n) - K @ H
            # P = (I - K H) P (I - K H)^T + K R K^T
            self._P = I_KH @ self._P @ I_KH.T + K @ R @ K.T
            self._phase = self._at(self._P, "post")
        if self._phase is not None:  # snap to the exact steady state
            self._P = (self.P_prior if self._phase == "prior" else self.P_post).copy()
        self.nis = nis(y, S)


class ExtendedKalmanFilter(_Gaussian):
    """The extended Kalman filter with MuJoCo's step as the process model.

    ``x = f(x, u)`` (:meth:`CartPoleModels.f`), ``P = F P F^T + Q`` with ``F = df/dx`` at the
    previous estimate (``mjd_transitionFD`` composed over the physics steps,
    :meth:`CartPoleModels.transition`); the measurement model is linear (``h(x) = H x``), so the
    update is the Kalman update in Joseph form. The equations are filterpy's
    ``ExtendedKalmanFilter``'s, written out to call the MuJoCo step directly.
    """

    name = "ekf"

    def _propagate(self, u: float) -> None:
        # x = f(x, u);  F = df/dx (x, u)
        x, F, _ = self.models.transition_unchecked(self._x, u)
        # P = F P F^T + Q
        self._P = F @ self._P @ F.T + self.Q
        self._x = x

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        R, H = self._rows(mask)
        self._x, self._P, y, S = joseph_update(self._x, self._P, z[mask], H, R)
        self.nis = nis(y, S)


class UnscentedKalmanFilter(_Gaussian):
    """The unscented Kalman filter: filterpy's ``UnscentedKalmanFilter`` predict with
    ``MerweScaledSigmaPoints(n, alpha, beta, kappa)``, each sigma point moved by MuJoCo's step.

    ``X_i = sigma points of (x, P)``, ``x = sum_i Wm_i f(X_i, u)``,
    ``P = sum_i Wc_i (f(X_i, u) - x)(f(X_i, u) - x)^T + Q``. The measurement model is
    linear, where the unscented update equals the Kalman update: that is done in Joseph
    form. Angles are not wrapped (theta is continuous; near upright no sigma point is
    anywhere near +-pi). Defaults ``alpha=0.1, beta=2, kappa=3-n`` (Julier's choice).
    """

    name = "ukf"

    def __init__(
        self,
        models: CartPoleModels,
        R: np.ndarray,
        Q: np.ndarray,
        *,
        alpha: float = 0.1,
        beta: float = 2.0,
        kappa: float | None = None,
    ) -> None:
        super().__init__(models, R, Q)
        kappa = 3.0 - self.n if kappa is None else kappa
        if not (alpha > 0 and alpha**2 * (self.n + kappa) > 0):
            raise ValueError(f"need alpha > 0 and n + kappa > 0, got alpha={alpha}, kappa={kappa}")
        self.points = filterpy.kalman.MerweScaledSigmaPoints(
            self.n, alpha=alpha, beta=beta, kappa=kappa
        )
        f = models.f_unchecked

        def fx(x: np.ndarray, dt: float, u: float) -> np.ndarray:
            return f(x, u)

        self.ukf = filterpy.kalman.UnscentedKalmanFilter(
            dim_x=self.n, dim_z=self.m, dt=models.dt, hx=models.h, fx=fx, points=self.points
        )
        self.ukf.Q = self.Q
        self.ukf.R = self.R

    def _propagate(self, u: float) -> None:
        ukf = self.ukf
        ukf.x, ukf.P = self._x, self._P
        # X = sigma points of (x, P); x = sum Wm f(X, u); P = sum Wc (f(X,u) - x)(.)^T + Q
        ukf.predict(u=u)
        self._x, self._P = ukf.x.copy(), _symmetric(ukf.P)

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        R, H = self._rows(mask)
        self._x, self._P, y, S = joseph_update(self._x, self._P, z[mask], H, R)
        self.nis = nis(y, S)


# Added to the particle filter's P: far below any variance of the cart-pole's estimates.
_PF_P_FLOOR = 1e-14
# The most stages of progressive correction in one update.
_PF_MAX_STAGES = 50
# The particle filter's consistency gate on the predicted NIS, by the readings used: the
# chi-square 0.999 quantile (a consistent filter passes it 999 times in 1000).
_PF_NIS_GATE = {k: float(scipy.stats.chi2.ppf(0.999, k)) for k in range(1, 9)}


# -- particle filter --------------------------------------------------------------------------
class ParticleFilter(_Gaussian):
    """The bootstrap particle filter (sequential importance resampling) on the linear model.

    N particles ``x_i`` with weights ``w_i``. Predict: ``x_i = F x_i + B u + v_i`` with
    ``v_i ~ N(0, Q)`` drawn through Q's eigendecomposition (Q may be singular: the force
    disturbance's has rank 1). Update: ``w_i *= exp(-(z - H x_i)^T R^-1 (z - H x_i) / 2)``
    over the finite readings, normalised; ``x = sum_i w_i x_i``,
    ``P = sum_i w_i (x_i - x)(x_i - x)^T``. Systematic resampling
    (:func:`robolab.estimation.resampling.systematic_resample`) when the effective sample size falls
    below ``resample_below`` N. The NIS is that of the predicted moments,
    ``y = z - H x_prior``, ``S = H P_prior H^T + R``. ``particles`` is N (default 1000);
    ``seed`` seeds the filter's generator (:meth:`seed` reseeds it).
    """

    name = "pf"

    def __init__(
        self,
        models: CartPoleModels,
        R: np.ndarray,
        Q: np.ndarray,
        *,
        particles: int = 1000,
        resample_below: float = 0.5,
        regularise: bool = True,
        bandwidth: float | None = None,
        inflate: bool = True,
        seed: Any = None,
    ) -> None:
        super().__init__(models, R, Q)
        self.particles = check_number("particles", particles, 1, integer=True)
        self.regularise = bool(regularise)
        self.inflate = bool(inflate)
        self.inflated = 0
        # Silverman's bandwidth for a Gaussian kernel in n dimensions
        self.bandwidth = (
            (4.0 / (self.particles * (self.n + 2))) ** (1.0 / (self.n + 4))
            if bandwidth is None
            else bandwidth
        )
        self.resample_below = check_number("resample_below", resample_below, 0, 1)
        self.F, self.B = models.A, models.B[:, 0]
        # v = L e, e ~ N(0, I): L L^T = Q from the eigendecomposition (Q is semi-definite)
        vals, vecs = np.linalg.eigh(self.Q)
        keep = vals > 1e-12 * max(float(vals.max(initial=0.0)), 1e-300)
        self._L = vecs[:, keep] * np.sqrt(vals[keep])
        self._R_inv = np.linalg.inv(self.R)
        self.rng = np.random.default_rng(seed)
        self._X = np.zeros((self.particles, self.n))
        self._w = np.full(self.particles, 1.0 / self.particles)

    def seed(self, seed: Any) -> None:
        """Reseed the filter's generator (``numpy.random.default_rng(seed)``)."""
        self.rng = np.random.default_rng(seed)

    def _moments(self) -> None:
        # x = sum w_i x_i;  P = sum w_i (x_i - x)(x_i - x)^T
        self._x = self._w @ self._X
        e = self._X - self._x
        # a floor, so that a set of few distinct particles still has an invertible P
        self._P = (e * self._w[:, None]).T @ e + _PF_P_FLOOR * np.eye(self.n)

    def _reset(self) -> None:
        C = np.linalg.cholesky(self._P)
        self._X = self._x + self.rng.standard_normal((self.particles, self.n)) @ C.T
        self._w = np.full(self.particles, 1.0 / self.particles)
        self._moments()

    def _propagate(self, u: float) -> None:
        # x_i = F x_i + B u + v_i,  v_i ~ N(0, Q)
        noise = self.rng.standard_normal((self.particles, self._L.shape[1])) @ self._L.T
        self._X = self._X @ self.F.T + u * self.B + noise
        self._moments()

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        R, H = self._rows(mask)
        R_inv = self._R_inv if self._full else np.linalg.inv(R)
        z = z[mask]
        # y = z - H x_prior, S = H P_prior H^T + R: the NIS of the predicted moments
        y = z - H @ self._x
        self.nis = nis(y, H @ self._P @ H.T + R)
        k = len(y)
        if self.inflate and self.nis > _PF_NIS_GATE[k]:
            # the reading lies far outside the predicted spread: the cloud has lost the state
            # (too few particles for a thin posterior); widen it about its mean until the
            # reading fits (NIS = k), so that the update can pull it back
            self._X = self._x + math.sqrt(self.nis / k) * (self._X - self._x)
            self.inflated += 1
        n = self.particles
        log_w = np.log(np.maximum(self._w, 1e-300))
        left = 1.0  # the share of the reading's log-likelihood not yet applied
        for _ in range(_PF_MAX_STAGES):
            # log L_i = -(z - H x_i)^T R^-1 (z - H x_i) / 2
            r = z - self._X @ H.T
            log_lik = -0.5 * np.einsum("ij,jk,ik->i", r, R_inv, r)
            w, _ = normalise(log_w + left * log_lik)
            if effective_sample_size(w) >= self.resample_below * n:
                break
            # progressive correction: apply the largest share that keeps the effective
            # sample size at resample_below N, resample, move the copies apart, go on
            share = self._share(log_w, log_lik, left)
            self._w, _ = normalise(log_w + share * log_lik)
            self._moments()
            self._resample()
            log_w = np.log(self._w)
            left -= share
        self._w = w
        self._moments()
        if effective_sample_size(self._w) < self.resample_below * n:
            self._resample()

    def _share(self, log_w: np.ndarray, log_lik: np.ndarray, left: float) -> float:
        """The largest share in (0, left) of the log-likelihood (bisection) after which the
        effective sample size is still resample_below N."""
        lo, hi = 0.0, left
        target = self.resample_below * self.particles
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            w, _ = normalise(log_w + mid * log_lik)
            if effective_sample_size(w) >= target:
                lo = mid
            else:
                hi = mid
        return max(lo, 1e-12 * left)

    def _resample(self) -> None:
        """Systematic resampling; with ``regularise``, the copies moved apart by Liu and
        West's kernel shrinkage, which keeps the weighted mean and covariance."""
        X = self._X[systematic_resample(self._w, self.rng)]
        if self.regularise:
            # x_i = x + a (x_i - x) + h C e_i,  a^2 + h^2 = 1,  C C^T = P
            h = self.bandwidth
            n = self.particles
            gain = n / (n - 1.0) if n > 1 else 1.0
            a = math.sqrt(max(gain - h * h, 0.0))
            C = np.linalg.cholesky(self._P)
            e = self.rng.standard_normal(X.shape)
            X = self._x + a * (X - self._x) + h * (e @ C.T)
        self._X = X
        self._w = np.full(self.particles, 1.0 / self.particles)


# -- linear MMSE over a window ----------------------------------------------------------------
class LinearMMSEWindow(CartPoleEstimator):
    """The linear MMSE estimate of the current state from the last k readings and controls.

    ``Y = [z_(t-k+1), ..., z_t, u_(t-k+1), ..., u_(t-1)]`` (k m + k - 1 numbers, oldest first;
    without the controls if ``use_controls=False``), ``Z = x_t``; the estimate
    ``x = mu_Z + a^T (Y - mu_Y)`` with ``a = C_Y^-1 C_YZ`` and the error covariance
    ``P = C_Z - C_YZ^T C_Y^-1 C_YZ`` (:func:`robolab.estimation.bayes.linear_mmse`), the means and
    covariances measured on simulated trajectories (:func:`robolab.estimation.models.simulate`,
    the same force disturbance and sensors, without dropout). :attr:`theoretical_mse` is
    the diagonal of that P, per state component.

    Missing entries of Y (NaN readings, and the slots before the first reading after a
    reset) are left out: the estimate is the linear MMSE from the entries present,
    ``a_S = C_Y[S, S]^-1 C_YZ[S]``, with its own P. So the estimate is never NaN, and
    :meth:`predict` gives the estimate without the coming reading. No model and no prior:
    ``x0, P0`` only stand until the first reading.

    Without ``training`` it simulates ``runs`` x ``steps`` (``sigma_force``, ``reset_noise``,
    ``observer``, ``seed`` as in :func:`~robolab.estimation.models.simulate`). The coefficients are
    those of the closed loop they were learned on: with LQR on the true state (simulate's
    default) ``u = -K x`` is a noise-free measurement of the state and the closed loop a
    better prior than the open-loop model, and both are learned, so the estimate beats a
    Kalman filter there; trained and scored on a loop closed through an observer (LQR on a
    Kalman filter's estimate) it cannot. ``use_controls=False`` leaves the controls out.
    """

    name = "lmmse"

    def __init__(
        self,
        models: CartPoleModels,
        sensors: SensorModel,
        k: int = 10,
        *,
        use_controls: bool = True,
        training: Trajectories | None = None,
        runs: int = 100,
        steps: int = 300,
        sigma_force: float = DEFAULT_SIGMA_FORCE,
        reset_noise: float | None = None,
        observer: Observer | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__(models)
        k = check_number("k", k, 1, integer=True)
        if tuple(sensors.names) != models.measured:
            raise ValueError(
                f"the sensors read {sensors.names}, the models measure {models.measured}"
            )
        self.k = k
        self.use_controls = bool(use_controls)
        if training is None:
            training = simulate(
                models,
                sensors.copy(dropout=0.0),
                runs,
                steps,
                sigma_force=sigma_force,
                reset_noise=reset_noise,
                observer=observer,
                seed=seed,
            )
        if training.names != models.measured:
            raise ValueError(f"training readings are of {training.names}, not {models.measured}")
        Y, Z = self.windows(training, k, use_controls=self.use_controls)
        if not np.all(np.isfinite(Y)):
            raise ValueError("the training readings contain NaN (simulate without dropout)")
        if Y.shape[0] <= Y.shape[1]:
            raise ValueError(
                f"{Y.shape[0]} training windows for {Y.shape[1]} coefficients: simulate more"
            )
        moments = empirical_covariances(Y, Z)
        self.C_Y, self.C_YZ, self.C_Z = moments.C_Y, moments.C_YZ, moments.sigma_Z2
        self.mu_Y, self.mu_Z = moments.mu_Y, moments.mu_Z
        # a = C_Y^-1 C_YZ;  P = C_Z - C_YZ^T C_Y^-1 C_YZ
        self.a, self.mse = linear_mmse(self.C_Y, self.C_YZ, self.C_Z)
        self.mse = _symmetric(self.mse)
        self.theoretical_mse: np.ndarray = np.diag(self.mse).copy()
        self.training_windows = Y.shape[0]
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._reset()

    @staticmethod
    def windows(
        trajectories: Trajectories, k: int, *, use_controls: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """The training pairs ``(Y, Z)``: every window of k readings (and the k-1 controls
        between them) in every run, Y shape (N, k m [+ k - 1]), Z = the state at the
        window's last reading, shape (N, 4); N = runs (T + 2 - k)."""
        readings, controls, states = (
            trajectories.readings,
            trajectories.controls,
            trajectories.states,
        )
        R, T1, m = readings.shape
        if k > T1:
            raise ValueError(f"k = {k} is longer than the trajectories ({T1} readings)")
        # (R, T1 - k + 1, m, k) -> (R, W, k, m) -> (R, W, k m)
        zw = np.lib.stride_tricks.sliding_window_view(readings, k, axis=1)
        zw = zw.transpose(0, 1, 3, 2).reshape(R, T1 - k + 1, k * m)
        parts = [zw]
        if use_controls and k > 1:
            # window ending at reading t holds u_(t-k+1) .. u_(t-1): controls[j : j + k - 1]
            uw = np.lib.stride_tricks.sliding_window_view(controls, k - 1, axis=1)
            parts.append(uw[:, : T1 - k + 1])
        Y = np.concatenate(parts, axis=2).reshape(-1, sum(p.shape[2] for p in parts))
        Z = states[:, k - 1 :].reshape(-1, states.shape[2])
        return Y, Z

    def _reset(self) -> None:
        self._z = np.full((self.k, self.m), np.nan)
        self._u = np.full(self.k - 1, np.nan)

    def _estimate(self) -> None:
        Y = self._z.reshape(-1)
        if self.use_controls:
            Y = np.concatenate((Y, self._u))
        S = np.isfinite(Y)
        if S.all():
            a, P, mu = self.a, self.mse, self.mu_Y
        else:
            key = np.packbits(S).tobytes()
            cached = self._cache.get(key)
            if cached is None:
                # a_S = C_Y[S, S]^-1 C_YZ[S];  P_S = C_Z - C_YZ[S]^T a_S
                if S.any():
                    a = scipy.linalg.solve(self.C_Y[np.ix_(S, S)], self.C_YZ[S], assume_a="pos")
                    P = _symmetric(self.C_Z - self.C_YZ[S].T @ a)
                else:
                    a, P = np.zeros((0, self.n)), self.C_Z.copy()
                if len(self._cache) >= 4096:
                    self._cache.clear()
                cached = self._cache[key] = (a, P, self.mu_Y[S])
            a, P, mu = cached
            Y = Y[S]
        # x = mu_Z + a^T (Y - mu_Y)
        self._x = self.mu_Z + (Y - mu) @ a
        self._P = P.copy()

    def _propagate(self, u: float) -> None:
        # shift the window: the new slot waits for its reading
        self._z = np.roll(self._z, -1, axis=0)
        self._z[-1] = np.nan
        if self.k > 1:
            self._u = np.roll(self._u, -1)
            self._u[-1] = u
        self._estimate()

    def _measure(self, z: np.ndarray, mask: np.ndarray) -> None:
        self._z[-1, mask] = z[mask]
        self._estimate()

    def _no_update(self) -> None:
        self._estimate()


# -- the factory ------------------------------------------------------------------------------
def make_estimator(
    name: str,
    models: CartPoleModels,
    sensors: SensorModel,
    *,
    sigma_force: float = DEFAULT_SIGMA_FORCE,
    Q: np.ndarray | None = None,
    **kw: Any,
) -> Estimator:
    """An estimator by name ("fd", "kf", "sskf", "ekf", "ukf", "lmmse", "pf") for ``models``
    measuring ``sensors``.

    ``R = sensors.noise_covariance()``; ``Q = models.process_noise(sigma_force)`` unless
    given (Q is for the Kalman filters and the particle filter; "fd" and "lmmse" have no
    Q). Further keywords go to the estimator's class (``alpha, beta, kappa`` for "ukf"; ``k,
    use_controls, training, runs, steps, reset_noise, observer, seed`` for "lmmse";
    ``particles, resample_below, seed`` for "pf").
    """
    if name not in ESTIMATORS:
        raise ValueError(f"unknown estimator {name!r}: the estimators are {', '.join(ESTIMATORS)}")
    if tuple(sensors.names) != models.measured:
        raise ValueError(
            f"the sensors read {sensors.names} but the models measure {models.measured}: "
            "build both with the same sensor names"
        )
    R = sensors.noise_covariance()
    if name == "fd":
        return FiniteDifference(models, R, **kw)
    if name == "lmmse":
        return LinearMMSEWindow(models, sensors, sigma_force=sigma_force, **kw)
    if Q is None:
        Q = models.process_noise(sigma_force)
    cls = {
        "kf": KalmanFilter,
        "sskf": SteadyStateKalmanFilter,
        "ekf": ExtendedKalmanFilter,
        "ukf": UnscentedKalmanFilter,
        "pf": ParticleFilter,
    }[name]
    return cls(models, R, Q, **kw)
