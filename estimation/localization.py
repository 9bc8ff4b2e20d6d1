"""The cleaner's localisers: dead reckoning, EKF and UKF behind the one Estimator interface.

State ``x = [px, py, heading]`` in the map frame of :mod:`robolab.envs.room` (m, m, rad; the
heading 0 facing +x, counter-clockwise positive, wrapped to ``[-pi, pi)``).

* **Estimators** (:data:`LOCALIZERS`, :func:`make_localizer`), each an
  :class:`robolab.estimation.estimator.Estimator`: ``reset(x0, P0)``, ``predict(u)`` with the
  odometry input (:func:`robolab.estimation.odometry.odometry_input`), ``update(z)`` with the
  rangefinder readings, or ``step(u, z) -> (x, P)``. :class:`DeadReckoning` (odometry
  only), :class:`EKFLocalization` (filterpy's ``ExtendedKalmanFilter``, Joseph-form update)
  and :class:`UKFLocalization` (filterpy's ``UnscentedKalmanFilter`` with
  ``MerweScaledSigmaPoints``, a circular mean and a wrapped residual for the heading). The
  motion model is :mod:`robolab.estimation.odometry`'s, the measurement model
  :class:`robolab.estimation.rangefinder.RangeModel`; range readings are gated one by one
  (:class:`robolab.estimation.rangefinder.RangeGate`).
* **Runner** (:func:`run_localization`): drives the continuous cleaner along a covering walk
  (or random bounce), feeds every estimator the same noisy readings and scores them with
  :func:`robolab.estimation.metrics.score_estimates` (RMSE, ANEES with its 95 % band, ANIS, us/step);
  from a start the estimators are not told, or after the robot is kidnapped, also with
  :func:`robolab.estimation.metrics.localisation_scores` (how many runs found the robot, how soon).
  :class:`robolab.estimation.particle.ParticleLocalization` (``"pf"``) is among the estimators.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from robolab.checks import check_number
from robolab.estimation.estimator import EstimateError, Estimator
from robolab.estimation.metrics import localisation_scores, rmse, score_estimates
from robolab.estimation.metrics import nees as nees_of
from robolab.estimation.odometry import (
    STATE_NAMES,
    CleanerGeometry,
    OdometryNoise,
    as_cleaner,
    check_odometry,
    odometry_input,
    odometry_jacobians,
    odometry_step,
    read_sensors,
    residual_x,
    robot_settings,
    state_mean,
)
from robolab.estimation.particle import ParticleLocalization
from robolab.estimation.rangefinder import RangeGate, RangeModel, check_ranges
from robolab.geometry import wrap_angle
from robolab.layouts import Layout

__all__ = [
    "DEFAULT_LOCALIZERS",
    "GLOBAL_TARGET",
    "KIDNAP_TARGET",
    "LOCALIZERS",
    "LOCALIZER_ALIASES",
    "STARTS",
    "STATE_NAMES",
    "DeadReckoning",
    "EKFLocalization",
    "UKFLocalization",
    "canonical_localizers",
    "make_localizer",
    "run_localization",
    "start_pose",
]

LOCALIZERS = ("dr", "ekf", "ukf", "pf")
# What the runner and the cleaner's comparison run unless told: the Kalman family.
DEFAULT_LOCALIZERS = ("dr", "ekf", "ukf")
# Other names of the localisers (the pose sources of robolab.estimation.observe).
LOCALIZER_ALIASES = {"dead-reckoning": "dr"}
# What the estimators are told of the start (run_localization's start).
STARTS = ("known", "unknown", "random")
# The targets the localisation scores count against (s): global localisation, kidnapping.
GLOBAL_TARGET = 30.0
KIDNAP_TARGET = 60.0
STATE_DIM = 3
# Streams of a run's seed for the placements of the robot and for estimators that draw.
_PLACE_STREAM = 0x504C4143  # "PLAC"
_ESTIMATOR_STREAM = 0x45535449  # "ESTI"


def _is_covariance(P: np.ndarray) -> bool:
    if not np.all(np.isfinite(P)):
        return False
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return False
    return True


# -- estimators ----------------------------------------------------------------------------------
class _Localizer(Estimator):
    """The localisers' shared machinery behind :class:`~robolab.estimation.estimator.Estimator`.

    ``u``: the odometry input, a dict with ``d_left``, ``d_right`` (encoder increments, rad)
    and ``gyro_z`` (rad/s, the step's mean yaw rate) or an array of the three. ``z``: the
    rangefinder readings (m), one per ray of the range model, or None for no measurement
    update. NaN (or negative, MuJoCo's no-return) entries are dropped; of the rest, rays
    that are not smooth about the prior (:meth:`RangeModel.smooth`: near a corner or at
    grazing incidence) are left out, and the others must pass the per-ray
    :class:`RangeGate`.

    Beside the interface's counters: ``dropped`` (NaN or negative readings), ``unstable``
    (not smooth) and ``gated``, whose sum is ``skipped``; ``rejected`` counts updates or
    predictions abandoned because they gave a non-finite or non-positive-definite result
    (the estimate falls back on the prediction, so it is never NaN). A ``z`` of None skips
    the update without counting readings.

    The geometry (``dt``, ``wheel_radius``, ``track``) and the noise sigmas default to the
    cleaner's MJCF (:func:`~robolab.estimation.odometry.nominal_geometry`); :meth:`for_env` takes
    them from an env. Bad input raises ValueError naming the problem: ``P0`` not a
    symmetric positive definite 3 x 3 matrix, ``x0`` not 3 finite values, ``u`` without the
    three finite values, ``z`` of the wrong size or holding inf; a ``u`` whose prediction is
    not finite raises :class:`~robolab.estimation.estimator.EstimateError`, the state unchanged.
    """

    name = "base"
    state_names = STATE_NAMES

    @staticmethod
    def default_noise(**kwargs: float) -> OdometryNoise:
        """The odometry noise model when none is given (``kwargs`` override its terms)."""
        return OdometryNoise(**kwargs)

    def __init__(
        self,
        range_model: RangeModel | None = None,
        *,
        dt: float | None = None,
        wheel_radius: float | None = None,
        track: float | None = None,
        noise: OdometryNoise | None = None,
        range_sigma: float | None = None,
        gate: RangeGate | float | None = 0.999,
        smooth_spread: float | None = 3.0,
        max_incidence: float = math.radians(75.0),
        use_gyro: bool = True,
    ) -> None:
        super().__init__(STATE_DIM)
        self.dt, self.wheel_radius, self.track, self.range_sigma = robot_settings(
            dt, wheel_radius, track, range_sigma
        )
        self.range_model = range_model
        self.noise = self.default_noise() if noise is None else noise
        if gate is None:
            gate = RangeGate(1.0)
        elif not isinstance(gate, RangeGate):
            gate = RangeGate(float(gate))
        self.gate = gate
        if smooth_spread is not None:
            smooth_spread = check_number("smooth_spread", smooth_spread, 0)
        self.smooth_spread = smooth_spread
        self.max_incidence = check_number(
            "max_incidence (rad)", max_incidence, 0, math.pi / 2, low_open=True
        )
        self.use_gyro = bool(use_gyro)
        self.n_rays = range_model.n_rays if range_model is not None else None

    def _zero_counters(self) -> None:
        super()._zero_counters()
        self.dropped = 0
        self.gated = 0
        self.unstable = 0

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> _Localizer:
        """An estimator with the env's geometry, control step and rangefinder model."""
        raw = as_cleaner(env)
        kwargs = {**CleanerGeometry.from_env(raw).localizer_settings(), **kwargs}
        return cls(RangeModel.from_env(raw), **kwargs)

    # -- the interface's hooks ---------------------------------------------------------------
    def _reset(self) -> None:
        self._x[2] = wrap_angle(float(self._x[2]))
        self._set(self._x, self._P)

    def _check_u(self, u: Any) -> tuple[float, float, float]:
        return check_odometry(u)

    def _predict(self, odo: tuple[float, float, float]) -> None:
        self._checked_predict(odo)
        self._x, self._P = self._get()

    def _correct(self, z: np.ndarray | None) -> None:
        if z is None or self.range_model is None:
            return
        valid = np.isfinite(z) & (z >= 0)
        self.dropped += int(np.count_nonzero(~valid))
        self.skipped += int(np.count_nonzero(~valid))
        if valid.any():
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                self._update(z, valid)
        else:
            self.skipped_updates += 1
        self._x, self._P = self._get()

    # -- helpers -------------------------------------------------------------------------------
    def _check_z(self, z: Any) -> np.ndarray | None:
        return check_ranges(z, self.n_rays)

    def _checked_predict(self, odo: tuple[float, float, float]) -> None:
        """The prediction, refused (ValueError, the state unchanged) if it is not finite."""
        x0, P0 = (a.copy() for a in self._get())
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                self._propagate(odo)
                x, P = self._get()
                ok = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(P)))
            except (np.linalg.LinAlgError, ValueError):
                ok = False
        if not ok:
            self._set(x0, P0)
            raise EstimateError(
                f"the odometry input u = {list(odo)} gives a non-finite prediction from "
                f"x = {x0.tolist()}; it is not a plausible step of the robot"
            )

    def _odometry(self, x: np.ndarray, odo: tuple[float, float, float]) -> np.ndarray:
        return odometry_step(x, *odo, self.dt, self.wheel_radius, self.track, self.use_gyro)

    def _linear_predict(
        self, x: np.ndarray, P: np.ndarray, odo: tuple[float, float, float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``f(x, u)``, ``F P F^T + Q`` and ``Q``."""
        F, L = odometry_jacobians(x, *odo, self.dt, self.wheel_radius, self.track, self.use_gyro)
        M = self.noise.covariance(*odo, self.dt, self.wheel_radius, self.track)
        Q = L @ M @ L.T
        P = F @ P @ F.T + Q
        return self._odometry(x, odo), 0.5 * (P + P.T), 0.5 * (Q + Q.T)

    def _gate(
        self,
        z: np.ndarray,
        valid: np.ndarray,
        h: np.ndarray,
        s_ii: np.ndarray,
        x: np.ndarray,
        P: np.ndarray,
    ) -> np.ndarray:
        """The readings to use: valid, smooth about the prior (:meth:`RangeModel.smooth`),
        and inside the gate."""
        usable = valid & np.isfinite(h)
        if self.smooth_spread is not None:
            usable &= self.range_model.smooth(x, P, self.smooth_spread, self.max_incidence)
        unstable = int(np.count_nonzero(valid & ~usable))
        keep = usable.copy()
        keep[usable] = self.gate.accept(z[usable] - h[usable], s_ii[usable])
        gated = int(np.count_nonzero(usable & ~keep))
        self.unstable += unstable
        self.gated += gated
        self.skipped += unstable + gated
        return keep

    def _accept(self, x: np.ndarray, P: np.ndarray) -> bool:
        if np.all(np.isfinite(x)) and _is_covariance(P):
            return True
        self.rejected += 1
        return False

    # -- to implement --------------------------------------------------------------------------
    def _set(self, x: np.ndarray, P: np.ndarray) -> None:
        self._x, self._P = x, P

    def _get(self) -> tuple[np.ndarray, np.ndarray]:
        return self._x, self._P

    def _propagate(self, odo: tuple[float, float, float]) -> None:
        raise NotImplementedError

    def _update(self, z: np.ndarray, valid: np.ndarray) -> None:
        pass

    def _finish_update(self, kf: Any, x: np.ndarray, P: np.ndarray) -> None:
        """After a filterpy update: wrap the heading, symmetrise P, and keep the update only
        if it is acceptable and its NIS finite (else restore the prediction ``x``, ``P``)."""
        kf.x[2] = wrap_angle(kf.x[2])
        kf.P = 0.5 * (kf.P + kf.P.T)
        if not self._accept(kf.x, kf.P):
            kf.x, kf.P = x, P
            return
        nis = float(kf.y @ kf.SI @ kf.y)
        if not math.isfinite(nis):
            kf.x, kf.P = x, P
            self.rejected += 1
            return
        self.updates += 1
        self.nis, self.nis_dof = nis, len(kf.y)


class DeadReckoning(_Localizer):
    """Odometry only: ``x <- f(x, u)``, ``P <- F P F^T + L M L^T``; range readings are ignored.

    ``z`` is still checked (its size, when the estimator has a range model) but no reading
    is used, so ``skipped`` and the other update counters stay 0 and ``nis`` is None.
    """

    name = "dr"

    @staticmethod
    def default_noise(**kwargs: float) -> OdometryNoise:
        """Dead reckoning's terms: :meth:`~robolab.estimation.odometry.OdometryNoise.dead_reckoning`."""
        return OdometryNoise.dead_reckoning(**kwargs)

    def _predict(self, odo: tuple[float, float, float]) -> None:
        self._checked_predict(odo)

    def _propagate(self, odo: tuple[float, float, float]) -> None:
        self._x, self._P, _ = self._linear_predict(self._x, self._P, odo)

    def _correct(self, z: np.ndarray | None) -> None:
        pass


class _FilterpyLocalizer(_Localizer):
    """A localiser whose ``x`` and ``P`` live in a filterpy filter, ``self._kf`` (copies)."""

    _kf: Any

    def _set(self, x: np.ndarray, P: np.ndarray) -> None:
        self._kf.x, self._kf.P = x.copy(), P.copy()

    def _get(self) -> tuple[np.ndarray, np.ndarray]:
        return self._kf.x.copy(), self._kf.P.copy()


class EKFLocalization(_FilterpyLocalizer):
    """Extended Kalman filter: the odometry prediction and per-ray gated range updates.

    The prediction propagates the nonlinear :func:`odometry_step` and ``F P F^T + L M L^T``
    (filterpy's ``predict`` is linear, ``x = F x + B u``, so it is done here with the same
    equations). The update is filterpy's ``ExtendedKalmanFilter.update`` on the readings
    that pass the gate, with the analytic :meth:`RangeModel.jacobian`, ``R = sigma^2 I`` and
    the Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T``; the heading is wrapped after
    the update. (Range innovations are plain differences; the only angle in the problem is
    the state's heading, which enters ``h`` through sines and cosines.)
    """

    name = "ekf"

    def __init__(self, range_model: RangeModel | None = None, **kwargs: Any) -> None:
        from filterpy.kalman import ExtendedKalmanFilter

        if range_model is None:
            raise ValueError("EKFLocalization needs a RangeModel for its measurement updates")
        super().__init__(range_model, **kwargs)
        self._kf = ExtendedKalmanFilter(dim_x=STATE_DIM, dim_z=self.n_rays or 1)

    def _propagate(self, odo: tuple[float, float, float]) -> None:
        kf = self._kf
        x, P, Q = self._linear_predict(kf.x, kf.P, odo)
        kf.Q = Q
        kf.x, kf.P = x, P
        kf.x_prior, kf.P_prior = x.copy(), P.copy()

    def _update(self, z: np.ndarray, valid: np.ndarray) -> None:
        kf = self._kf
        x, P = kf.x.copy(), kf.P.copy()
        h, H = self.range_model.ranges_and_jacobian(x)
        r2 = self.range_sigma**2
        s_ii = np.einsum("ij,jk,ik->i", H, P, H) + r2
        keep = self._gate(z, valid, h, s_ii, x, P)
        if not keep.any():
            return
        Hk, hk = H[keep], h[keep]
        R = r2 * np.eye(len(hk))
        try:
            kf.update(z[keep], HJacobian=lambda _x: Hk, Hx=lambda _x: hk, R=R)
        except (np.linalg.LinAlgError, ValueError):
            kf.x, kf.P = x, P
            self.rejected += 1
            return
        self._finish_update(kf, x, P)


class UKFLocalization(_FilterpyLocalizer):
    """Unscented Kalman filter (filterpy ``UnscentedKalmanFilter``, ``MerweScaledSigmaPoints``).

    Sigma points go through :func:`odometry_step` (prediction) and :meth:`RangeModel.ranges`
    (update). The state mean averages the heading on the circle (``atan2`` of the weighted
    sines and cosines) and the state residual wraps the heading difference, so sigma points
    either side of +-pi average to +-pi, not 0. The process noise is additive,
    ``Q = L M L^T`` at the prior mean. The gate uses the unscented innovation variances
    before the update; the update is filterpy's on the readings that pass. ``alpha`` (0.5
    by default) spreads the sigma points by ``alpha sqrt(3 P)`` about the mean.
    """

    name = "ukf"

    def __init__(
        self,
        range_model: RangeModel | None = None,
        *,
        alpha: float = 0.5,
        beta: float = 2.0,
        kappa: float = 0.0,
        **kwargs: Any,
    ) -> None:
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        if range_model is None:
            raise ValueError("UKFLocalization needs a RangeModel for its measurement updates")
        super().__init__(range_model, **kwargs)
        points = MerweScaledSigmaPoints(
            STATE_DIM, alpha=alpha, beta=beta, kappa=kappa, subtract=residual_x
        )
        self._kf = UnscentedKalmanFilter(
            dim_x=STATE_DIM,
            dim_z=self.n_rays or 1,
            dt=self.dt,
            hx=self._hx,
            fx=self._fx,
            points=points,
            x_mean_fn=state_mean,
            residual_x=residual_x,
        )
        self._h_cache: dict[bytes, np.ndarray] = {}

    def _fx(self, x: np.ndarray, dt: float, odo: tuple[float, float, float]) -> np.ndarray:
        return self._odometry(x, odo)

    def _hx(self, x: np.ndarray, keep: np.ndarray) -> np.ndarray:
        h = self._h_cache.get(np.ascontiguousarray(x).tobytes())
        if h is None:
            h = self.range_model.ranges(x)
        return h[keep]

    def _propagate(self, odo: tuple[float, float, float]) -> None:
        kf = self._kf
        x0, P0 = kf.x.copy(), kf.P.copy()
        _, _, Q = self._linear_predict(x0, P0, odo)
        kf.Q = Q
        try:
            kf.predict(odo=odo)
        except (np.linalg.LinAlgError, ValueError):
            kf.x, kf.P, _ = self._linear_predict(x0, P0, odo)
            self.rejected += 1
            kf.sigmas_f = kf.points_fn.sigma_points(kf.x, kf.P)
            return
        kf.x[2] = wrap_angle(kf.x[2])
        kf.P = 0.5 * (kf.P + kf.P.T)
        if not _is_covariance(kf.P):  # fall back on the linearised prediction
            self.rejected += 1
            kf.x, kf.P, _ = self._linear_predict(x0, P0, odo)
            kf.sigmas_f = kf.points_fn.sigma_points(kf.x, kf.P)

    def _update(self, z: np.ndarray, valid: np.ndarray) -> None:
        kf = self._kf
        x, P = kf.x.copy(), kf.P.copy()
        sigmas = kf.sigmas_f
        hs = self.range_model.ranges(sigmas)  # (2n+1, K)
        self._h_cache = {
            np.ascontiguousarray(s).tobytes(): h for s, h in zip(sigmas, hs, strict=True)
        }
        r2 = self.range_sigma**2
        with np.errstate(invalid="ignore"):
            zp = kf.Wm @ hs
            s_ii = kf.Wc @ (hs - zp) ** 2 + r2
        finite = np.all(np.isfinite(hs), axis=0)
        keep = self._gate(z, valid, np.where(finite, zp, np.nan), s_ii, x, P)
        if not keep.any():
            return
        R = r2 * np.eye(int(keep.sum()))
        try:
            kf.update(z[keep], R=R, keep=keep)
        except (np.linalg.LinAlgError, ValueError):
            kf.x, kf.P = x, P
            self.rejected += 1
            return
        finally:
            self._h_cache = {}
        self._finish_update(kf, x, P)


_CLASSES: dict[str, type[Any]] = {
    "dr": DeadReckoning,
    "ekf": EKFLocalization,
    "ukf": UKFLocalization,
    "pf": ParticleLocalization,
}


def canonical_localizers(names: Sequence[str] | str) -> tuple[str, ...]:
    """Localiser names (a sequence or a comma-separated string) with aliases replaced
    (``"dead-reckoning"`` is ``"dr"``); ValueError naming any unknown one."""
    if isinstance(names, str):
        names = [s.strip() for s in names.split(",") if s.strip()]
    out = tuple(LOCALIZER_ALIASES.get(n, n) for n in names)
    unknown = [n for n in out if n not in _CLASSES]
    if unknown:
        raise ValueError(
            f"unknown estimator(s) {', '.join(map(repr, unknown))}: the estimators are "
            f"{', '.join(LOCALIZERS)} (dead-reckoning is dr)"
        )
    return out


def _localizer_class(name: str) -> type[Any]:
    name = LOCALIZER_ALIASES.get(name, name)
    if name not in _CLASSES:
        raise ValueError(f"unknown estimator {name!r}; the estimators are {', '.join(LOCALIZERS)}")
    return _CLASSES[name]


def make_localizer(name: str, env: Any, **kwargs: Any) -> Estimator:
    """``"dr"``, ``"ekf"``, ``"ukf"`` or ``"pf"`` (:class:`~robolab.estimation.particle.ParticleLocalization`)
    for a cleaner env (its geometry and rangefinders)."""
    return _localizer_class(name).for_env(env, **kwargs)


def scaled_noise(name: str, geometry: CleanerGeometry, noise_scale: float) -> dict[str, Any]:
    """The keyword arguments ``range_sigma`` and ``noise`` of localiser ``name`` reading
    sensors whose noise is ``noise_scale`` times ``geometry``'s: the sensor sigmas scaled
    (the range sigma at least 1 mm, the model's own accuracy on a tilted robot), the
    estimator's own slip and skid terms as they are."""
    return {
        "range_sigma": max(geometry.range_sigma * noise_scale, 1e-3),
        "noise": _localizer_class(name).default_noise(
            encoder_sigma=geometry.encoder_sigma * noise_scale,
            gyro_sigma=geometry.gyro_sigma * noise_scale,
        ),
    }


# -- runner ---------------------------------------------------------------------------------
def walk_env(layout: Any, steps: int) -> Any:
    """The Cleaner-v0 that localisation runs on: noise-free sensors (the runner adds the
    noise it scores), a coverage goal that never ends the episode, ``steps`` steps and one."""
    import gymnasium as gym

    return gym.make(
        "robolab/Cleaner-v0",
        layout=layout,
        sensor_noise=0.0,
        coverage_goal=1.0,
        max_episode_steps=steps + 1,
    )


def start_pose(raw: Any) -> np.ndarray:
    """The pose the env's reset aims for: the entrance centre, facing into the room."""
    entrance = raw.layout.entrance
    inside = raw.layout.neighbours(entrance)
    dr, dc = (inside[0][0] - entrance[0], inside[0][1] - entrance[1]) if inside else (-1, 0)
    x, y = raw.frame.center(entrance)
    return np.array((x, y, math.atan2(-dr, dc)))


def run_localization(
    layout: str | Layout = "seed-room-a",
    steps: int = 400,
    seed: int = 0,
    estimators: Sequence[str] = DEFAULT_LOCALIZERS,
    policy: str = "exact",
    *,
    runs: int = 1,
    noise_scale: float = 1.0,
    P0: Any = None,
    dropout: float = 0.0,
    outliers: float = 0.0,
    estimator_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
    start: str = "known",
    kidnap_at: float | None = None,
    on_step: Callable[[int, int, np.ndarray, Mapping[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Drive the continuous cleaner and localise it with every estimator on the same readings.

    Each run ``j`` (seed ``seed + j``) resets ``robolab/Cleaner-v0`` on ``layout`` (sensor
    noise off in the env), follows the built-in ``policy`` (``"exact"``: the minimum
    covering walk; ``"bounce"``: random bounce; both steer from the true pose) for ``steps``
    control steps, and reads the sensors with :func:`~robolab.estimation.odometry.read_sensors`
    (noise ``noise_scale`` x the MJCF sigmas, from ``numpy.random.default_rng(seed + j)``).
    Each reading is dropped (NaN) with probability ``dropout`` and replaced by an unmapped
    obstacle's return (uniform between 0 and the true range) with probability ``outliers``.

    ``start`` says what the estimators know of the start (:data:`STARTS`): ``"known"``
    (default): the robot starts where the env's reset puts it (the entrance centre, facing
    in) and every estimator starts from that pose with ``P0`` (default: the variance of the
    reset's uniform +-``reset_noise_scale`` noise, ``s^2 / 3``, on all three);
    ``"unknown"``: the robot starts there but the estimators are not told
    (:func:`robolab.estimation.placement.reset_unknown`: the particle filter from the uniform belief
    over the free floor, the others from its mean and covariance); ``"random"``: as
    ``"unknown"``, and the robot is put at a random free pose first
    (:func:`robolab.estimation.placement.random_free_pose`; with the exact walk it drives on along
    the walk from the tile it is put on). ``kidnap_at`` (s): at that time the robot is
    picked up and put down at a random free pose on another tile, and no estimator is told.
    With either, the exact walk starts again whenever it ends, and the result gains a
    ``localisation`` entry per estimator (:func:`robolab.estimation.metrics.localisation_scores`,
    from the start or from the kidnapping). Random draws for the placements and of the
    particle filter come from streams of the run's seed apart from the sensor noise's.
    ``on_step(run, t, true_pose, estimators)``, if given, is called after every step (``t``
    from 1) with the estimators by name: to watch them (the particles of a particle filter).

    Returns a dict: ``true`` (runs, steps + 1, 3) poses; ``estimators[name]`` with ``x``
    (runs, steps + 1, 3), ``P`` (runs, steps + 1, 3, 3), ``nees`` (runs, steps + 1), ``nis``
    and ``nis_dof`` (runs, steps; NaN / 0 where no update), ``rmse_position`` (m),
    ``rmse_heading`` (rad) over all runs and steps after the start, ``final_position_error``
    (m, mean over runs), ``anees`` (mean NEES over runs and steps), ``anees_band`` (the 95 %
    band of a per-step average over ``runs`` runs), ``anees_in_band`` (the fraction of steps
    whose run-averaged NEES lies in it), ``anis`` (mean NIS), ``anis_per_dof`` (sum of NIS
    over sum of readings used, 1 for a consistent filter), counters, and ``us_per_step``
    (the mean wall time of ``step``).

    The runs follow the same walk, so their NEES are correlated: the per-step band, drawn
    for independent runs, is stricter than it looks (measured on seed-room-a, EKF: 0.90 of
    the steps inside for 3 runs x 300 steps, 0.55 for 20 x 400, at ANEES 2.8 and 3.25).
    """
    from robolab.controllers import TileWalkFollower, builtin_policy
    from robolab.estimation.metrics import check_memory
    from robolab.estimation.placement import (
        LoopingWalk,
        place_robot,
        random_free_pose,
        reset_unknown,
    )

    noise_scale = check_number("noise_scale", noise_scale, 0)
    estimators = canonical_localizers(estimators)
    if not estimators:
        raise ValueError("no estimators given")
    dropout = check_number("dropout", dropout, 0, 1)
    outliers = check_number("outliers", outliers, 0, 1)
    if start not in STARTS:
        raise ValueError(f"start must be one of {', '.join(STARTS)}, got {start!r}")
    # per run and step: the true pose, and each estimator's x, P and NIS
    runs, steps = check_memory(runs, steps, 3 + len(estimators) * (3 + 9 + 2))
    estimator_kwargs = {
        canonical_localizers([k])[0]: v for k, v in dict(estimator_kwargs or {}).items()
    }

    env = walk_env(layout, steps)
    raw = env.unwrapped
    kidnap_step = None
    if kidnap_at is not None:
        kidnap_at = check_number("kidnap_at (s)", kidnap_at, 0, low_open=True)
        kidnap_step = int(round(kidnap_at / raw.dt))
        if kidnap_step >= steps:
            env.close()
            raise ValueError(
                f"kidnap_at = {kidnap_at} s is at step {kidnap_step}, not before the run's end "
                f"({steps} steps of {raw.dt} s = {steps * raw.dt:g} s): kidnap earlier or "
                "run longer"
            )
    lost = start != "known" or kidnap_step is not None
    geometry = CleanerGeometry.from_env(raw)
    s0 = raw.reset_noise_scale
    P_start = np.diag([max(s0, 1e-3) ** 2 / 3.0] * 3) if P0 is None else np.asarray(P0, float)
    x_start = start_pose(raw)
    ests = {
        name: make_localizer(
            name,
            raw,
            **{**scaled_noise(name, geometry, noise_scale), **estimator_kwargs.get(name, {})},
        )
        for name in estimators
    }
    walk = None
    n_rays = len(raw.range_sensor_names)

    true = np.zeros((runs, steps + 1, 3))
    xs = {n: np.zeros((runs, steps + 1, 3)) for n in estimators}
    Ps = {n: np.zeros((runs, steps + 1, 3, 3)) for n in estimators}
    nis = {n: np.full((runs, steps + 1), np.nan) for n in estimators}
    nis_dof = {n: np.zeros((runs, steps + 1), dtype=int) for n in estimators}
    seconds = dict.fromkeys(estimators, 0.0)
    counters = {
        n: dict.fromkeys(("updates", "skipped", "dropped", "gated", "unstable", "rejected"), 0)
        for n in estimators
    }

    for j in range(runs):
        run_seed = seed + j
        rng = np.random.default_rng(run_seed)
        placing = np.random.default_rng([run_seed, _PLACE_STREAM])
        obs, _ = env.reset(seed=run_seed)
        if walk is not None:  # the covering walks are planned once (0.2 s), then replayed
            drive = walk
            drive.reset()
        else:
            drive = builtin_policy(policy, env, seed=run_seed)
            if isinstance(drive, TileWalkFollower):
                walk = drive = LoopingWalk(drive) if lost else drive
        if start == "random":
            pose, tile = random_free_pose(raw, placing)
            obs = place_robot(raw, pose, obs)
            if isinstance(drive, LoopingWalk):
                drive.jump(tile)
        reading = read_sensors(raw, rng, noise_scale)
        true[j, 0] = (*raw.robot_position(), raw.robot_heading())
        for name, est in ests.items():
            if hasattr(est, "seed"):  # estimators that draw: one stream per run
                est.seed([run_seed, _ESTIMATOR_STREAM])
            if start == "known":
                est.reset(x_start, P_start)
            else:
                reset_unknown(est, raw)
            xs[name][j, 0], Ps[name][j, 0] = est.x, est.P
        for t in range(steps):
            if t == kidnap_step:
                pose, tile = random_free_pose(raw, placing, avoid=raw.robot_tile())
                obs = place_robot(raw, pose, obs)
                reading = read_sensors(raw, rng, noise_scale)
                if isinstance(drive, LoopingWalk):
                    drive.jump(tile)
            obs, _, terminated, truncated, info = env.step(drive(obs))
            if "physics_warning" in info:
                raise RuntimeError(f"run {j}, step {t}: {info['physics_warning']}")
            new = read_sensors(raw, rng, noise_scale)
            u = odometry_input(reading, new)
            reading = new
            z = new["ranges"].copy()
            if dropout:
                z[rng.random(n_rays) < dropout] = np.nan
            if outliers:
                bad = rng.random(n_rays) < outliers
                z[bad] = rng.uniform(0.0, 1.0, int(bad.sum())) * np.nan_to_num(z[bad])
            true[j, t + 1] = (*raw.robot_position(), raw.robot_heading())
            for name, est in ests.items():
                t0 = time.perf_counter()
                x, P = est.step(u, z)
                seconds[name] += time.perf_counter() - t0
                xs[name][j, t + 1], Ps[name][j, t + 1] = x, P
                if est.nis is not None:
                    nis[name][j, t + 1], nis_dof[name][j, t + 1] = est.nis, est.nis_dof
            if on_step is not None:
                on_step(j, t + 1, true[j, t + 1], ests)
        for name, est in ests.items():
            for key in counters[name]:
                counters[name][key] += getattr(est, key, 0)  # the PF gates nothing
    env.close()

    result: dict[str, Any] = {
        "layout": raw.layout.name,
        "policy": policy,
        "steps": steps,
        "runs": runs,
        "seeds": [seed + j for j in range(runs)],
        "dt": raw.dt,
        "noise_scale": noise_scale,
        "start": start,
        "kidnap_at": kidnap_at,
        "kidnap_step": kidnap_step,
        "true": true,
        "estimators": {},
    }
    for name in estimators:
        err = true - xs[name]
        err[..., 2] = wrap_angle(err[..., 2])
        diverged = ~np.isfinite(xs[name]).all(axis=(1, 2)) | ~np.isfinite(Ps[name]).all(
            axis=(1, 2, 3)
        )
        # The averages leave out t = 0 only: the estimators start from the reset's own prior.
        scores = score_estimates(
            name,
            true,
            xs[name],
            Ps[name],
            nis[name],
            nis_dof[name],
            burn_in=1,
            seconds=seconds[name],
            skipped=counters[name]["skipped"],
            skipped_updates=counters[name]["rejected"],
            diverged=diverged,
            errors=err,
        )
        if lost:
            scores.localisation = localisation_scores(
                err,
                raw.dt,
                from_step=kidnap_step or 0,
                target_seconds=KIDNAP_TARGET if kidnap_step is not None else GLOBAL_TARGET,
            )
        used = nis_dof[name] > 0
        rmse_ = rmse(err, 1)
        result["estimators"][name] = {
            "scores": scores,
            "x": xs[name],
            "P": Ps[name],
            "nees": nees_of(err, Ps[name]),
            "nis": nis[name][:, 1:],
            "nis_dof": nis_dof[name][:, 1:],
            "rmse_position": float(np.hypot(rmse_[0], rmse_[1])),
            "rmse_heading": float(rmse_[2]),
            "final_position_error": float(np.mean(np.hypot(err[:, -1, 0], err[:, -1, 1]))),
            "anees": scores.anees,
            "anees_band": scores.anees_band,
            "anees_in_band": scores.anees_steps_inside,
            "anis": scores.anis,
            "anis_per_dof": (
                float(nis[name][used].sum() / nis_dof[name][used].sum()) if used.any() else None
            ),
            **counters[name],
            "us_per_step": scores.us_per_step,
            "localisation": scores.localisation,
        }
    return result
