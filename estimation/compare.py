"""Monte Carlo comparison of the cart-pole's state estimators, with consistency tests.

:func:`compare` runs M Monte Carlo runs x K control steps on the cart-pole and scores each
estimator of :mod:`robolab.estimation.filters` against the true state:

* ``mode="open-loop"``: LQR acts on the *true* state; one set of simulated trajectories
  (states, controls, forces, readings) is shared by every estimator, which only watches.
* ``mode="closed-loop"``: LQR acts on *each estimator's* estimate (certainty equivalence,
  ``u = -K x_hat``; LQG with the Kalman filter), through
  :func:`robolab.estimation.models.simulate`'s ``observer``. Every estimator gets the same seed, so
  the same initial states, force disturbances and sensor noise draws (common random
  numbers); the trajectories differ only through the estimates. A run is *balanced* if for
  every step ``|theta| <= angle_threshold`` (12 deg) and ``|x| <= position_threshold``
  (2.4 m), the env's termination limits, and the estimate stayed finite.

Metrics per estimator (:mod:`robolab.estimation.metrics`; e the error ``x - x_hat``, n = 4 states, m
readings, R runs scored):

* RMSE per state component over the runs and the steps ``t >= burn_in``. The burn-in
  (default :data:`DEFAULT_BURN_IN` = 100 steps, 2 s at dt = 0.02 s, at most half the steps)
  leaves out the start, where the filters converge from the reset prior
  (:meth:`~robolab.estimation.models.CartPoleModels.initial_belief`; the fixed-gain "sskf" takes
  about 2 s, the Kalman filters about 0.5 s) and the LMMSE window fills.
* NEES ``e^T P^-1 e`` per run and step; ANEES its mean over runs and steps ``>= burn_in``,
  with the two-sided 95 % band of the mean of R chi-square(n) variables,
  ``[chi2.ppf(0.025, R n) / R, chi2.ppf(0.975, R n) / R]``. A consistent estimator's
  average over runs at one step falls inside it with probability 0.95; the average over
  steps as well varies less, so the band is a conservative (wide) test for it. The per-step
  ANEES (mean over runs) is kept as a time series with the same band and the fraction of
  steps inside it is reported (about 0.95 for a consistent estimator).
* ANIS, the mean normalized innovation squared, with the band of the mean of R
  chi-square(m_eff) variables, m_eff the mean number of readings used per update (m without
  dropout; "fd" uses the encoders only). "lmmse" has no innovation: None.
* microseconds per step: the estimator's ``predict(u)`` + ``update(z)`` only, timed with
  ``time.perf_counter`` around those calls, averaged over every step of every run (the
  initial update at t = 0 is not a step and is not timed).
* skipped measurement entries (NaN readings: dropout) and steps without any reading.
* closed loop: the fraction of runs balanced for the whole run. The error metrics are then
  over the balanced runs only (a fallen pole leaves the regime the estimators and LQR are
  built for, and its errors would swamp everything else); how many is in ``runs_scored``.
* "lmmse": its theoretical MSE (the diagonal of ``C_Z - C_YZ^T C_Y^-1 C_YZ`` on its training
  data) next to its empirical MSE on the comparison's runs over the steps ``t >= k - 1``
  (every full window, the windows it was trained on), their ratio and the ratio's Monte
  Carlo standard error (from the spread of the per-run MSEs).

The LMMSE estimator learns from simulated data, and what it learns is the loop it was
trained on: with LQR on the true state, ``u = -K x`` is a noise-free linear measurement of
the state, which the LMMSE learns to read and the Kalman filters (taking u as a known
input) do not, so in open loop its lead over them is the controller's information, not a
better estimator. It is trained on data of the mode being evaluated (another seed, the
same steps): open loop, LQR on the true state; closed loop, LQR on a Kalman filter's
estimate (it cannot be trained on its own loop before it exists). The result's ``notes``
say so. Two consequences, measured (50 runs x 500 steps): in closed loop the LMMSE with the
controls in its window balanced 0 to 38 % of the runs at noise scales 0.5 to 4: its window
then holds its own past estimates (``u = -K x_hat``), and coefficients learned to read the
Kalman filter's estimate through u, fed back with its own, make the loop unstable;
``lmmse_controls=False`` leaves the controls out. And its P is one matrix, the error
covariance averaged over every training window, the transient after the reset included:
after the burn-in its errors are smaller than P says (ANEES below n, the more so the higher
the noise), which is why its MSE check is over the windows it was trained on.

The results (:class:`~robolab.estimation.report.ComparisonResult`) write the table, CSV, JSON and
plots (:mod:`robolab.estimation.report`). Progress messages go to the ``progress`` callback (one
string each), never to stdout.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import robolab
from robolab.checks import check_number, memory_limit
from robolab.envs.cartpole import CartPoleEnv
from robolab.estimation.estimator import Estimator
from robolab.estimation.filters import ESTIMATORS, make_estimator
from robolab.estimation.metrics import (
    CONFIDENCE,
    EstimatorResult,
    EstimatorRun,
    check_memory,
    score_estimates,
)
from robolab.estimation.models import (
    DEFAULT_SIGMA_FORCE,
    ENCODERS,
    CartPoleModels,
    Trajectories,
    simulate,
)
from robolab.estimation.report import ComparisonResult
from robolab.sensors import SensorModel

__all__ = [
    "CLEANER_ENV",
    "CLEANER_POLICIES",
    "DEFAULT_BURN_IN",
    "DEFAULT_ENV",
    "DEFAULT_ESTIMATORS",
    "MODES",
    "Recorder",
    "memory_limit",
    "cartpole_ids",
    "compare",
    "compare_cleaner",
    "derived_seeds",
    "run_estimator",
]

MODES = ("open-loop", "closed-loop")
DEFAULT_ENV = "robolab/CartPoleContinuous-v0"
DEFAULT_ESTIMATORS = ("kf", "ukf", "lmmse", "fd")
# Steps left out of the averages at the start of each run: 2 s at the cart-pole's 0.02 s,
# after every estimator's transient from the reset prior (the fixed-gain "sskf" is the
# slowest, about 2 s; the Kalman filters take about 0.5 s, the LMMSE window 9 steps).
DEFAULT_BURN_IN = 100
# Window length of the LMMSE estimator, and the least number of runs it is trained on.
LMMSE_K = 10
LMMSE_MIN_TRAINING_RUNS = 100

Progress = Callable[[str], None]


# -- running the estimators -------------------------------------------------------------------
class Recorder:
    """An estimator's run over R runs x T steps: its estimates, timing and failures.

    Used directly in open loop (:meth:`run_open_loop`) and as :func:`simulate`'s observer in
    closed loop: it forwards ``reset / predict / update`` to the estimator (any
    :class:`~robolab.estimation.estimator.Estimator`), times ``predict + update``, and records
    ``x, P, nis, nis_dof`` after every update. When the estimator raises
    :class:`~robolab.estimation.estimator.EstimateError` (or a LinAlgError) the run is marked
    diverged, its rest is NaN, and the loop is fed a zero estimate (LQR then pushes nothing)
    until the next reset.

    Attributes (R runs, T steps, n states): x_hat (R, T + 1, n), P (R, T + 1, n, n), nis and
    nis_dof (R, T + 1; NaN / 0 without an update), diverged (R,), skipped and
    skipped_updates (R,) per run, seconds and timed_steps (the time in predict + update).
    """

    def __init__(self, estimator: Estimator, runs: int, steps: int) -> None:
        self.est = estimator
        n = estimator.n
        self.x_hat = np.full((runs, steps + 1, n), np.nan)
        self.P = np.full((runs, steps + 1, n, n), np.nan)
        self.P[:] = np.eye(n)  # diverged rows: NaN x with a harmless P
        self.nis = np.full((runs, steps + 1), np.nan)
        self.nis_dof = np.zeros((runs, steps + 1))
        self.diverged = np.zeros(runs, dtype=bool)
        self.skipped = np.zeros(runs, dtype=int)
        self.skipped_updates = np.zeros(runs, dtype=int)
        self.seconds = 0.0
        self.timed_steps = 0
        self._r, self._t = -1, 0
        self._zero = np.zeros(n)
        self._start = 0.0

    # the Observer protocol of robolab.estimation.models.simulate
    @property
    def x(self) -> np.ndarray:
        return self._zero if self.diverged[self._r] else self.est.x

    def reset(self, x0: np.ndarray, P0: np.ndarray) -> None:
        self._close_run()
        self._r += 1
        self._t = 0
        self.est.reset(x0, P0)

    def _step(self, step: Callable[[Any], None], arg: Any) -> float | None:
        """The seconds ``step(arg)`` took, or None when this run has (or now has) diverged."""
        if self.diverged[self._r]:
            return None
        start = time.perf_counter()
        try:
            step(arg)
        except (FloatingPointError, np.linalg.LinAlgError):
            self.diverged[self._r] = True
            return None
        return time.perf_counter() - start

    def predict(self, u: Any) -> None:
        self._t += 1
        seconds = self._step(self.est.predict, u)
        if seconds is not None:
            self._start = seconds

    def update(self, z: Any) -> None:
        seconds = self._step(self.est.update, z)
        if seconds is None:
            return
        if self._t > 0:
            self.seconds += seconds + self._start
            self.timed_steps += 1
        r, t, est = self._r, self._t, self.est
        self.x_hat[r, t] = est.x
        self.P[r, t] = est.P
        if est.nis is not None:
            self.nis[r, t] = est.nis
            self.nis_dof[r, t] = est.nis_dof

    def _close_run(self) -> None:
        if self._r >= 0:
            self.skipped[self._r] = self.est.skipped
            self.skipped_updates[self._r] = self.est.skipped_updates

    def finish(self) -> None:
        self._close_run()
        self._r = -1

    def run_open_loop(self, traj: Trajectories, x0: np.ndarray, P0: np.ndarray) -> None:
        """``reset(x0, P0)``, ``update(z_0)``, then ``predict(u_(t-1)); update(z_t)``."""
        for r in range(traj.runs):
            z, u = traj.readings[r], traj.controls[r]
            self.reset(x0, P0)
            self.update(z[0])
            for t in range(1, traj.steps + 1):
                self.predict(float(u[t - 1]))
                self.update(z[t])
        self.finish()


def run_estimator(
    estimator: Estimator, trajectories: Trajectories, x0: np.ndarray, P0: np.ndarray
) -> EstimatorRun:
    """Run ``estimator`` on every trajectory as the open-loop comparison does (a
    :class:`Recorder`): ``reset(x0, P0)``, ``update(z_0)``, then ``step(u_(t-1), z_t)``."""
    models = getattr(estimator, "models", None)
    if models is not None and trajectories.names != models.measured:
        raise ValueError(
            f"the trajectories read {trajectories.names}, the estimator measures {models.measured}"
        )
    rec = Recorder(estimator, trajectories.runs, trajectories.steps)
    rec.run_open_loop(trajectories, x0, P0)
    return EstimatorRun(
        x_hat=rec.x_hat,
        P=rec.P,
        nis=rec.nis,
        errors=trajectories.states - rec.x_hat,
        skipped=rec.skipped,
    )


# -- the comparison ---------------------------------------------------------------------------
def cartpole_ids() -> list[str]:
    """robolab's registered cart-pole ids."""
    return [i for i, (entry, _, _) in robolab.ENV_IDS.items() if entry.endswith(":CartPoleEnv")]


def derived_seeds(seed: int) -> tuple[int, int]:
    """``(evaluation, training)``: the seeds :func:`compare` gives :func:`simulate` for the
    scored runs and for the LMMSE's training data, both drawn from ``seed``."""
    a, b = np.random.SeedSequence(seed).spawn(2)
    return int(a.generate_state(1)[0]), int(b.generate_state(1)[0])


def _check_common(
    estimators: Any, known: Sequence[str], runs: Any, steps: Any, seed: Any, noise_scale: Any
) -> tuple[str, ...]:
    """The estimator names (a sequence or a comma-separated string), checked against
    ``known``, and the checks shared by every comparison."""
    if isinstance(estimators, str):
        estimators = [s.strip() for s in estimators.split(",") if s.strip()]
    try:
        names = tuple(estimators)
    except TypeError:
        raise ValueError(
            f"estimators must be names or a comma-separated string, got {estimators!r}"
        ) from None
    if not names:
        raise ValueError(f"no estimators to compare: choose from {', '.join(known)}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(
            f"unknown estimator(s) {', '.join(map(repr, unknown))}: the estimators are "
            f"{', '.join(known)}"
        )
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"estimator(s) listed more than once: {', '.join(repeated)}")
    check_number("runs", runs, 1, integer=True)
    check_number("steps", steps, 1, integer=True)
    check_number("seed", seed, 0, integer=True)
    check_number("noise_scale", noise_scale, 0, low_open=True)
    return names


def _check_args(
    env_id: Any,
    estimators: Any,
    runs: Any,
    steps: Any,
    noise_scale: Any,
    mode: Any,
    seed: Any,
    sigma_force: Any,
    burn_in: Any,
    dropout: Any,
) -> tuple[tuple[str, ...], gym.Env]:
    names = _check_common(estimators, ESTIMATORS, runs, steps, seed, noise_scale)
    check_number("sigma_force", sigma_force, 0, low_open=True)
    check_number("dropout", dropout, 0, 1, high_open=True)
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: the modes are {', '.join(MODES)}")
    if burn_in is not None:
        try:
            check_number("burn_in", burn_in, 0, steps, integer=True, high_open=True)
        except ValueError:
            raise ValueError(
                f"burn_in must be an integer in [0, steps) = [0, {steps}), got {burn_in!r}"
            ) from None
    ids = cartpole_ids()
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ValueError(f"unknown env {env_id!r}: the cart-pole envs are {', '.join(ids)}")
    env = gym.make(env_id)
    if not isinstance(env.unwrapped, CartPoleEnv):
        kind = type(env.unwrapped).__name__
        env.close()
        raise ValueError(
            f"{env_id} is not a cart-pole ({kind}): the estimators are compared on the "
            f"cart-pole envs, {', '.join(ids)}"
        )
    return names, env


def compare(
    env_id: str = DEFAULT_ENV,
    estimators: Sequence[str] | str = DEFAULT_ESTIMATORS,
    runs: int = 50,
    steps: int = 500,
    noise_scale: float = 1.0,
    mode: str = "open-loop",
    seed: int = 0,
    sigma_force: float = DEFAULT_SIGMA_FORCE,
    progress: Progress | None = None,
    *,
    burn_in: int | None = None,
    reset_noise: float | None = None,
    dropout: float = 0.0,
    measured: Sequence[str] = ENCODERS,
    lmmse_k: int = LMMSE_K,
    lmmse_controls: bool = True,
    lmmse_training_runs: int | None = None,
) -> ComparisonResult:
    """Compare estimators over ``runs`` Monte Carlo runs of ``steps`` control steps.

    Args:
        env_id: a cart-pole id (its MJCF, control step, reset noise and balance limits).
        estimators: names of :data:`robolab.estimation.filters.ESTIMATORS` (a sequence, or a
            comma-separated string as on the command line).
        runs, steps: M runs x K steps; noise_scale: factor on the MJCF sensor noise sigmas.
        mode: "open-loop" (LQR on the true state; one set of trajectories for all) or
            "closed-loop" (LQR on each estimator's estimate).
        seed: fixes everything (trajectories, noise, the LMMSE's training data).
        sigma_force: the random force on the cart (N, per step); the filters' Q matches it.
        progress: called with one line of text at each stage (never printed here).
        burn_in: steps left out of the averages (default ``min(100, steps // 2)``).
        reset_noise: half-width of the uniform initial state (default: the env's).
        dropout: probability that a reading is missing (NaN), per sensor and step.
        measured: the sensors read (default the two encoders).
        lmmse_k: the LMMSE window (capped at steps + 1).
        lmmse_controls: whether the LMMSE window holds the controls (the filters.py default).
        lmmse_training_runs: runs of training data (default ``max(runs, 100)``), of
            ``steps`` steps each.

    Raises:
        ValueError: an unknown estimator (the message lists them) or mode, runs or steps
            < 1, noise_scale <= 0, an env that is not a cart-pole, a bad burn-in or dropout.
    """
    names, env = _check_args(
        env_id, estimators, runs, steps, noise_scale, mode, seed, sigma_force, burn_in, dropout
    )
    try:
        check_number("lmmse_k", lmmse_k, 1, integer=True)
        if lmmse_training_runs is not None:
            check_number("lmmse_training_runs", lmmse_training_runs, 1, integer=True)
        # per run and step: the trajectories (shared and the LMMSE's training data: state,
        # control, force, readings and true readings) and one estimator's x, P and NIS
        m = 1 if isinstance(measured, str) else len(measured)
        check_memory(max(runs, lmmse_training_runs or 0), steps, 2 * (6 + 2 * m) + 4 + 16 + 2)
    except ValueError:
        env.close()
        raise
    runs, steps, seed = int(runs), int(steps), int(seed)
    noise_scale, sigma_force, dropout = float(noise_scale), float(sigma_force), float(dropout)
    say = progress or (lambda message: None)
    started = time.perf_counter()
    try:
        models = CartPoleModels(env, measured=measured)
        raw = models.env
        s = raw.reset_noise_scale if reset_noise is None else float(reset_noise)
        x0, P0 = models.initial_belief(s)
        burn = min(DEFAULT_BURN_IN, steps // 2) if burn_in is None else int(burn_in)
        sensors = SensorModel(
            models.model, names=models.measured, noise_scale=noise_scale, dropout=dropout
        )
        eval_seed, train_seed = derived_seeds(seed)
        sim = {"sigma_force": sigma_force, "reset_noise": s}
        notes: list[str] = []
        if raw.action_type == "discrete":
            notes.append(
                f"{env_id} has discrete actions; the simulation drives the motor with LQR's "
                "continuous command (the estimation problem is the same)"
            )

        def limits(states: np.ndarray) -> np.ndarray:
            ok = np.isfinite(states).all(axis=(1, 2))
            with np.errstate(invalid="ignore"):
                ok &= np.all(np.abs(states[:, :, 1]) <= raw.angle_threshold, axis=1)
                ok &= np.all(np.abs(states[:, :, 0]) <= raw.position_threshold, axis=1)
            return ok

        lmmse_kw: dict[str, Any] = {}
        lmmse_info: dict[str, Any] = {}
        if "lmmse" in names:
            k = min(int(lmmse_k), steps + 1)
            train_runs = (
                max(runs, LMMSE_MIN_TRAINING_RUNS)
                if lmmse_training_runs is None
                else int(lmmse_training_runs)
            )
            clean = sensors.copy(dropout=0.0)
            if mode == "open-loop":
                say(
                    f"compare: simulating {train_runs} x {steps} steps (LQR on the true state) to train lmmse"
                )
                training = simulate(models, clean, train_runs, steps, seed=train_seed, **sim)
                loop = "LQR on the true state"
                notes.append(
                    f"lmmse was trained on {train_runs} runs x {steps} steps of the loop it is "
                    "scored on (LQR on the true state, another seed). There u = -K x is a "
                    "noise-free measurement of the state, which lmmse learns and the Kalman "
                    "filters (u a known input) do not use: its lead over them in open loop is "
                    "the controller's information, not a better estimator. Compare in closed loop."
                )
            else:
                say(
                    f"compare: simulating {train_runs} x {steps} steps (LQR on a Kalman filter) to train lmmse"
                )
                kf = make_estimator("kf", models, clean, sigma_force=sigma_force)
                training = simulate(
                    models, clean, train_runs, steps, seed=train_seed, observer=kf, **sim
                )
                loop = "LQR on a Kalman filter's estimate"
                notes.append(
                    f"lmmse was trained on {train_runs} runs x {steps} steps of a closed loop, "
                    "LQR on a Kalman filter's estimate (another seed): the data of the mode "
                    "evaluated, but scored with LQR on lmmse's own estimate, a slightly "
                    "different loop, so its empirical MSE may depart from the theoretical one."
                )
            lmmse_kw = {"training": training, "k": k, "use_controls": bool(lmmse_controls)}
            lmmse_info = {
                "k": k,
                "training_runs": train_runs,
                "training_steps": steps,
                "training_loop": loop,
                "use_controls": bool(lmmse_controls),
            }

        shared: Trajectories | None = None
        if mode == "open-loop":
            say(f"compare: simulating {runs} x {steps} steps (LQR on the true state)")
            shared = simulate(models, sensors, runs, steps, seed=eval_seed, **sim)
        results: dict[str, EstimatorResult] = {}
        for i, name in enumerate(names):
            say(f"compare: [{i + 1}/{len(names)}] {name}, {mode}, {runs} x {steps} steps")
            est = make_estimator(
                name,
                models,
                sensors,
                sigma_force=sigma_force,
                **(lmmse_kw if name == "lmmse" else {}),
            )
            rec = Recorder(est, runs, steps)
            if shared is not None:
                rec.run_open_loop(shared, x0, P0)
                traj = shared
            else:
                traj = simulate(models, sensors, runs, steps, seed=eval_seed, observer=rec, **sim)
                rec.finish()
            balanced = None if mode == "open-loop" else limits(traj.states) & ~rec.diverged
            res = score_estimates(
                name,
                traj.states,
                rec.x_hat,
                rec.P,
                rec.nis,
                rec.nis_dof,
                burn_in=burn,
                seconds=rec.seconds,
                skipped=int(rec.skipped.sum()),
                skipped_updates=int(rec.skipped_updates.sum()),
                diverged=rec.diverged,
                balanced=balanced,
                timed_steps=rec.timed_steps,
            )
            if name == "lmmse":
                res.lmmse = _lmmse_check(est, traj.states, rec, balanced, lmmse_info)
            if res.diverged_runs:
                notes.append(
                    f"{name}: the estimate became non-finite in {res.diverged_runs} run(s)"
                )
            if name == "lmmse" and balanced is not None and res.balanced_fraction < 1:
                notes.append(
                    f"lmmse balanced {res.balanced_runs} of {runs} runs. "
                    + (
                        "Its window holds the past controls, which in closed loop are its own "
                        "past estimates (u = -K x_hat): coefficients learned on the Kalman "
                        "filter's loop read the filter's estimate through u, and fed back "
                        "with its own they can make the loop unstable. The outcome depends "
                        "strongly on the training data (the seed); lmmse_controls=False "
                        "leaves the controls out."
                        if lmmse_controls
                        else "It was trained on the Kalman filter's loop, not its own."
                    )
                )
            if res.runs_scored == 0:
                notes.append(f"{name}: no run to score (none balanced): its error metrics are None")
            results[name] = res
            msg = f"compare: {name}: ANEES {_fixed(res.anees)}, {res.us_per_step:.1f} us/step"
            if balanced is not None:
                msg += f", balanced {res.balanced_fraction:.2f}"
            say(msg)
        if mode == "closed-loop":
            notes.append(
                "closed loop: every estimator gets the same initial states, forces and sensor "
                "noise draws; error metrics are over the balanced runs only"
            )
        return ComparisonResult(
            env_id=env_id,
            mode=mode,
            runs=runs,
            steps=steps,
            noise_scale=noise_scale,
            seed=seed,
            sigma_force=sigma_force,
            reset_noise=s,
            dropout=dropout,
            burn_in=burn,
            dt=models.dt,
            measured=models.measured,
            angle_threshold=float(raw.angle_threshold),
            position_threshold=float(raw.position_threshold),
            estimators=results,
            notes=notes,
            seconds=time.perf_counter() - started,
        )
    finally:
        env.close()


CLEANER_ENV = "robolab/Cleaner-v0"
# The built-in policies the cleaner's comparison drives (robolab.controllers).
CLEANER_POLICIES = ("exact", "bounce")
CLEANER_STATE_NAMES = ("px", "py", "heading")
CLEANER_STATE_UNITS = ("m", "m", "rad")


def compare_cleaner(
    layout: str = "seed-room-a",
    estimators: Sequence[str] | str = ("dr", "ekf", "ukf"),
    runs: int = 20,
    steps: int = 400,
    noise_scale: float = 1.0,
    seed: int = 0,
    progress: Progress | None = None,
    *,
    policy: str = "exact",
    start: str = "known",
    kidnap_at: float | None = None,
) -> ComparisonResult:
    """Compare the cleaner's localisation estimators (:mod:`robolab.estimation.localization`) over
    ``runs`` runs x ``steps`` steps on ``layout``, scored like the cart-pole's
    (:func:`score_estimates`, heading error wrapped to [-pi, pi)).

    Open loop: the ``policy`` (``"exact"``, the covering walk, or ``"bounce"``) steers from
    the true pose; every estimator watches the same readings. Run ``j`` has seed
    ``seed + j``. ``start`` and ``kidnap_at`` are
    :func:`~robolab.estimation.localization.run_localization`'s: with an unknown start or a
    kidnapping each estimator's result also holds its ``localisation`` scores (the share of
    runs localised within 5 cm and 3 degrees for good, and how soon). The averages leave out
    t = 0 only (from a known start the filters start from the reset's own prior, so there is
    no transient to skip).

    Raises:
        ValueError: an unknown estimator (the message lists them), runs or steps < 1, a
            bad noise_scale, seed, policy, start or kidnap time.
    """
    from robolab.estimation.localization import LOCALIZERS, canonical_localizers, run_localization

    if isinstance(estimators, str):
        estimators = [s.strip() for s in estimators.split(",") if s.strip()]
    names = _check_common(
        canonical_localizers(estimators), LOCALIZERS, runs, steps, seed, noise_scale
    )
    if policy not in CLEANER_POLICIES:
        raise ValueError(
            f"unknown policy {policy!r}: the cleaner's comparison drives "
            f"{' or '.join(CLEANER_POLICIES)}"
        )
    runs, steps, seed, noise_scale = int(runs), int(steps), int(seed), float(noise_scale)
    say = progress or (lambda message: None)
    started = time.perf_counter()
    case = _cleaner_case(start, kidnap_at)
    say(f"compare_cleaner: {layout}, {runs} x {steps} steps, {', '.join(names)}{case}")
    out = run_localization(
        layout,
        steps=steps,
        seed=seed,
        estimators=names,
        runs=runs,
        noise_scale=noise_scale,
        policy=policy,
        start=start,
        kidnap_at=kidnap_at,
    )
    burn = 1
    results: dict[str, EstimatorResult] = {}
    walk = "covering walk" if policy == "exact" else "random bounce"
    notes = [
        f"the {runs} runs follow the same {walk}, so at a given step they see much the "
        "same walls and their NEES are correlated: the per-step ANEES band, drawn for "
        "independent runs, is stricter than it looks (anees_steps_inside falls as runs grow "
        "even for a consistent filter)"
        if policy == "exact" and start != "random"
        else f"each run drives its own {walk}",
        "skipped counts range readings not used (dropped, unstable or gated); "
        "skipped_updates counts rejected updates or predictions",
    ]
    if case:
        notes.append(
            f"{case.strip('; ')}: RMSE and ANEES are over every step, the search included; "
            "'localised' counts the runs whose error falls below 5 cm and 3 degrees and "
            "stays there to the end"
        )
    for name in names:
        res = out["estimators"][name]["scores"]
        if res.diverged_runs:
            notes.append(f"{name}: the estimate became non-finite in {res.diverged_runs} run(s)")
        results[name] = res
        msg = f"compare_cleaner: {name}: ANEES {_fixed(res.anees)}, {res.us_per_step:.1f} us/step"
        if res.localisation is not None:
            loc = res.localisation
            msg += f", localised {loc['localised']}/{loc['runs']}"
        say(msg)
    return ComparisonResult(
        env_id=f"{CLEANER_ENV} ({out['layout']})",
        mode="open-loop",
        runs=runs,
        steps=steps,
        noise_scale=noise_scale,
        seed=seed,
        sigma_force=math.nan,
        reset_noise=math.nan,
        dropout=0.0,
        burn_in=burn,
        dt=float(out["dt"]),
        measured=("left_encoder", "right_encoder", "gyro_z", "ranges"),
        angle_threshold=math.nan,
        position_threshold=math.nan,
        estimators=results,
        notes=notes,
        seconds=time.perf_counter() - started,
        state_names=CLEANER_STATE_NAMES,
        state_units=CLEANER_STATE_UNITS,
        controller_label=f"{'walk follower' if policy == 'exact' else 'random bounce'} on the true pose",
        setting_line=(
            f"readings: wheel encoders, gyro z, rangefinders; {walk}{case}; burn-in {burn} "
            f"step ({burn * float(out['dt']):g} s); bands: two-sided "
            f"{100 * CONFIDENCE:.0f} % chi-square (runs correlated, see notes)"
        ),
        case={"policy": policy, "start": start, "kidnap_at": kidnap_at},
    )


def _cleaner_case(start: str, kidnap_at: float | None) -> str:
    """The cleaner comparison's case in words ("" for a known start without kidnapping)."""
    words = {
        "known": "",
        "unknown": "; start unknown to the estimators",
        "random": "; robot put at a random pose, unknown to the estimators",
    }.get(start, f"; start {start}")
    if kidnap_at is not None:
        words += f"; kidnapped at {kidnap_at:g} s"
    return words


def _lmmse_check(
    est: Any, states: np.ndarray, rec: Recorder, balanced: np.ndarray | None, info: dict[str, Any]
) -> dict[str, Any]:
    """Theoretical vs empirical MSE of the LMMSE over every full window (t >= k - 1)."""
    keep = ~rec.diverged if balanced is None else (~rec.diverged & balanced)
    theoretical = np.asarray(est.theoretical_mse, dtype=float)
    n = theoretical.size
    out = dict(info)
    out["theoretical_mse"] = theoretical
    if keep.sum() == 0:
        nan = np.full(n, np.nan)
        out.update(empirical_mse=nan, ratio=nan, ratio_se=nan)
        return out
    e2 = (states[keep] - rec.x_hat[keep])[:, est.k - 1 :] ** 2
    per_run = e2.mean(axis=1)  # (R, n): the runs are independent
    empirical = per_run.mean(axis=0)
    R = per_run.shape[0]
    se = per_run.std(axis=0, ddof=1) / math.sqrt(R) if R > 1 else np.full(n, np.nan)
    out["empirical_mse"] = empirical
    out["ratio"] = empirical / theoretical
    out["ratio_se"] = se / theoretical
    return out


# -- helpers --------------------------------------------------------------------------------
def _fixed(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"
