"""Show a policy the estimate instead of the truth: the belief-state (POMDP) view, as wrappers.

A simulator hands a policy the true state; a robot has only its sensors. These Gymnasium
wrappers put an estimator between the two, so that the same learner or controller can be
trained and measured on what a robot could know:

* :class:`CartPoleEstimate` (``robolab/CartPole*``): the observation
  ``[x, theta, x_dot, theta_dot]`` (swing-up: ``[x, cos, sin, x_dot, theta_dot]``) is an
  estimate from the noisy encoders (``cart_position``, ``pole_angle``, the MJCF noise
  sigmas times ``noise_scale``), by ``observe``:

  - ``"kf"``, ``"sskf"``, ``"ekf"``, ``"ukf"``: that filter of :mod:`robolab.estimation.filters`,
    driven by the motor command the env applied and the readings ("kf" and "sskf" are
    linear about upright: for the swing-up use "ekf" or "ukf");
  - ``"raw"`` (the same as ``"fd"``): the raw measurement, the textbook's contrast to the
    estimate. The positions are the encoder readings themselves and the velocities, which
    no sensor measures, the differences of successive readings over dt
    (:class:`robolab.estimation.filters.FiniteDifference`). So both observations have the same four
    entries and units, and a learner with the same bins sees readings or estimates and
    nothing else differs.

* :class:`CleanerPoseEstimate` (``robolab/Cleaner-v0``, continuous): the pose entries
  (x, y, cos and sin of the heading) are the localiser's estimate from wheel encoders, gyro
  and rangefinders (:mod:`robolab.estimation.localization`), by ``pose_source``: ``"true"`` (the
  simulator's pose: the unwrapped env's observation, unchanged), ``"ekf"``, ``"ukf"``,
  ``"pf"`` (the particle filter, :mod:`robolab.estimation.particle`) or ``"dead-reckoning"`` (also
  ``"dr"``). What changes with an estimated pose:

  - body velocities (entries 4-6): the odometry's, as the robot knows them: forward
    ``r (d_left + d_right) / (2 dt)``, leftward 0 (the model has no side slip), yaw rate
    the gyro's (mean of the step's two samples);
  - the rangefinders (7 .. 6+n) stay the env's noisy readings (the localiser reads its own
    draw of the same sensors, seeded by the wrapper);
  - the coverage patch and the cleaned fraction (the last entries) come from the robot's
    *own* coverage map, swept by its footprint at the *estimated* poses: the robot can only
    know it cleaned where it believes it was. The floor itself is cleaned by the true
    footprint: the env's reward, ``info["coverage"]`` and the episode end are the truth's.

* :class:`TilePoseEstimate` (``robolab/CleanerTiles-v0``, or any cleaner with
  ``action_type="tiles"`` in MuJoCo): one env step is a whole tile move of about 25 control
  steps, so the localiser cannot sit outside the step. The wrapper installs a
  :class:`LocalizerPose` in the env (:meth:`robolab.envs.cleaner.CleanerEnv.set_pose_estimator`)
  that runs the localiser every control step on the encoders, gyro and rangefinders
  (:func:`robolab.estimation.odometry.read_sensors`, its own seeded noise); the robot steers its tile
  moves by the estimate, keeps its coverage grid at the believed poses and sees its maps
  drawn there. ``pose_source="true"`` installs nothing (the env's own observation). The
  reward, ``info["coverage"]`` and the episode end stay the truth's. The kinematic twin
  (``dynamics="kinematic"``) has no sensors: with an estimated pose it is refused.

What the localiser is told of the start is ``start``: ``"known"`` (the pose the env's reset
aims for, with the variance of its noise: the Kalman filters' and dead reckoning's default)
or ``"unknown"`` (the particle filter's default: it starts from the uniform belief over the
free floor and every heading and finds the robot itself, global localisation; a Kalman
filter would start from that belief's mean and covariance,
:func:`robolab.estimation.placement.reset_unknown`). With an unknown start the robot marks floor
as cleaned in its own coverage map only while its belief is narrow (position standard
deviation under :data:`SURE_STD`, 10 cm): a spread belief's mean jumps across the room as the
filter settles, and the robot cannot know it cleaned along that jump. Told the start, it
maps at every step, whatever the belief's spread: dead reckoning's belief widens past 10 cm
on a long drive, and a localiser that started where the robot is has no jump to skip.

Both keep the truth in ``info`` (the cart-pole's ``info["state"]``; the cleaner's
``info["pose_true"]`` as ``(x, y, heading)``) and add the estimate and its error:
``info["estimate"]``, ``info["estimate_error"]`` (estimate minus truth, angles wrapped) and
``info["estimate_std"]`` (square roots of P's diagonal); the cleaner also
``info["position_error"]`` (m) and ``info["coverage_believed"]``.

Seeding: ``reset(seed=s)`` reseeds the wrapper's sensor noise from ``s`` (on a stream apart
from the env's own) and resets the estimator to the prior of the env's reset, so a seeded
episode is reproducible; ``seed=`` at construction seeds it before the first seeded reset.
If an estimate fails (:class:`robolab.estimation.estimator.EstimateError`), the episode ends as
truncated with ``info["estimate_failed"]`` saying why.

A run uses these through its ``env_wrapper`` setting, e.g. ``robolab train --env
robolab/CartPole-v0 --algo q-learning env_wrapper=robolab.estimation.observe:KalmanObservation``
(resolved by :func:`robolab.training.wrappers.resolve_wrapper`, so training does not import this).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.checks import check_number
from robolab.envs.cartpole import CartPoleEnv
from robolab.envs.cleaner import CleanerEnv
from robolab.envs.room import CoverageGrid
from robolab.estimation.estimator import EstimateError
from robolab.estimation.filters import make_estimator
from robolab.estimation.localization import make_localizer, scaled_noise, start_pose
from robolab.estimation.models import DEFAULT_SIGMA_FORCE, ENCODERS, CartPoleModels
from robolab.estimation.odometry import CleanerGeometry, odometry_input, read_sensors
from robolab.estimation.placement import reset_unknown
from robolab.geometry import wrap_angle
from robolab.sensors import SensorModel

__all__ = [
    "CARTPOLE_SOURCES",
    "POSE_SOURCES",
    "STARTS",
    "SURE_STD",
    "CartPoleEstimate",
    "CleanerPoseEstimate",
    "DeadReckoningPose",
    "EKFPose",
    "KalmanObservation",
    "LocalizerPose",
    "RawObservation",
    "TilePoseEstimate",
]

CARTPOLE_SOURCES = ("kf", "sskf", "ekf", "ukf", "fd", "raw")
POSE_SOURCES = ("true", "ekf", "ukf", "pf", "dead-reckoning", "dr")
# What a localiser is told of the start; None takes the source's default (unknown for pf).
STARTS = ("known", "unknown")
# A belief with a position standard deviation below this (m) is sure enough to map from.
SURE_STD = 0.1
# Mixed into the reset seed so the wrapper's noise differs from the env's own stream, and
# the localiser's own draws (the particle filter's) from both.
_OBSERVE_STREAM = 0x4F425356  # "OBSV"
_ESTIMATOR_STREAM = 0x45535449  # "ESTI"


def _seed_sequence(seed: int) -> list[int]:
    return [int(seed), _OBSERVE_STREAM]


def _estimator_stream(seed: Any) -> list[int]:
    """The localiser's own stream of ``seed`` (an int or a sequence of ints)."""
    entropy = [int(v) for v in np.atleast_1d(seed)]
    return [*entropy, _ESTIMATOR_STREAM]


def _start_of(pose_source: str, start: str | None) -> str:
    """The start a localiser of ``pose_source`` is told (``start``, or the source's own)."""
    if start is None:
        return "unknown" if pose_source == "pf" else "known"
    if start not in STARTS:
        raise ValueError(f"start must be one of {', '.join(STARTS)} or None, got {start!r}")
    return start


def _reset_localizer(estimator: Any, raw: CleanerEnv, start: str, x0: Any, seed: Any) -> None:
    """Reset ``estimator`` for an episode: seeded if it draws, from ``x0`` with the
    variance of the env's reset noise, or knowing nothing."""
    if seed is not None and hasattr(estimator, "seed"):
        estimator.seed(seed)
    if start == "unknown":
        reset_unknown(estimator, raw)
        return
    s0 = raw.reset_noise_scale
    estimator.reset(np.asarray(x0, dtype=float), np.diag([max(s0, 1e-3) ** 2 / 3.0] * 3))


def _sure(estimator: Any, start: str) -> bool:
    """Whether the belief is narrow enough to map from: always when told the start, else
    while the position's standard deviation is under SURE_STD."""
    if start == "known":
        return True
    P = estimator.P
    return bool(P[0, 0] + P[1, 1] < 2.0 * SURE_STD**2)


class CartPoleEstimate(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The cart-pole observed through a state estimator on its noisy encoders.

    Args:
        env: a cart-pole env (``robolab/CartPole-v0``, ``CartPoleContinuous-v0``,
            ``CartPoleSwingup-v0``).
        observe: ``"kf"`` (default), ``"sskf"``, ``"ekf"``, ``"ukf"``, or ``"raw"`` / ``"fd"``
            (readings and finite-difference velocities); see the module notes.
        noise_scale: factor on the encoders' MJCF noise sigmas (> 0).
        sigma_force: the filters' process noise, a random force (N) on the cart.
        seed: seeds the sensor noise before the first seeded reset.
    """

    def __init__(
        self,
        env: gym.Env,
        observe: str = "kf",
        noise_scale: float = 1.0,
        sigma_force: float = DEFAULT_SIGMA_FORCE,
        seed: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, observe=observe, noise_scale=noise_scale, sigma_force=sigma_force, seed=seed
        )
        gym.Wrapper.__init__(self, env)
        raw = env.unwrapped
        if not isinstance(raw, CartPoleEnv):
            raise ValueError(
                f"CartPoleEstimate wraps a cart-pole env (robolab/CartPole*), not "
                f"{type(raw).__name__}; for the cleaner use CleanerPoseEstimate"
            )
        if observe not in CARTPOLE_SOURCES:
            raise ValueError(
                f"observe must be one of {', '.join(CARTPOLE_SOURCES)}, got {observe!r}"
            )
        noise_scale = check_number("noise_scale", noise_scale, 0.0, low_open=True)
        self.observe = observe
        self.models = CartPoleModels(raw, ENCODERS)
        self.sensors = SensorModel(raw.model, ENCODERS, noise_scale=noise_scale, seed=seed)
        name = "fd" if observe == "raw" else observe
        self.estimator = make_estimator(name, self.models, self.sensors, sigma_force=sigma_force)
        self._raw = raw
        self._swingup = raw.task == "swingup"
        self._last_obs: np.ndarray | None = None

    def _obs_of(self, x: np.ndarray) -> np.ndarray:
        if self._swingup:
            return np.array((x[0], math.cos(x[1]), math.sin(x[1]), x[2], x[3]))
        return x.copy()

    def _observe(self, info: dict[str, Any], z: np.ndarray) -> tuple[np.ndarray, dict]:
        x, P = self.estimator.x, self.estimator.P
        truth = np.asarray(info["state"], dtype=float)
        error = x - truth
        error[1] = wrap_angle(float(error[1]))
        info = dict(info)
        info.update(
            estimate=x,
            estimate_error=error,
            estimate_std=np.sqrt(np.maximum(np.diag(P), 0.0)),
            readings=z,
        )
        self._last_obs = self._obs_of(x)
        return self._last_obs.copy(), info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        _, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self.sensors.seed(_seed_sequence(seed))
        x0, P0 = self.models.initial_belief()
        if self._swingup:
            x0[1] = math.pi  # the swing-up starts hanging
        self.estimator.reset(x0, P0)
        z = self.sensors.read(self._raw.data)
        self.estimator.update(z)
        return self._observe(info, z)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        _, reward, terminated, truncated, info = self.env.step(action)
        if "physics_warning" in info:  # MuJoCo reset its data: keep the last observation
            assert self._last_obs is not None
            return self._last_obs.copy(), reward, terminated, truncated, info
        # the motor command as the env applied it (discrete level or clipped force)
        u = float(self._raw.data.ctrl[self._raw.actuator_id])
        z = self.sensors.read(self._raw.data)
        try:
            self.estimator.step(u, z)
        except EstimateError as err:
            info = dict(info, estimate_failed=str(err))
            assert self._last_obs is not None
            return self._last_obs.copy(), reward, terminated, True, info
        obs, info = self._observe(info, z)
        return obs, reward, terminated, truncated, info


class KalmanObservation(CartPoleEstimate):
    """:class:`CartPoleEstimate` with ``observe="kf"`` (a name for ``env_wrapper``)."""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        kwargs.setdefault("observe", "kf")
        super().__init__(env, **kwargs)


class RawObservation(CartPoleEstimate):
    """:class:`CartPoleEstimate` with ``observe="raw"``: readings and their differences."""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        kwargs.setdefault("observe", "raw")
        super().__init__(env, **kwargs)


class CleanerPoseEstimate(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The continuous cleaner whose policy sees its localiser's pose, not the simulator's.

    Args:
        env: ``robolab/Cleaner-v0`` (continuous wheel speeds: the localiser steps once per
            control step).
        pose_source: ``"true"``, ``"ekf"`` (default), ``"ukf"``, ``"pf"``,
            ``"dead-reckoning"`` / ``"dr"``.
        noise_scale: factor on the MJCF noise of the encoders, gyro and rangefinders the
            localiser reads (> 0); its noise model is scaled the same way.
        seed: seeds the sensor noise before the first seeded reset.
        start: ``"known"`` or ``"unknown"`` (see the module notes); None (default): unknown
            for ``"pf"``, known for the others.
    """

    def __init__(
        self,
        env: gym.Env,
        pose_source: str = "ekf",
        noise_scale: float = 1.0,
        seed: int | None = None,
        start: str | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, pose_source=pose_source, noise_scale=noise_scale, seed=seed, start=start
        )
        gym.Wrapper.__init__(self, env)
        raw = env.unwrapped
        if not isinstance(raw, CleanerEnv) or raw.action_type != "continuous":
            raise ValueError(
                "CleanerPoseEstimate wraps the continuous cleaner (robolab/Cleaner-v0): its "
                "localiser steps once per control step, not per macro-action"
            )
        if pose_source not in POSE_SOURCES:
            raise ValueError(
                f"pose_source must be one of {', '.join(POSE_SOURCES)}, got {pose_source!r}"
            )
        self.noise_scale = check_number("noise_scale", noise_scale, 0.0, low_open=True)
        self.pose_source = pose_source
        self.start = _start_of(pose_source, start)
        self._raw = raw
        self._rng = np.random.default_rng(seed)
        self._estimator_seed: Any = None if seed is None else _estimator_stream(seed)
        self._geometry = CleanerGeometry.from_env(raw)
        self.estimator = (
            None if pose_source == "true" else _scaled_localizer(pose_source, raw, self.noise_scale)
        )
        n = len(raw.range_sensor_names)
        self._range_slice = slice(7, 7 + n)
        space = env.observation_space
        p2 = int(space.shape[0]) - 8 - n if isinstance(space, gym.spaces.Box) else -1
        if len(space.shape or ()) != 1 or p2 < 1 or math.isqrt(p2) ** 2 != p2:
            raise ValueError(
                f"CleanerPoseEstimate needs the cleaner's own Box observation (8 + rangefinders "
                f"+ patch cells), not {space}: put it inside any wrapper that changes it"
            )
        self._patch = math.isqrt(p2)
        self._believed = CoverageGrid(raw.frame, raw.coverage.k, raw.coverage.radius)
        self._reading: dict[str, Any] | None = None
        self._pose: np.ndarray | None = None
        self._last_obs: np.ndarray | None = None

    def _true_pose(self) -> np.ndarray:
        return np.array((*self._raw.robot_position(), self._raw.robot_heading()))

    def _observe(
        self, obs: np.ndarray, info: dict[str, Any], odo: dict[str, float] | None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        truth = self._true_pose()
        info = dict(info, pose_true=truth)
        if self.estimator is None:
            self._last_obs = obs
            return obs, info
        x, P = self.estimator.x, self.estimator.P
        obs = obs.copy()
        obs[0:4] = (x[0], x[1], math.cos(x[2]), math.sin(x[2]))
        if odo is None:
            obs[4:7] = 0.0  # at rest after the reset
        else:
            g = self._geometry
            v = g.wheel_radius * (odo["d_left"] + odo["d_right"]) / (2.0 * g.dt)
            obs[4:7] = (v, 0.0, odo["gyro_z"])
        start = self._range_slice.stop
        obs[start : start + self._patch**2] = self._believed.patch(
            x[0], x[1], x[2], self._patch
        ).ravel()
        obs[-1] = self._believed.fraction
        error = x - truth
        error[2] = wrap_angle(float(error[2]))
        info.update(
            estimate=x,
            estimate_error=error,
            estimate_std=np.sqrt(np.maximum(np.diag(P), 0.0)),
            position_error=float(math.hypot(error[0], error[1])),
            coverage_believed=self._believed.fraction,
        )
        self._last_obs = obs
        return obs.copy(), info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng(_seed_sequence(seed))
            self._estimator_seed = _estimator_stream(seed)
        # read in every mode, so the env's trajectory and the noise streams do not depend on it
        self._reading = read_sensors(self._raw, self._rng, self.noise_scale)
        self._believed.reset()
        if self.estimator is not None:
            x0 = start_pose(self._raw)
            _reset_localizer(self.estimator, self._raw, self.start, x0, self._estimator_seed)
            self._estimator_seed = None  # reseeded by the next seeded reset only
            if _sure(self.estimator, self.start):
                x = self.estimator.x
                self._believed.sweep(x[0], x[1], x[0], x[1])
        return self._observe(obs, info, None)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "physics_warning" in info:
            assert self._last_obs is not None
            return self._last_obs.copy(), reward, terminated, truncated, info
        new = read_sensors(self._raw, self._rng, self.noise_scale)
        assert self._reading is not None, "step before reset"
        odo = odometry_input(self._reading, new)
        self._reading = new
        if self.estimator is not None:
            before = self.estimator.x
            try:
                self.estimator.step(odo, new["ranges"].copy())
            except EstimateError as err:
                info = dict(info, estimate_failed=str(err), pose_true=self._true_pose())
                assert self._last_obs is not None
                return self._last_obs.copy(), reward, terminated, True, info
            after = self.estimator.x
            if _sure(self.estimator, self.start):
                self._believed.sweep(before[0], before[1], after[0], after[1])
        obs, info = self._observe(obs, info, odo)
        return obs, reward, terminated, truncated, info


class EKFPose(CleanerPoseEstimate):
    """:class:`CleanerPoseEstimate` with ``pose_source="ekf"`` (a name for ``env_wrapper``)."""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        kwargs.setdefault("pose_source", "ekf")
        super().__init__(env, **kwargs)


class DeadReckoningPose(CleanerPoseEstimate):
    """:class:`CleanerPoseEstimate` with ``pose_source="dead-reckoning"``."""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        kwargs.setdefault("pose_source", "dead-reckoning")
        super().__init__(env, **kwargs)


# -- tile moves: the localiser inside the env's control loop ---------------------------------
def _scaled_localizer(pose_source: str, raw: CleanerEnv, noise_scale: float) -> Any:
    """The localiser of ``pose_source`` for ``raw``'s robot and room, its noise model scaled
    as the sensors it reads (as :func:`robolab.estimation.localization.run_localization` sets it)."""
    name = "dr" if pose_source in ("dead-reckoning", "dr") else pose_source
    return make_localizer(
        name, raw, **scaled_noise(name, CleanerGeometry.from_env(raw), noise_scale)
    )


class LocalizerPose:
    """A :class:`robolab.envs.cleaner.PoseEstimator`: robolab's localiser run by the robot.

    ``reset(env, start)`` reads the sensors and resets the localiser to ``start`` (the pose
    the env's reset aims for) with the variance of the reset's uniform noise, ``s^2 / 3`` on
    all three (as :class:`CleanerPoseEstimate`), or, with ``start="unknown"``, to knowing
    nothing (:func:`robolab.estimation.placement.reset_unknown`); ``update(env)`` reads the sensors
    after a control step and steps the localiser with the odometry input and the ranges.
    ``sure`` says whether the belief is narrow enough to map from (the env sweeps the
    robot's own coverage map only then). The localiser is built for the env's room and
    rebuilt when the room changes (random rooms). If a step fails
    (:class:`robolab.estimation.estimator.EstimateError`) the belief stays where it was and
    ``failed`` says why (the wrapper ends the episode).

    Args:
        pose_source: ``"ekf"``, ``"ukf"``, ``"pf"``, ``"dead-reckoning"`` / ``"dr"``.
        noise_scale: factor on the MJCF noise of the sensors the localiser reads (> 0).
        seed: seeds the sensor noise and the localiser's own draws (:meth:`seed` reseeds
            them).
        start: ``"known"``, ``"unknown"`` or None (unknown for ``"pf"``, else known).
    """

    def __init__(
        self,
        pose_source: str = "ekf",
        noise_scale: float = 1.0,
        seed: Any = None,
        start: str | None = None,
    ):
        if pose_source not in POSE_SOURCES or pose_source == "true":
            sources = [s for s in POSE_SOURCES if s != "true"]
            raise ValueError(
                f"pose_source must be one of {', '.join(sources)}, got {pose_source!r}"
            )
        self.pose_source = pose_source
        self.start = _start_of(pose_source, start)
        self.noise_scale = check_number("noise_scale", noise_scale, 0.0, low_open=True)
        self._rng = np.random.default_rng(seed)
        self._estimator_seed: Any = None if seed is None else _estimator_stream(seed)
        self.estimator: Any = None
        self._layout: Any = None  # the room the localiser was built for
        self._reading: dict[str, Any] | None = None
        self.failed: str | None = None

    def seed(self, seed: Any) -> None:
        self._rng = np.random.default_rng(seed)
        self._estimator_seed = _estimator_stream(seed)

    @property
    def sure(self) -> bool:
        """Whether the belief is narrow enough to map from (:data:`SURE_STD`)."""
        return _sure(self.estimator, self.start)

    def bind(self, raw: CleanerEnv) -> None:
        """Build the localiser for ``raw``'s robot and room (``reset`` does it when the
        room changed)."""
        self.estimator = _scaled_localizer(self.pose_source, raw, self.noise_scale)
        self._layout = raw.layout

    @property
    def pose(self) -> tuple[float, float, float]:
        x = self.estimator.x
        return float(x[0]), float(x[1]), float(x[2])

    def reset(
        self, env: CleanerEnv, start: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        if self.estimator is None or (
            env.layout is not self._layout and env.layout != self._layout
        ):
            self.bind(env)
        self._reading = read_sensors(env, self._rng, self.noise_scale)
        _reset_localizer(self.estimator, env, self.start, start, self._estimator_seed)
        self._estimator_seed = None  # reseeded by the next seed() only
        self.failed = None
        return self.pose

    def update(self, env: CleanerEnv) -> tuple[float, float, float]:
        new = read_sensors(env, self._rng, self.noise_scale)
        assert self._reading is not None, "update before reset"
        odo = odometry_input(self._reading, new)
        self._reading = new
        if self.failed is None:
            try:
                self.estimator.step(odo, new["ranges"].copy())
            except EstimateError as err:
                self.failed = str(err)
        return self.pose


class TilePoseEstimate(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The tile cleaner (``robolab/CleanerTiles-v0``) acting on its localiser's pose.

    Installs a :class:`LocalizerPose` in the unwrapped env (none for ``pose_source="true"``)
    and passes the env's steps through: the observation is the env's own, computed at the
    believed pose. ``info`` has ``pose_true``, ``pose_believed``, ``position_error`` and
    ``heading_error`` under every source (0 error for ``"true"``), and with an estimate also
    ``coverage_believed`` and ``estimate_std`` (square roots of P's diagonal).
    ``reset(seed=s)`` reseeds the localiser's sensor noise from ``s`` on a stream apart from
    the env's own. A failed estimate ends the episode as truncated with
    ``info["estimate_failed"]``.

    Args:
        env: a cleaner with ``action_type="tiles"`` and MuJoCo dynamics (wrapped or not).
        pose_source: ``"true"``, ``"ekf"`` (default), ``"ukf"``, ``"pf"``,
            ``"dead-reckoning"`` / ``"dr"``.
        noise_scale: factor on the MJCF noise of the encoders, gyro and rangefinders the
            localiser reads (> 0); its noise model is scaled the same way.
        seed: seeds the sensor noise before the first seeded reset.
        start: ``"known"`` or ``"unknown"`` (see the module notes); None (default): unknown
            for ``"pf"``, known for the others.
    """

    def __init__(
        self,
        env: gym.Env,
        pose_source: str = "ekf",
        noise_scale: float = 1.0,
        seed: int | None = None,
        start: str | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, pose_source=pose_source, noise_scale=noise_scale, seed=seed, start=start
        )
        gym.Wrapper.__init__(self, env)
        raw = env.unwrapped
        if not isinstance(raw, CleanerEnv) or raw.action_type != "tiles":
            raise ValueError(
                "TilePoseEstimate wraps the tile cleaner (robolab/CleanerTiles-v0, "
                "action_type='tiles'); for the continuous cleaner use CleanerPoseEstimate"
            )
        if pose_source not in POSE_SOURCES:
            raise ValueError(
                f"pose_source must be one of {', '.join(POSE_SOURCES)}, got {pose_source!r}"
            )
        self.pose_source = pose_source
        self._raw = raw
        self.localizer = (
            None
            if pose_source == "true"
            else LocalizerPose(pose_source, noise_scale, seed, start=start)
        )
        raw.set_pose_estimator(self.localizer)  # the kinematic twin refuses an estimator
        if self.localizer is not None:
            self.localizer.bind(raw)

    @property
    def estimator(self) -> Any:
        """The localiser (:mod:`robolab.estimation.localization`), or None for the true pose."""
        return None if self.localizer is None else self.localizer.estimator

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        if self.localizer is None:
            raw = self._raw
            pose = (*raw.robot_position(), raw.robot_heading())
            info.update(pose_true=pose, pose_believed=pose, position_error=0.0, heading_error=0.0)
        else:
            P = self.localizer.estimator.P
            info["estimate_std"] = np.sqrt(np.maximum(np.diag(P), 0.0))
            if self.localizer.failed is not None:
                info["estimate_failed"] = self.localizer.failed
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None and self.localizer is not None:
            self.localizer.seed(_seed_sequence(seed))
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._add_info(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = self._add_info(info)
        if "estimate_failed" in info:
            truncated = True
        return obs, reward, terminated, truncated, info
