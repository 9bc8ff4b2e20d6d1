"""Process and measurement models for state estimation, from the MuJoCo model itself.

Cart-pole (:class:`CartPoleModels`). State ``x = [x, theta, x_dot, theta_dot]`` (n = 4,
theta 0 upright, not wrapped), control ``u`` = ``data.ctrl`` of the ``cart_force`` motor in
[-1, 1] (units of its 10 N gear), one control step = ``frame_skip`` physics steps with ``u``
held, ``dt = frame_skip * timestep``. The models:

* linear, about upright, for one control step: ``x[t+1] = A x[t] + B u[t] + G w[t]``,
  ``z[t] = H x[t] + v[t]``, with A, B from :func:`robolab.linearize.linearize`
  (``mjd_transitionFD``) restricted as :class:`robolab.controllers.LQRController` does;
* nonlinear: ``x[t+1] = f(x[t], u[t])``, MuJoCo's own step (:meth:`CartPoleModels.f`), and
  its Jacobians at any state (:meth:`CartPoleModels.jacobians`);
* process noise: a random force ``w ~ N(0, sigma_force^2)`` newtons on the cart, held over
  the control step (:meth:`CartPoleModels.process_noise`); it enters like the motor does,
  so ``G = B / gear``;
* measurement: the chosen sensors (:data:`ENCODERS` by default), rows of the sensor
  Jacobian ``C`` of ``mjd_transitionFD``; ``jointpos``/``jointvel`` sensors are linear, so
  ``h(x) = H x`` exactly.

:func:`simulate` produces Monte Carlo trajectories of exactly that system (MuJoCo physics,
force disturbance, noisy sensors from :class:`robolab.sensors.SensorModel`) to train and score
estimators on.

The cleaning robot's models (wheel odometry, gyro, rangefinders against the room map) are a
later task; nothing here covers it yet.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import gymnasium as gym
import mujoco
import numpy as np

from robolab.checks import check_number
from robolab.controllers import LQRController
from robolab.envs.cartpole import CartPoleEnv
from robolab.linearize import LinearModel, linearize
from robolab.sensors import SensorModel

__all__ = [
    "DEFAULT_SIGMA_FORCE",
    "ENCODERS",
    "STATE_NAMES",
    "CartPoleModels",
    "Controller",
    "Observer",
    "Trajectories",
    "check_control",
    "simulate",
]

STATE_NAMES = ("x", "theta", "x_dot", "theta_dot")
# The default measured sensors: the two encoders. Velocities are then hidden and must be
# estimated, which is what the estimators are compared on (and what a real cart-pole has).
ENCODERS = ("cart_position", "pole_angle")
# Default standard deviation (N) of the random force on the cart, one draw per control step:
# a tenth of the motor's 10 N. Under LQR it moves the state by a few mm and mrad.
DEFAULT_SIGMA_FORCE = 1.0

Controller = Callable[[np.ndarray], float]


class Observer(Protocol):
    """What :func:`simulate` needs of an estimator to close the loop through it."""

    @property
    def x(self) -> np.ndarray: ...

    def reset(self, x0: np.ndarray, P0: np.ndarray) -> None: ...

    def predict(self, u: float) -> None: ...

    def update(self, z: np.ndarray | None) -> None: ...


class CartPoleModels:
    """The cart-pole's models for estimation, built from the env's own MJCF and control step.

    Args:
        env: a cart-pole env (``CartPoleEnv``, wrapped or not).
        measured: the sensors the estimators get, in the order of the measurement vector z.
        eps: finite-difference step of ``mjd_transitionFD``.

    Attributes (n = 4 states, m = len(measured)):
        A (n, n), B (n, 1): the discrete linear model about upright for one control step.
        G (n, 1): input matrix of a force of one newton on the cart (``B / gear``).
        H (m, n): measurement matrix of the measured sensors.
        dt: seconds per control step; frame_skip: physics steps per control step.
        gear: newtons per unit of control; actuator_id: the motor's actuator index.
        qpos_addresses, dof_addresses: where (x, theta) and (x_dot, theta_dot) sit in ``data.qpos`` and ``data.qvel``.
        linear: the full :class:`robolab.linearize.LinearModel` (MuJoCo's state order).
    """

    n = 4

    def __init__(
        self, env: gym.Env, measured: Sequence[str] = ENCODERS, *, eps: float = 1e-6
    ) -> None:
        raw = env.unwrapped
        if not isinstance(raw, CartPoleEnv):
            raise ValueError(f"CartPoleModels needs a cart-pole env, not {type(raw).__name__}")
        self.env = raw
        self.model: mujoco.MjModel = raw.model
        self.frame_skip = int(raw.frame_skip)
        self.dt = float(raw.dt)
        self.eps = float(eps)
        self.gear = float(raw.max_force)
        self.state_indices = LQRController.state_indices(raw)
        self.actuator_id = int(raw.actuator_id)
        x_adr, theta_adr, xd_adr, thetad_adr = raw.state_addresses
        self.qpos_addresses = (int(x_adr), int(theta_adr))
        self.dof_addresses = (int(xd_adr), int(thetad_adr))

        lin: LinearModel = linearize(self.model, frame_skip=self.frame_skip, eps=eps)
        idx = self.state_indices
        self.linear = lin
        self.A: np.ndarray = lin.A[np.ix_(idx, idx)]
        self.B: np.ndarray = lin.B[idx][:, [self.actuator_id]]
        # A force w (N) on the slider acts as the control w / gear.
        self.G: np.ndarray = self.B / self.gear

        if isinstance(measured, str):
            measured = (measured,)
        self.measured: tuple[str, ...] = tuple(measured)
        rows = self.sensor_rows(self.measured)
        self.H: np.ndarray = lin.C[rows][:, idx]
        if np.abs(lin.D[rows]).max(initial=0.0) > 1e-8:
            raise ValueError(
                "the measured sensors depend on the control (D != 0): h(x) = H x does not hold"
            )
        self._data = mujoco.MjData(self.model)
        self._A_k = np.zeros((lin.A.shape[0],) * 2)
        self._B_k = np.zeros((lin.A.shape[0], self.model.nu))

    @property
    def m(self) -> int:
        return len(self.measured)

    def sensor_rows(self, names: Sequence[str]) -> list[int]:
        """Indices into ``data.sensordata`` of the named sensors, in order."""
        m = self.model
        available = [m.sensor(i).name for i in range(m.nsensor)]
        unknown = [s for s in names if s not in available]
        if unknown:
            raise ValueError(
                f"unknown sensor(s) {', '.join(map(repr, unknown))}; the model's sensors are: "
                f"{', '.join(map(repr, available))}"
            )
        rows: list[int] = []
        for s in names:
            i = m.sensor(s).id
            rows.extend(range(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i]))
        return rows

    # -- nonlinear process model ---------------------------------------------------------
    def _load(self, x: np.ndarray, u: float) -> mujoco.MjData:
        """The private MjData reset and put in state x with control u."""
        d = self._data
        mujoco.mj_resetData(self.model, d)
        (qx, qt), (vx, vt) = self.qpos_addresses, self.dof_addresses
        d.qpos[qx], d.qpos[qt], d.qvel[vx], d.qvel[vt] = x[0], x[1], x[2], x[3]
        d.ctrl[self.actuator_id] = u
        return d

    def _state_of(self, d: mujoco.MjData) -> np.ndarray:
        (qx, qt), (vx, vt) = self.qpos_addresses, self.dof_addresses
        return np.array((d.qpos[qx], d.qpos[qt], d.qvel[vx], d.qvel[vt]))

    def f(self, x: np.ndarray, u: float | np.ndarray) -> np.ndarray:
        """``x[t+1] = f(x[t], u[t])``: one control step of MuJoCo from state x, shape (4,).

        Runs ``frame_skip`` physics steps on a private MjData (nothing of the env's is
        touched); ``u`` is clipped to the motor's range as MuJoCo does.
        """
        return self.f_unchecked(_state(x), check_control(u))

    def f_unchecked(self, x: np.ndarray, u: float) -> np.ndarray:
        """:meth:`f` without the argument checks (the filters' inner loop)."""
        d = self._load(x, u)
        mujoco.mj_step(self.model, d, nstep=self.frame_skip)
        return self._state_of(d)

    def transition(
        self, x: np.ndarray, u: float | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f(x, u), F, B)``: the next state and the Jacobians of f at (x, u).

        ``mjd_transitionFD`` linearises each physics step at the state the step starts
        from; over the k physics steps of a control step (u held) the Jacobians compose
        exactly: ``F = A_(k-1) ... A_1 A_0``, ``B = sum_j A_(k-1) ... A_(j+1) B_j``.
        Shapes: (4,), (4, 4), (4, 1).
        """
        return self.transition_unchecked(_state(x), check_control(u))

    def transition_unchecked(
        self, x: np.ndarray, u: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`transition` without the argument checks (the EKF's inner loop)."""
        d = self._load(x, u)
        A_k, B_k = self._A_k, self._B_k
        nx = A_k.shape[0]
        F = np.eye(nx)
        B = np.zeros((nx, self.model.nu))
        for _ in range(self.frame_skip):
            mujoco.mjd_transitionFD(self.model, d, self.eps, True, A_k, B_k, None, None)
            # F <- A_j F,  B <- A_j B + B_j
            F = A_k @ F
            B = A_k @ B + B_k
            mujoco.mj_step(self.model, d)
        idx = self.state_indices
        return self._state_of(d), F[np.ix_(idx, idx)], B[idx][:, [self.actuator_id]]

    def jacobians(self, x: np.ndarray, u: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F, B) = (df/dx, df/du)`` at (x, u), shapes (4, 4) and (4, 1)."""
        _, F, B = self.transition(x, u)
        return F, B

    def h(self, x: np.ndarray) -> np.ndarray:
        """``z = h(x) = H x``, the noise-free measurement, shape (m,)."""
        return self.H @ np.asarray(x, dtype=float)

    # -- noise ---------------------------------------------------------------------------
    def process_noise(self, sigma_force: float = DEFAULT_SIGMA_FORCE) -> np.ndarray:
        """``Q = G G^T sigma_force^2``, shape (4, 4): the discrete process noise covariance of
        a force ``w ~ N(0, sigma_force^2)`` newtons on the cart, held over the control step
        (rank 1: the disturbance has one direction)."""
        sigma_force = _nonnegative("sigma_force", sigma_force)
        # Q = G G^T sigma^2
        return sigma_force**2 * (self.G @ self.G.T)

    def initial_belief(self, reset_noise: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(x0, P0)`` matching the env's reset: zero mean, each state variable uniform on
        ``[-s, s]`` (variance ``s^2 / 3``); ``s`` defaults to the env's reset noise scale."""
        s = self.env.reset_noise_scale if reset_noise is None else reset_noise
        s = _nonnegative("reset_noise", s)
        if s == 0:
            raise ValueError("reset_noise must be > 0 for a positive definite P0")
        return np.zeros(self.n), np.eye(self.n) * s**2 / 3.0

    def apply_force(self, data: mujoco.MjData, force: float) -> None:
        """Push the cart with ``force`` newtons (``data.qfrc_applied`` of the slider); the
        force stays until changed, so set it before every step."""
        data.qfrc_applied[self.dof_addresses[0]] = force


# -- simulation ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Trajectories:
    """Monte Carlo runs of the cart-pole with a force disturbance and noisy sensors.

    Shapes (R runs, T steps, m readings): states (R, T+1, 4), the true state after reset
    and after each step (theta not wrapped); controls (R, T), ``u[t]`` applied from t to
    t+1 (already clipped to [-1, 1]); forces (R, T), the disturbance in newtons over the
    same step; readings (R, T+1, m), the noisy sensor readings at each state (NaN where
    dropped out); readings_true (R, T+1, m).
    """

    states: np.ndarray
    controls: np.ndarray
    forces: np.ndarray
    readings: np.ndarray
    readings_true: np.ndarray
    names: tuple[str, ...]
    dt: float

    @property
    def runs(self) -> int:
        return self.states.shape[0]

    @property
    def steps(self) -> int:
        return self.controls.shape[1]


def simulate(
    models: CartPoleModels,
    sensors: SensorModel,
    runs: int,
    steps: int,
    *,
    sigma_force: float = DEFAULT_SIGMA_FORCE,
    reset_noise: float | None = None,
    controller: Controller | None = None,
    observer: Observer | None = None,
    seed: int = 0,
) -> Trajectories:
    """Simulate ``runs`` episodes of ``steps`` control steps on MuJoCo.

    Each run starts from the env's reset distribution (uniform on ``[-s, s]`` per state
    variable, ``s = reset_noise`` or the env's), is driven by ``controller`` (state ->
    control; default the LQR of :class:`robolab.controllers.LQRController` on the true
    state), pushed by a force ``N(0, sigma_force^2)`` N drawn every step, and read by a copy
    of ``sensors`` (the caller's generator is not advanced). One ``seed`` fixes everything.

    With an ``observer`` (an estimator of :mod:`robolab.estimation.filters`, or anything with
    ``reset(x0, P0)``, ``update(z)``, ``predict(u)`` and ``x``) the controller acts on its
    estimate instead of the true state (certainty equivalence, e.g. LQR on a Kalman
    filter's estimate: LQG), started from :meth:`CartPoleModels.initial_belief`. Feedback on
    the true state makes the control a noise-free measurement of the state, which
    estimators that learn from data (:class:`robolab.estimation.filters.LinearMMSEWindow`) exploit
    and a Kalman filter, taking u as a known input, does not: compare estimators on a loop
    closed through an observer.

    The physics is the env's step (``frame_skip`` ``mj_step`` with the control held) on a
    private MjData, so the env itself is not touched.
    """
    runs = check_number("runs", runs, 1, integer=True)
    steps = check_number("steps", steps, 1, integer=True)
    sigma_force = _nonnegative("sigma_force", sigma_force)
    s = models.env.reset_noise_scale if reset_noise is None else reset_noise
    s = _nonnegative("reset_noise", s)
    if controller is None:
        controller = LQRController(models.env).control
    sim_seed, sensor_seed = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(sim_seed)
    sensors = sensors.copy(seed=sensor_seed)

    model, fs = models.model, models.frame_skip
    data = mujoco.MjData(model)
    (qx, qt), (vx, vt) = models.qpos_addresses, models.dof_addresses
    act, p = models.actuator_id, sensors.size
    states = np.empty((runs, steps + 1, 4))
    controls = np.empty((runs, steps))
    forces = rng.normal(0.0, sigma_force, size=(runs, steps)) if sigma_force > 0 else None
    if forces is None:
        forces = np.zeros((runs, steps))
    readings = np.empty((runs, steps + 1, p))
    readings_true = np.empty((runs, steps + 1, p))
    prior = models.initial_belief(s) if observer is not None else None
    for r in range(runs):
        mujoco.mj_resetData(model, data)
        x0 = rng.uniform(-s, s, size=4)
        data.qpos[qx], data.qpos[qt], data.qvel[vx], data.qvel[vt] = x0
        mujoco.mj_forward(model, data)
        for t in range(steps + 1):
            state = np.array((data.qpos[qx], data.qpos[qt], data.qvel[vx], data.qvel[vt]))
            states[r, t] = state
            readings_true[r, t] = sensors.read_true(data, forward=t > 0)
            readings[r, t] = sensors.read(data, forward=False)
            if observer is not None:
                if t == 0:
                    observer.reset(*prior)
                else:
                    observer.predict(controls[r, t - 1])
                observer.update(readings[r, t])
            if t == steps:
                break
            u = controller(state if observer is None else observer.x)
            u = min(1.0, max(-1.0, float(u)))
            controls[r, t] = u
            data.ctrl[act] = u
            data.qfrc_applied[vx] = forces[r, t]
            mujoco.mj_step(model, data, nstep=fs)
    return Trajectories(
        states=states,
        controls=controls,
        forces=forces,
        readings=readings,
        readings_true=readings_true,
        names=sensors.names,
        dt=models.dt,
    )


# -- argument checks ----------------------------------------------------------------------
def _nonnegative(name: str, value: float) -> float:
    return check_number(name, value, 0)


def _state(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (4,):
        raise ValueError(
            f"the state must have shape (4,) [x, theta, x_dot, theta_dot], got {x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the state must be finite, got {x.tolist()}")
    return x


def check_control(u: float | np.ndarray, name: str = "the control") -> float:
    """``u`` as one finite float (the cart motor), or a ValueError that calls it ``name``."""
    arr = np.asarray(u, dtype=float)
    if arr.size != 1:
        raise ValueError(f"{name} must be one number (the cart motor), got shape {arr.shape}")
    value = float(arr.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value
