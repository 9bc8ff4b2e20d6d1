"""The cleaner's particle filter: Monte Carlo localisation that can start from nothing.

State ``x = [px, py, heading]`` in the map frame of :mod:`robolab.envs.room`, as for the
other localisers (:mod:`robolab.estimation.localization`). :class:`ParticleLocalization` represents
the belief by N weighted poses (particles), so it can hold what a Gaussian cannot: the
uniform belief of a robot switched on somewhere in the room, and the several modes of a
robot in a room that looks the same from two places. The algorithm is augmented MCL with
KLD-sampling (Thrun, Burgard and Fox, Probabilistic Robotics, tables 8.3 and 8.4), every
step vectorised over the particles:

* **predict** (``u``: the odometry input of :func:`robolab.estimation.odometry.odometry_input`):
  each particle moves by the odometry with its own draw of the input noise
  ``w ~ N(0, M)``, ``M`` the fitted :class:`~robolab.estimation.odometry.OdometryNoise` covariance
  of the step (encoder and gyro read-out, wheel slip, skid and sideways slip: the terms the
  EKF linearises into ``Q = L M L^T``) times ``motion_scale^2``. The map is part of the
  motion model: a particle the odometry drives nearer than ``clearance`` to a wall stops
  against it, as the bumper stops the robot while its wheels slip and the encoders count
  on; one whose centre lies inside a box is dropped (weight 0). A push tile makes the robot
  slide, beyond what its odometry sees (:class:`PushSlide`): each particle carries a slide
  velocity that grows along the tile's push while the particle is on the tile and then
  brakes to a stop, so that a room with push tiles does not throw the filter off each time
  the robot crosses one (the robot that drives along a push stays on the tile longer and
  slides ten centimetres a step by the time it leaves). Each particle keeps its slide
  velocity through resampling.
* **update** (``z``: the rangefinder readings; NaN or negative entries are dropped): each
  ray's reading is scored by its end point in the room's likelihood field
  (:class:`robolab.estimation.likelihood_field.LikelihoodField`, ``likelihood="field"``, the
  default) or by its difference from the ray-cast expected range
  (:class:`robolab.estimation.rangefinder.RangeModel`, ``likelihood="raycast"``), with the
  textbook's mixture ``(1 - mix) N(r; 0, sigma^2) + mix / z_max`` (a reading no pose
  explains, a person's leg or a tilted ray hitting the floor, costs a bounded amount).
  When the particles are too sparse for that likelihood (the effective sample size after
  the update would fall below ``temper_below`` N, as it does while the belief is spread
  over the room) ``sigma`` is widened, by bisection, to the least value that keeps it there:
  an annealed likelihood (Deutscher et al. 2000), which discards part of a reading's
  information rather than let a few lucky particles take all the weight. The annealed
  sigma falls by at most ``anneal_rate`` a step, so a belief spread over the room narrows
  over some twenty steps (a second of driving, while the robot sees more) instead of one,
  and after an annealed update the copies that resampling makes are spread apart
  (roughening, by a share of the annealed excess), so that they can explore around the
  particles that survived. A tracking filter updates with the true sigma.
* **estimate**: ``x`` is the weighted mean (the heading a circular mean) of the posterior's
  heaviest mode after the update (:func:`mode_moments`: the whole set's when it is one
  mode), ``P`` the weighted second moment of every particle about ``x`` with the heading
  residuals wrapped.
* **resample** when the effective sample size falls below ``resample_below`` N, or when
  random particles are due: systematic (low-variance) resampling
  (:func:`robolab.estimation.resampling.systematic_resample`). The number of particles is chosen
  by KLD-sampling (:func:`robolab.estimation.resampling.kld_count`, bins of ``kld_bins``) between
  ``min_particles`` and ``max_particles``, or fixed with ``particles=N``. KLD is the
  default because the two regimes of this filter want counts fifty times apart: a belief
  spread over seed-office's floor needs tens of thousands of particles, a robot that knows
  where it is a few hundred, and a fixed count pays the first all the time. While the
  posterior is spread (its position standard deviation above ``spread_radius`` or its
  heading's above ``spread_heading``: several modes, in rooms that look alike) at least
  ``spread_particles`` are kept. KLD-sampling counts the histogram bins the particles
  occupy, and two tight modes a room apart occupy few; but each mode's share of the weight
  wanders by the Monte Carlo error of its particles' likelihoods, every step, while the
  readings cannot tell the modes apart, and with a few hundred particles the right mode
  dies out within seconds. Measured on seed-office (random bounce from a random pose; two
  of 50 runs): with 500 particles the mode in the room that is seed-office's other right
  room turned by 180 degrees lost its last particle after 5 to 7 s of equal likelihoods,
  before a ray through a door told them apart (8.65 s); with 5,000 both runs localised (4.7
  and 8.65 s; 4.7 and 7.2 s with the estimate of the heaviest mode).
* **augmented MCL**: ``w_slow`` and ``w_fast`` follow the average likelihood of the
  readings (per reading, so the number of rays does not matter) with the rates
  ``alpha_slow`` and ``alpha_fast``; when the short-term average falls below half the
  long-term one (the readings stop fitting the belief: the robot was picked up and put down
  elsewhere), each resampled particle is replaced, with probability
  ``1 - w_fast / (w_slow / 2)``, by one drawn uniformly from the free floor, so a kidnapped
  robot is found again. (Thrun's ``1 - w_fast / w_slow`` injects a few random particles
  whenever the short-term average dips below the long-term one, which it does about every
  other step of a robot that knows where it is; with KLD-sampling each such dip would
  raise the count to its maximum. Measured on seed-room-a: ``w_fast / w_slow`` stayed
  above 0.88 over 10 runs x 400 steps of the exact walk, and fell below 0.5 nine to
  thirteen steps after a kidnapping, 3 runs of random bounce.) From the uniform belief the
  averages start with the first update that needs no annealing, so that the low likelihood
  of the readings under a belief spread over the room does not hold the random particles
  back for the next thousand steps (``1 / alpha_slow``), after the robot is found and lost
  again.

:meth:`ParticleLocalization.reset` starts from a Gaussian prior ``(x0, P0)`` like the other
localisers; :meth:`ParticleLocalization.reset_global` from the uniform belief over the free
floor (every heading): global localisation. ``particles`` and ``weights`` give the particle
set. The seeded ``numpy.random.Generator`` (``seed=``, :meth:`~ParticleLocalization.seed`)
makes a run reproducible. ``nis`` stays None (the filter has no Gaussian innovation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from robolab.checks import check_number
from robolab.envs.cleaner import ROBOT_RADIUS
from robolab.envs.room import RoomFrame
from robolab.estimation.estimator import EstimateError, Estimator
from robolab.estimation.likelihood_field import LikelihoodField
from robolab.estimation.odometry import (
    STATE_NAMES,
    CleanerGeometry,
    OdometryNoise,
    as_cleaner,
    check_odometry,
    odometry_steps,
    robot_settings,
)
from robolab.estimation.rangefinder import RangeModel, check_ranges
from robolab.estimation.resampling import (
    effective_sample_size,
    kld_count,
    normalise,
    systematic_resample,
)
from robolab.geometry import wrap_angle
from robolab.layouts import PUSH, Layout

__all__ = [
    "LIKELIHOODS",
    "DEFAULT_PUSH",
    "PUSH_FORCE",
    "ParticleLocalization",
    "PushSlide",
    "mode_moments",
    "particle_moments",
]

LIKELIHOODS = ("field", "raycast")
# The push force (N) of the env's default, at which PushSlide's defaults were measured.
PUSH_FORCE = 30.0
# The slide's gain on a push tile at PUSH_FORCE and its braking off the tiles (m/s^2, see
# PushSlide): the braking is the wheels' grip; a push tile's force, per newton, accelerates
# the robot by PUSH_GAIN (m/s^2), less that grip while it is on the tile.
PUSH_ACCEL = 3.7
PUSH_BRAKE = 4.0
PUSH_GAIN = (PUSH_ACCEL + PUSH_BRAKE) / PUSH_FORCE
# Poses cast per block by the ray-cast likelihood (bounds its (poses, rays, boxes) arrays).
_CAST_BLOCK = 512
# Bisection steps of the annealed sigma (a factor of 1.02 at the end between sigma and 1 m).
_SIGMA_STEPS = 9
# The widest annealed sigma (m): wider than any room's features.
_SIGMA_MAX = 0.5
# Added to P's diagonal so that a set of coincident particles still has an invertible P.
_P_FLOOR = 1e-12
# The size of a mode of the belief (mode_moments): half a tile, about 30 degrees.
MODE_RADIUS = 0.5
MODE_HEADING = 0.5


@dataclass(frozen=True)
class PushSlide:
    """How a push tile moves the robot beyond what its odometry sees: the robot slides.

    The slide velocity ``v`` (m/s, world frame) gains ``accel * dt`` along the tile's push in
    each control step that starts with the robot's centre over a push tile (the simulator
    pushes by that tile, with a constant force the wheels' grip partly resists), and off the
    tiles its speed falls by ``brake * dt`` a step until it is 0. The robot moves by the mean
    of ``v`` over a step on the tile, by the new ``v`` in a step off it. Each step's gain or
    loss is drawn with the relative standard deviation ``spread`` (the robot's speed and
    heading as it comes on change it), and while the robot slides (on a tile, or ``v`` not
    0) each step also moves it by ``jitter`` (m, standard deviation in x and in y) and turns
    it by ``turn`` (rad, standard deviation): the gyro's two samples a step miss more of
    the turn of a robot that slides.

    The defaults are measured on seed-room-wind at the env's 30 N (random bounce, 20 seeds x
    60 s, noise-free sensors, the displacement beyond the odometry along the push): in the
    k-th step on a tile 5.7, 14.9, 24.5, 32.7, 42.7 mm for k = 1 to 5 (sd 1.4 to 5 mm;
    driving along the push, 7.1 to 46 mm with sd up to 10 mm, and 83 mm at k = 8), a
    velocity gaining 9.3 mm a step each step (3.7 m/s^2); after leaving a tile from the k-th
    step, 36.7, 26.7, 15.8, 6.3, 0.7 mm (k = 5) and 29.3, 17.1, 8.9, 2.2 mm (k = 4): it loses
    10 mm a step each step (4.0 m/s^2) until it stops; across the push 2 to 6 mm. The
    heading's error after the odometry: 0.72 degrees rms a step on a tile, 0.76 in the five
    steps after, 1.15 in steps that slid more than 4 cm (0.31 elsewhere; the odometry noise
    model's, for a robot driving straight, 0.02).
    :meth:`for_force` scales the push with the force: at 60 N the gain measured 29 to 36 mm
    a step each step (the rule: 29), at 15 N the robot crept by 2 to 6 mm a step and did not
    build up speed (the rule: no gain).
    """

    accel: float = PUSH_ACCEL
    brake: float = PUSH_BRAKE
    spread: float = 0.5
    jitter: float = 0.003
    turn: float = 0.02

    def __post_init__(self) -> None:
        for name in ("accel", "brake", "spread", "jitter", "turn"):
            check_number(f"PushSlide.{name}", getattr(self, name), 0)

    @classmethod
    def for_force(cls, force: float) -> PushSlide | None:
        """The slide of a push tile of ``force`` N: ``accel`` the force's push less the
        wheels' grip (0 below about 15 N), None without a force."""
        force = check_number("push force (N)", force, 0)
        if force == 0.0:
            return None
        return cls(accel=max(PUSH_GAIN * force - PUSH_BRAKE, 0.0))


DEFAULT_PUSH = PushSlide()


def _push_grid(layout: Layout) -> np.ndarray | None:
    """(rows, columns, 2): each tile's push as a world unit vector (0 off the push tiles),
    None for a room without push tiles."""
    if not layout.has_push_tiles:
        return None
    grid = np.zeros((layout.height, layout.width, 2))
    for r, row in enumerate(layout.rows):
        for c, ch in enumerate(row):
            if ch in PUSH:
                grid[r, c] = RoomFrame.world_direction(PUSH[ch])
    return grid


def particle_moments(particles: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, P)`` of weighted poses (N, 3): the weighted mean with a circular mean of the
    heading, and the weighted covariance with the heading residuals wrapped about it."""
    w = weights
    x = np.empty(3)
    x[:2] = w @ particles[:, :2]
    x[2] = math.atan2(float(w @ np.sin(particles[:, 2])), float(w @ np.cos(particles[:, 2])))
    e = particles - x
    e[:, 2] = wrap_angle(e[:, 2])
    P = (e * w[:, None]).T @ e
    P = 0.5 * (P + P.T) + _P_FLOOR * np.eye(3)
    return x, P


def _second_moment(particles: np.ndarray, weights: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The weighted second moment of the poses about ``x`` (heading residuals wrapped)."""
    e = particles - x
    e[:, 2] = wrap_angle(e[:, 2])
    P = (e * weights[:, None]).T @ e
    return 0.5 * (P + P.T) + _P_FLOOR * np.eye(3)


def mode_moments(
    particles: np.ndarray,
    weights: np.ndarray,
    radius: float = MODE_RADIUS,
    heading: float = MODE_HEADING,
) -> tuple[np.ndarray, np.ndarray]:
    """``(x, P)`` of weighted poses (N, 3) that may hold several modes: ``x`` the mean of the
    heaviest one, ``P`` the second moment of every pose about ``x``.

    As ROS's amcl reports the mean of its heaviest particle cluster: the weighted mean of a
    belief with two modes lies between them, where the robot is not. The poses are binned
    in cells of ``radius`` x ``radius`` x ``heading`` (m, m, rad); the heaviest cell's
    weighted mean seeds the mode, and ``x`` is the weighted mean (the heading a circular
    mean) of the poses within ``radius`` in x and y and ``heading`` of the seed, taken
    twice (a mean shift). ``P`` about ``x`` is the covariance of the error ``truth - x``
    under the belief (the covariance plus the offset of the mode from the mean). A belief
    whose poses all lie within a quarter of those sizes of their mean is one mode: its
    :func:`particle_moments`.
    """
    x, P = particle_moments(particles, weights)
    if P[0, 0] + P[1, 1] < (radius / 4) ** 2 and P[2, 2] < (heading / 4) ** 2:
        return x, P
    cell = np.floor(particles[:, :2] / radius).astype(np.intp)
    cell -= cell.min(axis=0)
    turn = np.floor(wrap_angle(particles[:, 2]) / heading).astype(np.intp)
    turn -= turn.min()
    sides = cell.max(axis=0) + 1
    which = (cell[:, 0] * sides[1] + cell[:, 1]) * (int(turn.max()) + 1) + turn
    heaviest = which == int(np.argmax(np.bincount(which, weights=weights)))
    x = particle_moments(particles[heaviest], _normalised(weights[heaviest]))[0]
    for _ in range(2):
        near = (np.abs(particles[:, :2] - x[:2]) < radius).all(axis=1) & (
            np.abs(wrap_angle(particles[:, 2] - x[2])) < heading
        )
        x = particle_moments(particles[near], _normalised(weights[near]))[0]
    return x, _second_moment(particles, weights, x)


def _normalised(w: np.ndarray) -> np.ndarray:
    """``w`` scaled to sum to 1 (uniform if it sums to 0)."""
    total = float(w.sum())
    return w / total if total > 0.0 else np.full(len(w), 1.0 / len(w))


class ParticleLocalization(Estimator):
    """Augmented Monte Carlo localisation with KLD-sampling (see the module notes).

    Args:
        range_model: the room and the rangefinder rays (:meth:`for_env` takes the env's).
        dt, wheel_radius, track, range_sigma, noise, use_gyro: the robot, as for the other
            localisers (defaults: the cleaner's MJCF and the fitted odometry noise).
        likelihood: ``"field"`` (the likelihood field, default) or ``"raycast"``.
        particles: a fixed number of particles; None (default) for KLD-sampling between
            ``min_particles`` and ``max_particles``.
        kld_epsilon, kld_delta, kld_bins: KLD-sampling's bound, its confidence and the bin
            sizes (m, m, rad).
        spread_particles, spread_radius, spread_heading: with KLD-sampling, at least
            ``spread_particles`` (at most ``max_particles``) while the posterior's position
            standard deviation exceeds ``spread_radius`` (m) or its heading's
            ``spread_heading`` (rad).
        resample_below: resample when the effective sample size falls below this share of N.
        temper_below: anneal the likelihood so that the effective sample size after an
            update stays at least this share of N.
        mix: the weight of the uniform part of each reading's likelihood.
        motion_scale: factor on the odometry noise's standard deviations.
        alpha_slow, alpha_fast: augmented MCL's averaging rates (``0 <= slow < fast``);
            ``alpha_fast = 0`` injects no random particles.
        inject_below: random particles come in once ``w_fast`` falls below this share of
            ``w_slow``, with probability ``1 - w_fast / (inject_below w_slow)``.
        anneal_rate: the annealed sigma falls by at most this factor a step.
        roughening: after resampling from an annealed update, copies are spread by this
            share of the annealed excess ``sqrt(sigma_eff^2 - range_sigma^2)``.
        clearance: the least distance (m) from the robot's centre to any box.
        push: the slide a push tile gives the robot (:class:`PushSlide`); None: no push
            model. :meth:`for_env` takes it from the env's push force.
        resolution: the likelihood field's grid step (m).
        seed: seeds the filter's generator.

    Counters beside the interface's: ``resamples``, ``injected`` (random particles put in),
    ``infeasible`` (particles dropped for entering a wall), ``rescued`` (steps where every
    particle entered a wall and the map was not applied), and ``dropped`` (NaN or negative
    readings, also in ``skipped``). ``sigma_eff`` is the last update's likelihood sigma,
    ``ess`` its effective sample size.
    """

    name = "pf"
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
        use_gyro: bool = True,
        likelihood: str = "field",
        particles: int | None = None,
        min_particles: int = 500,
        max_particles: int = 50_000,
        kld_epsilon: float = 0.01,
        kld_delta: float = 0.01,
        kld_bins: tuple[float, float, float] = (0.1, 0.1, math.radians(10.0)),
        spread_particles: int = 5_000,
        spread_radius: float = 0.2,
        spread_heading: float = 0.2,
        resample_below: float = 0.5,
        temper_below: float = 0.05,
        mix: float = 0.05,
        motion_scale: float = 1.0,
        anneal_rate: float = 0.9,
        roughening: float = 0.5,
        alpha_slow: float = 0.001,
        alpha_fast: float = 0.1,
        inject_below: float = 0.5,
        clearance: float = ROBOT_RADIUS,
        push: PushSlide | None = DEFAULT_PUSH,
        resolution: float = 0.01,
        seed: Any = None,
    ) -> None:
        super().__init__(3)
        if range_model is None:
            raise ValueError("ParticleLocalization needs a RangeModel (the room and its rays)")
        if likelihood not in LIKELIHOODS:
            raise ValueError(
                f"likelihood must be one of {', '.join(LIKELIHOODS)}, got {likelihood!r}"
            )
        self.dt, self.wheel_radius, self.track, self.range_sigma = robot_settings(
            dt, wheel_radius, track, range_sigma
        )
        self.noise = self.default_noise() if noise is None else noise
        self.use_gyro = bool(use_gyro)
        self.range_model = range_model
        self.n_rays = range_model.n_rays
        self.likelihood = likelihood
        if particles is not None:
            particles = check_number("particles", particles, 1, integer=True)
        self.fixed_particles = particles
        self.min_particles = check_number("min_particles", min_particles, 1, integer=True)
        self.max_particles = check_number(
            "max_particles", max_particles, self.min_particles, integer=True
        )
        self.kld_epsilon = check_number("kld_epsilon", kld_epsilon, 0, low_open=True)
        self.kld_delta = check_number("kld_delta", kld_delta, 0, 1, low_open=True, high_open=True)
        bins = tuple(float(b) for b in kld_bins)
        if len(bins) != 3 or not all(b > 0 and math.isfinite(b) for b in bins):
            raise ValueError(f"kld_bins must be three sizes > 0 (m, m, rad), got {kld_bins!r}")
        self.kld_bins = bins
        self.spread_particles = check_number("spread_particles", spread_particles, 1, integer=True)
        self.spread_radius = check_number("spread_radius (m)", spread_radius, 0)
        self.spread_heading = check_number("spread_heading (rad)", spread_heading, 0)
        self.resample_below = check_number("resample_below", resample_below, 0, 1)
        self.temper_below = check_number("temper_below", temper_below, 0, 1, high_open=True)
        self.mix = check_number("mix", mix, 0, 1, high_open=True)
        self.motion_scale = check_number("motion_scale", motion_scale, 0)
        self.anneal_rate = check_number("anneal_rate", anneal_rate, 0, 1)
        self.roughening = check_number("roughening", roughening, 0)
        self.alpha_slow = check_number("alpha_slow", alpha_slow, 0, 1)
        self.alpha_fast = check_number("alpha_fast", alpha_fast, 0, 1)
        if self.alpha_fast and self.alpha_fast <= self.alpha_slow:
            raise ValueError(
                f"alpha_fast must exceed alpha_slow (or be 0: no random particles), got "
                f"{alpha_fast} <= {alpha_slow}"
            )
        self.inject_below = check_number("inject_below", inject_below, 0, 1, low_open=True)
        self.clearance = check_number("clearance", clearance, 0)
        if push is not None and not isinstance(push, PushSlide):
            raise ValueError(f"push must be a PushSlide or None, got {push!r}")
        self.push = push
        self._push = _push_grid(range_model.layout)
        self.field = LikelihoodField(
            range_model.layout, range_model.tile_size, resolution, min_height=0.0
        )
        width = range_model.layout.width * range_model.tile_size
        height = range_model.layout.height * range_model.tile_size
        self.z_max = math.hypot(width, height)  # the longest reading in the room
        self.rng = np.random.default_rng(seed)
        self._particles = np.zeros((1, 3))
        self._w = np.ones(1)
        self._posterior = (self._particles, self._w)
        self._slide = np.zeros((1, 2))
        self._w_slow: float | None = None
        self._w_fast: float | None = None
        self._settled = True
        self.sigma_eff = self.range_sigma
        self.ess = 1.0
        self._reach = 1.0

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> ParticleLocalization:
        """A filter with the env's geometry, control step, rangefinder model and push force
        (:meth:`PushSlide.for_force`)."""
        raw = as_cleaner(env)
        kwargs = {**CleanerGeometry.from_env(raw).localizer_settings(), **kwargs}
        if "push" not in kwargs:
            kwargs["push"] = PushSlide.for_force(raw.push_force)
        return cls(RangeModel.from_env(raw), **kwargs)

    def seed(self, seed: Any) -> None:
        """Reseed the filter's generator (``numpy.random.default_rng(seed)``)."""
        self.rng = np.random.default_rng(seed)

    def _zero_counters(self) -> None:
        super()._zero_counters()
        self.resamples = 0
        self.injected = 0
        self.infeasible = 0
        self.pushed = 0
        self.rescued = 0
        self.dropped = 0

    # -- the particle set --------------------------------------------------------------------
    @property
    def particles(self) -> np.ndarray:
        """(N, 3) the particles' poses (a copy)."""
        return self._particles.copy()

    @property
    def weights(self) -> np.ndarray:
        """(N,) their normalised weights (a copy)."""
        return self._w.copy()

    @property
    def n_particles(self) -> int:
        return len(self._w)

    @property
    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """``(particles, weights)`` of the last update's posterior, before any resampling
        (what ``x`` and ``P`` are the moments of); copies."""
        particles, weights = self._posterior
        return particles.copy(), weights.copy()

    def _set(
        self,
        particles: np.ndarray,
        weights: np.ndarray | None = None,
        slide: np.ndarray | None = None,
        *,
        moments: bool = True,
    ) -> None:
        """The particle set, its weights (uniform by default) and its slide velocities (none
        by default); with ``moments``, ``x`` and ``P`` of it (a caller that keeps the
        estimate it had skips them)."""
        self._slide = np.zeros((len(particles), 2)) if slide is None else slide
        self._particles = particles
        self._w = np.full(len(particles), 1.0 / len(particles)) if weights is None else weights
        if moments:
            self._x, self._P = mode_moments(self._particles, self._w)
            self._posterior = (self._particles, self._w)

    def _start(self, settled: bool = True) -> None:
        self._w_slow = self._w_fast = None
        self._settled = settled
        self.sigma_eff = self.range_sigma
        self.ess = float(self.n_particles)

    def _reset(self) -> None:
        # a Gaussian prior: min_particles (KLD) or the fixed count, drawn from N(x0, P0)
        n = self.fixed_particles or self.min_particles
        C = np.linalg.cholesky(self._P)
        draws = self._x + self.rng.standard_normal((n, 3)) @ C.T
        draws[:, 2] = wrap_angle(draws[:, 2])
        self._set(draws)
        self._start()

    def reset_global(self) -> None:
        """Start from the uniform belief: particles uniform over the free floor (centres
        ``clearance`` clear of every box) and every heading; ``max_particles`` of them
        with KLD-sampling (the fixed count otherwise)."""
        n = self.fixed_particles or self.max_particles
        self._zero_counters()
        self._set(self.field.sample_free(n, self.clearance, self.rng))
        self._ready = True
        self._start(settled=False)

    # -- the interface's hooks ---------------------------------------------------------------
    def _check_u(self, u: Any) -> tuple[float, float, float]:
        return check_odometry(u)

    def _check_z(self, z: Any) -> np.ndarray | None:
        return check_ranges(z, self.n_rays)

    def _predict(self, odo: tuple[float, float, float]) -> None:
        d_left, d_right, gyro_z = odo
        M = self.noise.covariance(d_left, d_right, gyro_z, self.dt, self.wheel_radius, self.track)
        sd = self.motion_scale * np.sqrt(np.diag(M))
        n = self.n_particles
        w = self.rng.standard_normal((n, 4)) * sd
        with np.errstate(over="ignore", invalid="ignore"):
            moved = odometry_steps(
                self._particles,
                d_left + w[:, 0],
                d_right + w[:, 1],
                gyro_z + w[:, 2],
                self.dt,
                self.wheel_radius,
                self.track,
                self.use_gyro,
                lateral=w[:, 3],
            )
        if not np.all(np.isfinite(moved)):
            raise EstimateError(
                f"the odometry input u = {list(odo)} gives a non-finite prediction; it is "
                "not a plausible step of the robot"
            )
        moved, weights = self._apply_map(moved)
        self._set(moved, weights, self._slide)

    def _carry(self, before: np.ndarray, moved: np.ndarray) -> np.ndarray:
        """Particles on a push tile at the step's start (as the simulator pushes: by the
        tile under the centre) or still sliding, moved by their slide (:class:`PushSlide`);
        their slide velocities updated."""
        grid, tile, m = self._push, self.range_model.tile_size, self.push
        rows = np.clip((grid.shape[0] - before[:, 1] / tile).astype(np.intp), 0, grid.shape[0] - 1)
        cols = np.clip((before[:, 0] / tile).astype(np.intp), 0, grid.shape[1] - 1)
        push = grid[rows, cols]  # (N, 2) world directions, 0 off the push tiles
        on = push.any(axis=1)
        live = np.flatnonzero(on | self._slide.any(axis=1))
        if live.size == 0:
            return moved
        on, push = on[live], push[live]
        v0 = self._slide[live]
        gain = np.maximum(1.0 + m.spread * self.rng.standard_normal(live.size), 0.0) * self.dt
        v1 = v0 + (m.accel * gain * on)[:, None] * push
        speed = np.hypot(v0[:, 0], v0[:, 1])
        off = ~on & (speed > 0.0)
        brake = np.maximum(speed[off] - m.brake * gain[off], 0.0) / speed[off]
        v1[off] = v0[off] * brake[:, None]
        # on the tile the mean velocity over the step, off it the new one (as measured)
        step = np.where(on[:, None], 0.5 * (v0 + v1), v1) * self.dt
        step += m.jitter * self.rng.standard_normal(step.shape)
        moved = moved.copy()
        moved[live, :2] += step
        if m.turn:
            moved[live, 2] = wrap_angle(
                moved[live, 2] + m.turn * self.rng.standard_normal(live.size)
            )
        self._slide = self._slide.copy()
        self._slide[live] = v1
        return moved

    def _apply_map(self, moved: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The map's part of the motion model: a particle the odometry drives nearer than
        ``clearance`` to a surface stops against it, as the robot's bumper stops the robot
        while its wheels slip and its encoders count on: somewhere along the step (a uniform
        share of its travel), then moved back out along the distance's gradient to
        ``clearance``; a particle whose centre lies inside a box cannot be
        (weight 0), unless every particle does (then the readings decide: ``rescued``)."""
        weights = self._w
        if self.push is not None and self._push is not None:
            moved = self._carry(self._particles, moved)
        d, grad = self.field.distance_and_gradient(moved[:, 0], moved[:, 1])
        near = d < self.clearance
        if not near.any():
            return moved, weights
        inside = d < 0.0
        if inside.all():
            self.rescued += 1
            return moved, weights
        if inside.any():
            self.infeasible += int(np.count_nonzero(inside))
            weights = np.where(inside, 0.0, weights)
            weights = weights / weights.sum()
        push = near & ~inside
        if push.any():
            idx = np.flatnonzero(push)
            moved = moved.copy()
            # the bumper stopped the robot somewhere along the step, its wheels slipping for
            # the rest: a uniform share of the step's travel, then out to clearance
            start = self._particles[idx, :2]
            share = self.rng.random(idx.size)[:, None]
            moved[idx, :2] = start + share * (moved[idx, :2] - start)
            d, g = self.field.distance_and_gradient(moved[idx, 0], moved[idx, 1])
            norm = np.maximum(np.sqrt((g * g).sum(axis=1)), 1e-9)
            moved[idx, :2] += (np.maximum(self.clearance - d, 0.0) / norm)[:, None] * g
            self.pushed += idx.size
            # a robot stopped by a wall slides no more
            self._slide = np.where(push[:, None], 0.0, self._slide)
        return moved, weights

    def _correct(self, z: np.ndarray | None) -> None:
        if z is None:
            self.skipped_updates += 1
            return
        valid = np.isfinite(z) & (z >= 0.0)
        dropped = int(self.n_rays - np.count_nonzero(valid))
        self.dropped += dropped
        self.skipped += dropped
        if not valid.any():
            self.skipped_updates += 1
            return
        r2 = self._squared_residuals(z, valid)
        k = r2.shape[1]
        log_prior = np.log(np.maximum(self._w, 1e-300))

        # the readings' average likelihood at the true sigma, per reading: augmented MCL
        lik = self._log_likelihood(r2, self.range_sigma)
        _, log_evidence = normalise(log_prior + lik)
        w_avg = math.exp(log_evidence / k)

        # the annealed sigma falls by at most anneal_rate a step
        sigma = max(self.range_sigma, self.anneal_rate * self.sigma_eff)
        weights, _ = normalise(
            log_prior + (lik if sigma == self.range_sigma else self._log_likelihood(r2, sigma))
        )
        ess = effective_sample_size(weights)
        if ess < self.temper_below * len(weights):
            sigma, weights, ess = self._anneal(r2, log_prior, sigma)
        self.sigma_eff, self.ess = sigma, ess
        # From the uniform belief the averages start with the first update that needs no
        # annealing: the readings' likelihood under a belief spread over the room is far
        # below a right belief's, and a long-term average that remembered it would keep
        # w_fast above it, and the random particles out, for a thousand steps.
        self._settled = self._settled or sigma == self.range_sigma
        if self._settled and self._w_slow is None:
            self._w_slow = self._w_fast = w_avg
        elif self._settled:
            self._w_slow += self.alpha_slow * (w_avg - self._w_slow)
            self._w_fast += self.alpha_fast * (w_avg - self._w_fast)
        self._reach = max(float(np.mean(z[valid])), 0.3)
        self._set(self._particles, weights, self._slide)
        self.updates += 1

        p_random = 0.0
        if self.alpha_fast and self._w_slow:
            # 1 - w_fast / (inject_below w_slow): none until the short-term average falls
            # below that share of the long-term one, all when it reaches 0
            p_random = max(0.0, 1.0 - self._w_fast / (self.inject_below * self._w_slow))
        if ess < self.resample_below * len(weights) or p_random > 0.0:
            self._resample(p_random)  # the estimate stays the posterior's

    # -- the measurement model ---------------------------------------------------------------
    def log_likelihood(self, z: Any, poses: Any, sigma: float | None = None) -> np.ndarray:
        """The log-likelihood (N,) of the readings ``z`` from each of ``poses`` (N, 3) under
        the filter's measurement model at ``sigma`` (default ``range_sigma``), the sum over
        the valid readings of ``log((1 - mix) N(r; 0, sigma^2) + mix / z_max)``."""
        z = check_ranges(z, self.n_rays)
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must be (N, 3) [px, py, heading], got {poses.shape}")
        valid = np.isfinite(z) & (z >= 0.0)
        if not valid.any():
            return np.zeros(len(poses))
        r2 = self._squared_residuals(z, valid, poses)
        return self._log_likelihood(r2, self.range_sigma if sigma is None else float(sigma))

    def _squared_residuals(
        self, z: np.ndarray, valid: np.ndarray, poses: np.ndarray | None = None
    ) -> np.ndarray:
        """(N, k): per pose (the particles by default) and valid reading, the squared
        distance of the reading's end point to the nearest surface (field) or of the reading
        to the expected range (ray cast)."""
        p = self._particles if poses is None else poses
        if self.likelihood == "field":
            rm = self.range_model
            # the end point in the body frame, site + z d, turned and moved with each particle
            ends = rm.sites[valid] + z[valid, None] * rm.directions[valid]
            c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
            ex = p[:, 0:1] + c * ends[:, 0] - s * ends[:, 1]
            ey = p[:, 1:2] + s * ends[:, 0] + c * ends[:, 1]
            d = self.field.distance(ex, ey)
            return d * d
        out = np.empty((len(p), int(valid.sum())))
        for start in range(0, len(p), _CAST_BLOCK):
            h = self.range_model.ranges(p[start : start + _CAST_BLOCK])[:, valid]
            r = np.where(np.isfinite(h), z[valid] - h, self.z_max)
            out[start : start + _CAST_BLOCK] = r * r
        return out

    def _log_likelihood(self, r2: np.ndarray, sigma: float) -> np.ndarray:
        """Per particle, the log-likelihood of its readings: the sum over readings of
        ``log((1 - mix) N(r; 0, sigma^2) + mix / z_max)``."""
        hit = (1.0 - self.mix) / (math.sqrt(2.0 * math.pi) * sigma)
        floor = self.mix / self.z_max
        return np.log(hit * np.exp(r2 * (-0.5 / sigma**2)) + floor).sum(axis=1)

    def _anneal(
        self, r2: np.ndarray, log_prior: np.ndarray, low: float
    ) -> tuple[float, np.ndarray, float]:
        """The least sigma in [low, 2 m] (bisection on log sigma) whose update keeps the
        effective sample size at ``temper_below`` N; its weights and that size."""
        n = len(log_prior)
        target = self.temper_below * n
        lo, hi = math.log(low), math.log(max(_SIGMA_MAX, 2 * low))
        best = None
        for _ in range(_SIGMA_STEPS):
            mid = 0.5 * (lo + hi)
            weights, _ = normalise(log_prior + self._log_likelihood(r2, math.exp(mid)))
            ess = effective_sample_size(weights)
            if ess >= target:
                hi, best = mid, (math.exp(mid), weights, ess)
            else:
                lo = mid
        if best is None:
            sigma = math.exp(hi)
            weights, _ = normalise(log_prior + self._log_likelihood(r2, sigma))
            best = (sigma, weights, effective_sample_size(weights))
        return best

    # -- resampling --------------------------------------------------------------------------
    def _bins(self, poses: np.ndarray) -> np.ndarray:
        bx, by, bt = self.kld_bins
        ix = np.floor(poses[:, 0] / bx).astype(np.int64)
        iy = np.floor(poses[:, 1] / by).astype(np.int64)
        it = np.floor((poses[:, 2] + math.pi) / bt).astype(np.int64)
        return (ix * 65_537 + iy) * 4_099 + it

    def _resample(self, p_random: float) -> None:
        """Draw the next particle set: its size by KLD-sampling (or the fixed count), a share
        ``p_random`` of it uniform over the free floor, the rest by systematic resampling."""
        rng, w = self.rng, self._w
        if self.fixed_particles is not None:
            n = self.fixed_particles
            n_random = int(rng.binomial(n, p_random)) if p_random > 0.0 else 0
            randoms = self.field.sample_free(n_random, self.clearance, rng)
        else:
            n, randoms = self._kld(p_random)
            n_random = len(randoms)
        index = systematic_resample(w, rng, n - n_random) if n > n_random else None
        kept = None if index is None else self._particles[index]
        excess = self.sigma_eff**2 - self.range_sigma**2
        if kept is not None and self.roughening and excess > 0.0:
            # roughening: the annealed likelihood blurs the readings by sqrt(excess); spread
            # the copies by a share of it (the heading by the same shift at the rays' reach)
            spread = self.roughening * math.sqrt(excess)
            kept = kept + rng.standard_normal(kept.shape) * (spread, spread, spread / self._reach)
            kept[:, 2] = wrap_angle(kept[:, 2])
        parts = [p for p in (kept, randoms) if p is not None and len(p)]
        slides = [np.zeros((n_random, 2))]
        if index is not None:  # the copies keep their particle's slide
            slides.insert(0, self._slide[index])
        self._set(
            np.concatenate(parts) if len(parts) > 1 else parts[0].copy(),
            slide=np.concatenate(slides),
            moments=False,
        )
        self.resamples += 1
        self.injected += n_random

    def _spread(self) -> bool:
        """Whether the posterior (``x``, ``P``) is spread: its position standard deviation
        above ``spread_radius`` or its heading's above ``spread_heading``."""
        P = self._P
        return bool(P[0, 0] + P[1, 1] > self.spread_radius**2 or P[2, 2] > self.spread_heading**2)

    def _kld(self, p_random: float) -> tuple[int, np.ndarray]:
        """Fox's KLD-sampling: draw candidates (i.i.d. from the weights, each replaced by a
        random free pose with probability ``p_random``) until their count reaches the bound
        for the bins they occupy. Returns that count and the random candidates among them."""
        rng, w = self.rng, self._w
        cumulative = np.cumsum(w)
        cumulative[-1] = 1.0
        least = self.min_particles
        if self._spread():
            least = min(self.max_particles, max(least, self.spread_particles))
        size = min(self.max_particles, max(2 * least, 2 * self.n_particles))
        poses = np.empty((0, 3))
        is_random = np.empty(0, dtype=bool)
        while True:
            more = size - len(poses)
            draw = self._particles[np.searchsorted(cumulative, rng.random(more), side="right")]
            new_random = rng.random(more) < p_random if p_random > 0.0 else np.zeros(more, bool)
            if new_random.any():
                draw[new_random] = self.field.sample_free(
                    int(new_random.sum()), self.clearance, rng
                )
            poses = np.concatenate((poses, draw))
            is_random = np.concatenate((is_random, new_random))
            n = kld_count(
                self._bins(poses),
                least,
                self.max_particles,
                self.kld_epsilon,
                self.kld_delta,
            )
            if n < len(poses) or len(poses) >= self.max_particles:
                break
            size = min(self.max_particles, 2 * size)
        return n, poses[:n][is_random[:n]]

    def __repr__(self) -> str:
        return (
            f"ParticleLocalization(likelihood={self.likelihood!r}, n={self.n_particles}, "
            f"x={self._x.tolist()})"
        )
