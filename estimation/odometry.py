"""The cleaner's motion model: differential-drive odometry from the wheel encoders and gyro.

State ``x = [px, py, heading]`` in the map frame of :mod:`robolab.envs.room` (m, m, rad; the
heading 0 facing +x, counter-clockwise positive, wrapped to ``[-pi, pi)``).

* **Geometry** (:class:`CleanerGeometry`): wheel radius, track, control step and the MJCF
  noise sigmas, read from a cleaner env (its accessors) or, without one, from the cleaner
  that ``robolab/Cleaner-v0`` builds by default (:func:`nominal_geometry`).
* **Sensors** (:func:`read_sensors`): the wheel encoders (``jointpos``), the gyro's z and the
  ring of rangefinders, read through :class:`robolab.sensors.SensorModel` (the MJCF noise
  sigmas times a scale); MuJoCo's -1 (no surface within range) becomes NaN.
* **Motion model** (:func:`odometry_step`, :func:`odometry_jacobians`,
  :func:`process_noise`): differential drive from the encoder increments ``d_left``,
  ``d_right`` (wheel angles, rad) over one control step, the heading change from the gyro
  (or from the encoders), moved along the arc of constant curvature. The input noise is the
  encoder and gyro read-out noise plus slip terms measured on the simulated robot
  (:class:`OdometryNoise`).

Timing note: MuJoCo computes ``data.sensordata`` in ``mj_forward`` at the *start* of
``mj_step``, so after an env step the sensors lag the state (``qpos``) by one physics step
(10 ms: 4 mm at full speed, 0.03 rad in a spin). :func:`read_sensors` therefore runs
``mujoco.mj_forward`` first (``refresh=True``), which recomputes derived quantities only and
leaves the simulated trajectory unchanged.
"""

from __future__ import annotations

import functools
import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robolab.checks import check_number
from robolab.geometry import wrap_angle
from robolab.sensors import SensorModel

__all__ = [
    "ODOMETRY_KEYS",
    "STATE_NAMES",
    "CleanerGeometry",
    "OdometryNoise",
    "as_cleaner",
    "check_odometry",
    "nominal_geometry",
    "odometry_input",
    "odometry_jacobians",
    "odometry_step",
    "odometry_steps",
    "process_noise",
    "read_sensors",
    "residual_x",
    "robot_settings",
    "state_mean",
]

# The odometry input, in this order when given as an array.
ODOMETRY_KEYS = ("d_left", "d_right", "gyro_z")
# The cleaner's state, x = [px, py, heading] (m, m, rad).
STATE_NAMES = ("px", "py", "heading")


# -- the robot ----------------------------------------------------------------------------------
def as_cleaner(env: Any) -> Any:
    """The :class:`robolab.envs.cleaner.CleanerEnv` under ``env`` (ValueError if it is none)."""
    from robolab.envs.cleaner import CleanerEnv

    raw = getattr(env, "unwrapped", env)
    if not isinstance(raw, CleanerEnv):
        raise ValueError(f"this works on the cleaner envs, not {type(raw).__name__}")
    return raw


@dataclass(frozen=True)
class CleanerGeometry:
    """What the odometry and the rangefinder model need of the robot, from its MJCF.

    ``wheel_radius``, ``track`` (m), ``dt`` (s, one control step), the read-out noise
    sigmas ``encoder_sigma`` (rad), ``gyro_sigma`` (rad/s), ``range_sigma`` (m, the first
    rangefinder's), and the rangefinder sites in the body frame: ``range_sites`` and
    ``range_directions`` ((K, 2): position and unit ray direction), ``range_height`` (m).
    """

    wheel_radius: float
    track: float
    dt: float
    encoder_sigma: float
    gyro_sigma: float
    range_sigma: float
    range_sites: np.ndarray
    range_directions: np.ndarray
    range_height: float

    @classmethod
    def from_env(cls, env: Any) -> CleanerGeometry:
        """The geometry of a cleaner env (wrapped or not): its accessors and its MJCF."""
        raw = as_cleaner(env)
        m = raw.model
        sites, directions = [], []
        for name in raw.range_sensor_names:
            site = m.site(name)
            # The site's z axis, the ray direction: third column of its rotation matrix.
            w, qx, qy, qz = site.quat
            directions.append((2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx)))
            sites.append(site.pos[:2])
        first = raw.range_sensor_names[0]
        return cls(
            wheel_radius=float(raw.wheel_radius),
            track=float(raw.track),
            dt=float(raw.dt),
            encoder_sigma=float(m.sensor_noise[m.sensor("left_encoder").id]),
            gyro_sigma=float(m.sensor_noise[m.sensor("gyro").id]),
            range_sigma=float(raw.range_sigma[0]),
            range_sites=np.array(sites, dtype=float),
            range_directions=np.array(directions, dtype=float),
            range_height=float(m.site(first).pos[2]),
        )

    @property
    def range_radius(self) -> float:
        """How far out on the rim the rangefinders sit (m)."""
        return float(np.hypot(*self.range_sites[0]))

    def localizer_settings(self) -> dict[str, float]:
        """``dt``, ``wheel_radius``, ``track`` and ``range_sigma`` for a localiser of this
        robot (a noise-free MJCF's range sigma 0 would make R singular: then the nominal one)."""
        return {
            "dt": self.dt,
            "wheel_radius": self.wheel_radius,
            "track": self.track,
            "range_sigma": self.range_sigma or nominal_geometry().range_sigma,
        }


@functools.cache
def nominal_geometry() -> CleanerGeometry:
    """The geometry of the cleaner that ``robolab/Cleaner-v0`` builds by default (cached)."""
    from robolab.envs.cleaner import CleanerEnv

    env = CleanerEnv()
    try:
        return CleanerGeometry.from_env(env)
    finally:
        env.close()


def robot_settings(
    dt: float | None, wheel_radius: float | None, track: float | None, range_sigma: float | None
) -> tuple[float, float, float, float]:
    """``(dt, wheel_radius, track, range_sigma)`` checked (> 0), each None taken from
    :func:`nominal_geometry`."""
    if None in (dt, wheel_radius, track, range_sigma):
        nominal = nominal_geometry()
        dt = nominal.dt if dt is None else dt
        wheel_radius = nominal.wheel_radius if wheel_radius is None else wheel_radius
        track = nominal.track if track is None else track
        range_sigma = nominal.range_sigma if range_sigma is None else range_sigma
    return (
        check_number("dt", dt, 0, low_open=True),
        check_number("wheel_radius", wheel_radius, 0, low_open=True),
        check_number("track", track, 0, low_open=True),
        check_number("range_sigma", range_sigma, 0, low_open=True),
    )


# -- the state -----------------------------------------------------------------------------------
def residual_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """State difference ``a - b`` with the heading difference wrapped."""
    d = np.subtract(a, b)
    d[2] = wrap_angle(d[2])
    return d


def state_mean(sigmas: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean of sigma points: positions arithmetically, the heading on the circle."""
    x = np.empty(3)
    x[:2] = weights @ sigmas[:, :2]
    x[2] = math.atan2(weights @ np.sin(sigmas[:, 2]), weights @ np.cos(sigmas[:, 2]))
    return x


# -- sensors ------------------------------------------------------------------------------------
# One SensorModel per env and noise scale: the encoders, the gyro and the rangefinders.
_SENSORS: weakref.WeakKeyDictionary[Any, dict[float, SensorModel]] = weakref.WeakKeyDictionary()


def _sensor_model(raw: Any, noise_scale: float) -> SensorModel:
    models = _SENSORS.setdefault(raw, {})
    # A cleaner in random rooms builds a new model at every reset: read with the current one.
    if noise_scale not in models or models[noise_scale].model is not raw.model:
        names = ("left_encoder", "right_encoder", "gyro", *raw.range_sensor_names)
        models[noise_scale] = SensorModel(raw.model, names, noise_scale=noise_scale)
    return models[noise_scale]


def read_sensors(
    env: Any, rng: np.random.Generator, noise_scale: float = 1.0, *, refresh: bool = True
) -> dict[str, Any]:
    """Noisy read-out of the cleaner's encoders, gyro z and rangefinders.

    :meth:`robolab.sensors.SensorModel.read` of ``left_encoder``, ``right_encoder``,
    ``gyro`` and the rangefinders, with the MJCF ``noise`` standard deviations times
    ``noise_scale`` and the noise drawn from ``rng``. A rangefinder that sees nothing
    (MuJoCo's -1) reads NaN. With ``refresh`` (default) ``mujoco.mj_forward`` runs first so
    the readings belong to the current state, not to the start of the last physics step
    (see the module notes).

    Returns ``{"left_encoder", "right_encoder"}`` (rad), ``"gyro_z"`` (rad/s) and
    ``"ranges"`` (m, an array, one per rangefinder ``range_0..``).
    """
    raw = as_cleaner(env)
    noise_scale = check_number("noise_scale", noise_scale, 0)
    sensors = _sensor_model(raw, noise_scale)
    sensors.rng = rng
    true = sensors.read_true(raw.data, forward=refresh)
    y = sensors.read(raw.data, forward=False)
    at = sensors.slices
    first_range = at[raw.range_sensor_names[0]].start
    ranges = y[first_range:]
    ranges[true[first_range:] < 0] = np.nan
    return {
        "left_encoder": float(y[at["left_encoder"].start]),
        "right_encoder": float(y[at["right_encoder"].start]),
        "gyro_z": float(y[at["gyro"].start + 2]),  # the gyro's z
        "ranges": ranges,
    }


def odometry_input(previous: Mapping[str, Any], current: Mapping[str, Any]) -> dict[str, float]:
    """The odometry input between two :func:`read_sensors` read-outs one control step apart.

    ``d_left``, ``d_right``: encoder increments (rad); ``gyro_z``: the trapezoidal mean of the
    two gyro samples (rad/s), the better estimate of the step's mean yaw rate (measured: a
    per-step heading error of 3.4e-3 rad rms against 4.6e-3 rad for the last sample alone).
    """
    return {
        "d_left": float(current["left_encoder"]) - float(previous["left_encoder"]),
        "d_right": float(current["right_encoder"]) - float(previous["right_encoder"]),
        "gyro_z": 0.5 * (float(current["gyro_z"]) + float(previous["gyro_z"])),
    }


def check_odometry(u: Any) -> tuple[float, float, float]:
    """``u`` (a dict with :data:`ODOMETRY_KEYS`, or an array of the three) as three floats."""
    if isinstance(u, Mapping):
        missing = [k for k in ODOMETRY_KEYS if k not in u]
        if missing:
            raise ValueError(f"u is missing {missing}; it needs {list(ODOMETRY_KEYS)}")
        values = [u[k] for k in ODOMETRY_KEYS]
    else:
        values = u
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"u must hold three numbers {list(ODOMETRY_KEYS)}, got {u!r}") from err
    if arr.shape != (3,):
        raise ValueError(
            f"u must be a dict or an array of {list(ODOMETRY_KEYS)} (3 values), got shape "
            f"{arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"u must be finite, got {arr.tolist()}")
    return float(arr[0]), float(arr[1]), float(arr[2])


# -- motion model ----------------------------------------------------------------------------
def _sinc_half(dtheta: float) -> tuple[float, float]:
    """``c = sin(a)/a`` for ``a = dtheta/2`` and ``dc/da``."""
    a = 0.5 * dtheta
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0, -a / 3.0
    s, c = math.sin(a), math.cos(a)
    return s / a, (a * c - s) / (a * a)


def _increments(
    d_left: float, d_right: float, gyro_z: float, dt: float, radius: float, track: float, gyro: bool
) -> tuple[float, float]:
    ds = radius * 0.5 * (d_left + d_right)
    dtheta = gyro_z * dt if gyro else radius * (d_right - d_left) / track
    return ds, dtheta


def odometry_step(
    x: Any,
    d_left: float,
    d_right: float,
    gyro_z: float,
    dt: float,
    radius: float,
    track: float,
    use_gyro: bool = True,
) -> np.ndarray:
    """The pose after one step of differential-drive odometry.

    The centre moves ``ds = radius (d_left + d_right) / 2`` along an arc over which the heading
    turns by ``dtheta = gyro_z dt`` (``use_gyro``) or ``radius (d_right - d_left) / track``
    (encoders only): the chord is ``ds sin(dtheta/2) / (dtheta/2)`` long at the mid-heading
    ``heading + dtheta/2``, exact for a constant-curvature step.
    """
    x = np.asarray(x, dtype=float)
    ds, dtheta = _increments(d_left, d_right, gyro_z, dt, radius, track, use_gyro)
    c, _ = _sinc_half(dtheta)
    mid = x[2] + 0.5 * dtheta
    return np.array(
        (
            x[0] + ds * c * math.cos(mid),
            x[1] + ds * c * math.sin(mid),
            wrap_angle(x[2] + dtheta),
        )
    )


def odometry_steps(
    x: np.ndarray,
    d_left: Any,
    d_right: Any,
    gyro_z: Any,
    dt: float,
    radius: float,
    track: float,
    use_gyro: bool = True,
    lateral: Any = 0.0,
) -> np.ndarray:
    """:func:`odometry_step` for many poses at once: ``x`` (N, 3), the inputs floats or (N,)
    arrays (one draw of the input noise per particle), plus a sideways slip ``lateral`` (m,
    along the mid-heading's normal, the fourth noise input of :func:`odometry_jacobians`).
    Returns a new (N, 3) array, headings wrapped."""
    ds = radius * 0.5 * (np.asarray(d_left) + np.asarray(d_right))
    if use_gyro:
        dtheta = np.asarray(gyro_z) * dt
    else:
        dtheta = radius * (np.asarray(d_right) - np.asarray(d_left)) / track
    half = 0.5 * dtheta
    chord = ds * np.sinc(half / math.pi)  # ds sin(a) / a, a = dtheta / 2
    mid = x[:, 2] + half
    cm, sm = np.cos(mid), np.sin(mid)
    out = np.empty_like(x)
    out[:, 0] = x[:, 0] + chord * cm - lateral * sm
    out[:, 1] = x[:, 1] + chord * sm + lateral * cm
    out[:, 2] = wrap_angle(x[:, 2] + dtheta)
    return out


def odometry_jacobians(
    x: Any,
    d_left: float,
    d_right: float,
    gyro_z: float,
    dt: float,
    radius: float,
    track: float,
    use_gyro: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """``F = df/dx`` (3 x 3) and ``L = df/dw`` (3 x 4) of :func:`odometry_step`.

    The noise ``w = [d_left, d_right, gyro_z, lateral]`` is the error of the two encoder
    increments (rad), of the gyro rate (rad/s) and a sideways slip of the centre (m, along
    the mid-heading's normal), the inputs of :meth:`OdometryNoise.covariance`.
    """
    x = np.asarray(x, dtype=float)
    ds, dtheta = _increments(d_left, d_right, gyro_z, dt, radius, track, use_gyro)
    c, dc = _sinc_half(dtheta)
    mid = x[2] + 0.5 * dtheta
    cm, sm = math.cos(mid), math.sin(mid)
    F = np.array(((1.0, 0.0, -ds * c * sm), (0.0, 1.0, ds * c * cm), (0.0, 0.0, 1.0)))
    d_ds = np.array((c * cm, c * sm, 0.0))  # d f / d ds
    d_dtheta = np.array(  # d f / d dtheta, with dc/d(dtheta) = dc/da / 2
        (ds * 0.5 * (dc * cm - c * sm), ds * 0.5 * (dc * sm + c * cm), 1.0)
    )
    L = np.zeros((3, 4))
    if use_gyro:
        L[:, 0] = d_ds * radius / 2
        L[:, 1] = d_ds * radius / 2
        L[:, 2] = d_dtheta * dt
    else:
        L[:, 0] = d_ds * radius / 2 - d_dtheta * radius / track
        L[:, 1] = d_ds * radius / 2 + d_dtheta * radius / track
    L[:, 3] = (-sm, cm, 0.0)
    return F, L


@dataclass(frozen=True)
class OdometryNoise:
    """The odometry input noise, read-out plus slip, as variances per control step.

    * ``encoder_sigma`` (rad): read-out noise of one encoder reading; an increment is the
      difference of two readings, variance ``2 sigma^2``.
    * ``gyro_sigma`` (rad/s): read-out noise of one gyro reading.
    * ``wheel_slip`` (rad^2 per rad of wheel rotation): slip of each wheel against the floor,
      variance ``wheel_slip * |d_wheel|``. Measured on the simulated cleaner along the exact
      covering walk of seed-room-a (3 x 1000 steps, noise-free sensors, timestep 10 ms): the
      centre's travel per step from the encoders differs from the true travel by 2.8e-3 m
      rms (1.3e-3 m with 5 ms physics steps: at 10 ms a wheel leaves the floor for a
      physics step more often, and spins there), which this term and the skid terms cover.
    * ``gyro_step`` (rad^2 per rad of turn) and ``gyro_floor`` (rad^2): the error of the
      trapezoidal mean of two 20 Hz gyro samples as the step's mean yaw rate. The yaw rate
      jumps and decays within a step when the command changes, so the two samples miss its
      shape: 5.7e-3 rad rms per step (3.3e-3 rad at 5 ms), far above the 2.5e-4 rad of the
      read-out noise. The variance of the heading change is
      ``gyro_floor + gyro_step * |dtheta|``.
    * ``lateral_slip`` (m^2 per m): sideways slip of the centre, variance
      ``lateral_slip * |ds|`` (measured 3.6e-4 m rms per step; 1.6e-4 m at 5 ms).
    * ``wheel_skid`` (rad^2 per rad^2) and ``gyro_skid`` (rad^2 per rad^2): a skid. At a
      sharp change of command (driving on into a spin) the wheels slip and one leaves the
      floor for a physics step, the encoders count travel the robot does not make (up to
      2 cm in a step) and the gyro's two samples miss half the turn. The encoders' heading
      change ``radius (d_right - d_left) / track`` then disagrees with the gyro's by ``k``;
      ``wheel_skid k^2`` is added to each wheel's variance and ``gyro_skid k^2`` to the
      heading change's (:meth:`covariance` with ``track``). Without them a noise-free EKF
      gates the ranges after such a step and tracks to 4.2 mm instead of 0.5 mm.

    The terms are fitted by maximum likelihood to those errors summed over windows of 1, 2,
    5, 10, 20 and 50 steps (the errors are correlated over a few steps), each window's
    variance the sum of the terms' exposures: ``wheel_slip`` 3.4e-3, 7.6e-3, 1.4e-2, 2.3e-2,
    2.2e-2, 1e-3; ``wheel_skid`` 477, 62, 41, 43, 23, 19; ``gyro_skid`` 5.5, 3.2, 4.2, 0.15,
    0.07, 0.03; ``gyro_step`` about 0 up to 5 steps (the skid term takes it), 7.7e-4,
    1.5e-3, 2.2e-3 at 10, 20, 50; ``lateral_slip`` 4.4e-5, 4.3e-5, 5.9e-5, 3.1e-5, 1.8e-5,
    1.3e-5; ``gyro_floor`` about 0. The defaults are the geometric means over the windows,
    rounded (``wheel_slip`` 7.5e-3 -> 1e-2, ``wheel_skid`` 53 -> 50, ``gyro_skid`` 0.54 ->
    0.5, ``lateral_slip`` 3.0e-5), except ``gyro_step``, the long windows' 1.5e-3, and
    ``gyro_floor``, a token 1e-7 rad^2. The fit is
    :func:`robolab.estimation.odometry_fit.fit_odometry_noise` (``python benchmarks/cleaner.py
    --only odometry-fit``). At 5 ms with cylinder wheels the same fit without the skid
    terms gave the errors and terms used at 5 ms (1.3e-3 m and 3.3e-3 rad rms;
    ``wheel_slip`` 6.5e-3 for 1 step, 1.1e-2 for 5).
    These defaults serve the filters, which a range update corrects every step: the short
    windows matter there. Dead reckoning integrates them for hundreds of steps, over which
    the errors partly cancel (the fitted terms fall with the window), and with these
    defaults it is over-cautious at 10 ms: ANEES 0.95 over 3 runs x 300 steps of
    seed-room-a (3 for a consistent estimator). :meth:`dead_reckoning` gives its terms.
    """

    encoder_sigma: float = field(default_factory=lambda: nominal_geometry().encoder_sigma)
    gyro_sigma: float = field(default_factory=lambda: nominal_geometry().gyro_sigma)
    wheel_slip: float = 1.0e-2
    gyro_step: float = 1.5e-3
    gyro_floor: float = 1.0e-7
    lateral_slip: float = 3.0e-5
    wheel_skid: float = 50.0
    gyro_skid: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "encoder_sigma",
            "gyro_sigma",
            "wheel_slip",
            "gyro_step",
            "gyro_floor",
            "lateral_slip",
            "wheel_skid",
            "gyro_skid",
        ):
            check_number(f"OdometryNoise.{name}", getattr(self, name), 0)

    @classmethod
    def dead_reckoning(cls, **kwargs: float) -> OdometryNoise:
        """The terms for dead reckoning (any of them overridden by ``kwargs``).

        The skid and turn terms are the 50-step window's fit (``wheel_skid`` 19,
        ``gyro_skid`` 0.03, ``gyro_step`` 2.2e-3, ``lateral_slip`` 1.3e-5) scaled by 0.6, the
        scale that makes dead reckoning's ANEES 3 over 8 runs x 300 steps of seed-room-a
        with the seed 100 (measured 3.22 at 0.6, 3.99 at 0.4, 2.41 at 1.0). ``wheel_slip``
        stays at half the filters' 1e-2: on a straight drive the encoders overstate travel
        by 1.3 %, a bias that adds up instead of cancelling (60 steps from rest: NEES 4.9 at
        5e-3, 39.6 at the window's 6e-4). Measured with these terms: ANEES 2.83 over 8 x 300
        steps (seed 100), 2.16 over the test's 3 x 300 (seed 0), and over 4 runs x 1000
        steps 1.60 on seed-room-a and 1.78 on seed-office (over-cautious over the longer
        horizon, where more of the errors cancel).
        """
        terms = {
            "wheel_slip": 5e-3,
            "wheel_skid": 11.0,
            "gyro_skid": 0.02,
            "gyro_step": 1.3e-3,
            "lateral_slip": 8e-6,
        }
        return cls(**{**terms, **kwargs})

    def covariance(
        self,
        d_left: float,
        d_right: float,
        gyro_z: float,
        dt: float,
        radius: float,
        track: float | None = None,
    ) -> np.ndarray:
        """``M = cov(w)`` (4 x 4, diagonal) for ``w = [d_left, d_right, gyro_z, lateral]``.

        With ``track`` (m) the skid terms are added: the squared disagreement ``k^2`` of the
        encoders' heading change ``radius (d_right - d_left) / track`` with the gyro's
        ``gyro_z dt`` (rad^2), ``wheel_skid k^2`` on each wheel and ``gyro_skid k^2`` on the
        heading change."""
        enc = 2.0 * self.encoder_sigma**2
        dtheta = abs(gyro_z) * dt
        ds = radius * 0.5 * abs(d_left + d_right)
        k2 = 0.0
        if track is not None:
            k2 = (radius * (d_right - d_left) / track - gyro_z * dt) ** 2
        gyro_rate_var = (
            self.gyro_sigma**2
            + (self.gyro_floor + self.gyro_step * dtheta + self.gyro_skid * k2) / dt**2
        )
        return np.diag(
            (
                enc + self.wheel_slip * abs(d_left) + self.wheel_skid * k2,
                enc + self.wheel_slip * abs(d_right) + self.wheel_skid * k2,
                gyro_rate_var,
                self.lateral_slip * ds,
            )
        )


def process_noise(
    x: Any,
    d_left: float,
    d_right: float,
    gyro_z: float,
    dt: float,
    radius: float,
    track: float,
    noise: OdometryNoise | None = None,
    use_gyro: bool = True,
) -> np.ndarray:
    """The state process noise ``Q = L M L^T`` of one odometry step (3 x 3)."""
    noise = OdometryNoise() if noise is None else noise
    _, L = odometry_jacobians(x, d_left, d_right, gyro_z, dt, radius, track, use_gyro)
    M = noise.covariance(d_left, d_right, gyro_z, dt, radius, track)
    Q = L @ M @ L.T
    return 0.5 * (Q + Q.T)
