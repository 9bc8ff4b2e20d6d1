"""Cart-pole on MuJoCo: balance (discrete or continuous force) and swing-up."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from robolab import assets
from robolab import render as _render
from robolab.checks import check_number
from robolab.envs.base import STEP_BEFORE_RESET, MujocoEnv, ResetNeeded, episode_over, init_kwargs
from robolab.geometry import TWO_PI, wrap_angle
from robolab.rewards import tolerance

__all__ = ["ACTION_TYPES", "TASKS", "TWO_PI", "CartPoleEnv", "wrap_angle"]

TASKS = ("balance", "swingup")
ACTION_TYPES = ("discrete", "continuous")
_INT_TYPES = frozenset((int, np.int64, np.int32, np.intp))
MAX_FORCE_LEVELS = 1001  # enough for any table; more is a typo (the levels are a list)
# TWO_PI and wrap_angle (robolab.geometry's) stay importable from here.


class CartPoleEnv(MujocoEnv):
    """
    ## Description
    A cart moves on a horizontal rail (``models/cartpole.xml``); a pole is hinged to it. One
    motor pushes the cart. In the ``balance`` task the pole starts near upright and must be
    kept there (the classic problem of Barto, Sutton and Anderson, 1983, with the same masses
    and lengths); in ``swingup`` it starts hanging and must be swung up and held, as in
    dm_control's ``cartpole.swingup``. The pole angle is 0 upright and positive when the pole
    leans towards +x.

    ## Action Space
    ``action_type="discrete"``: ``Discrete(force_levels)``; action ``i`` applies the force
    ``F_max * (-1 + 2 i / (force_levels - 1))`` (default 2 levels: push left, push right).

    ``action_type="continuous"``: ``Box(-1, 1, (1,), float32)``; values outside [-1, 1] are
    clipped.

    | Num | Action                     | Min | Max | MJCF name    | Unit                |
    |-----|----------------------------|-----|-----|--------------|---------------------|
    | 0   | force on the cart along x  | -1  | 1   | `cart_force` | x gear (10 N)       |

    ## Observation Space
    ``balance``: ``Box(-inf, inf, (4,), float64)``; ``swingup``: ``Box(-inf, inf, (5,))``,
    the angle given as its cosine and sine so that nothing jumps at the bottom.

    | Num (balance) | Num (swingup) | Observation               | MJCF name | Unit  |
    |---------------|---------------|---------------------------|-----------|-------|
    | 0             | 0             | cart position x           | `slider`  | m     |
    | 1             | -             | pole angle, in [-pi, pi)  | `hinge`   | rad   |
    | -             | 1             | cos(pole angle)           | `hinge`   | -     |
    | -             | 2             | sin(pole angle)           | `hinge`   | -     |
    | 2             | 3             | cart velocity             | `slider`  | m/s   |
    | 3             | 4             | pole angular velocity     | `hinge`   | rad/s |

    ## Rewards
    ``balance``: 1 for every step after which the episode goes on, 0 for the step that
    ends it (as Gymnasium's InvertedPendulum-v5); ``info["reward_alive"]``.

    ``swingup``: the product of four terms, each in [0, 1] and each in ``info``:
    ``reward_upright = (1 + cos theta) / 2``, ``reward_centered = (1 + tol(x, margin 2)) / 2``,
    ``reward_small_control = (4 + tol(u, margin 1, quadratic)) / 5``,
    ``reward_small_velocity = (1 + tol(theta_dot, margin 5)) / 2`` (``tol`` is
    :func:`robolab.rewards.tolerance`). A perfect episode scores 1000.

    ## Starting State
    ``balance``: every state variable uniform in ``[-reset_noise_scale, reset_noise_scale]``.
    ``swingup``: the same, with ``pi`` added to the angle (hanging). ``reset_noise_scale`` is
    at most ``min(angle_threshold, position_threshold)`` for ``balance`` (so no start is
    already terminal) and at most the rail's limit (3 m) for ``swingup``.

    ## Episode End
    Termination (``balance`` only): ``|theta| > angle_threshold`` or
    ``|x| > position_threshold`` (strict inequalities, tested by :meth:`is_terminal`).
    Truncation: 500 steps (balance) or 1000 steps (swingup), set at registration; also when
    MuJoCo reports a physics warning (``info["physics_warning"]`` says which), in which case the
    observation is the last finite one. A ``step`` before ``reset``, or after a step that
    returned ``terminated`` or (by a physics warning) ``truncated``, raises
    :class:`robolab.envs.base.ResetNeeded` (also without Gymnasium's wrappers); ``set_state``
    starts an episode from the state it sets.

    ## Arguments
    | Name                 | Type        | Default      | Meaning                                        |
    |----------------------|-------------|--------------|------------------------------------------------|
    | `task`               | str         | `"balance"`  | `"balance"` or `"swingup"`                     |
    | `action_type`        | str         | `"discrete"` | `"discrete"` or `"continuous"`                 |
    | `force_levels`       | int         | 2            | number of discrete forces, evenly spaced in [-F, F] (2 to 1001) |
    | `frame_skip`         | int         | 2            | physics steps (0.01 s) per env step            |
    | `reset_noise_scale`  | float       | 0.05         | half-width of the uniform initial-state noise (see Starting State) |
    | `angle_threshold`    | float       | 12 deg (rad) | balance termination angle, in (0, pi]          |
    | `position_threshold` | float       | 2.4          | balance termination cart position (m), > 0     |
    | `model`              | str, Path   | `"cartpole"` | MJCF name or path (same joint and actuator names) |
    | `render_mode`        | str or None | None         | `"rgb_array"`, `"depth_array"` or `"human"`    |
    | `width`, `height`    | int         | 640, 480     | frame size in pixels                           |
    | `camera`             | str or int  | `"fixed"`    | `"fixed"`, `"track"` (follows the cart) or an index |

    ``info`` of every step: the reward terms, and ``"state"``, the true
    ``[x, theta, x_dot, theta_dot]`` (theta wrapped to [-pi, pi)).

    ``pickle`` and ``copy.deepcopy`` give an independent env in the same state that steps
    exactly as the original (see :mod:`robolab.envs.base`).

    ## Version History
    * v0: initial version.
    """

    def __init__(
        self,
        task: str = "balance",
        action_type: str = "discrete",
        force_levels: int = 2,
        frame_skip: int = 2,
        reset_noise_scale: float = 0.05,
        angle_threshold: float = math.radians(12.0),
        position_threshold: float = 2.4,
        model: str | Path = "cartpole",
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str | int = "fixed",
    ) -> None:
        self._init_kwargs = init_kwargs(locals())
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {task!r}")
        if action_type not in ACTION_TYPES:
            raise ValueError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        force_levels = check_number("force_levels", force_levels, 2, MAX_FORCE_LEVELS, integer=True)
        angle_threshold = check_number(
            "angle_threshold", angle_threshold, 0.0, math.pi, low_open=True
        )
        position_threshold = check_number(
            "position_threshold", position_threshold, 0.0, low_open=True
        )
        mj_model = assets.load_model(model)
        for kind, name in (("joint", "slider"), ("joint", "hinge"), ("actuator", "cart_force")):
            try:
                getattr(mj_model, kind)(name)
            except KeyError:
                raise ValueError(f"model {model!r} has no {kind} named {name!r}") from None
        reset_noise_scale = self._check_reset_noise(
            reset_noise_scale, task, angle_threshold, position_threshold, mj_model
        )
        if not (isinstance(model, str) and "/" not in model and "\\" not in model):
            # A copy rebuilds from these arguments: a file path must not depend on the cwd.
            self._init_kwargs["model"] = assets.model_path(model)
        super().__init__(
            mj_model,
            frame_skip=frame_skip,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
        )
        self._task = task
        self._action_type = action_type
        self._reset_noise_scale = reset_noise_scale
        self._angle_threshold = angle_threshold
        self._position_threshold = position_threshold
        self._x_adr = mj_model.joint("slider").qposadr[0]
        self._theta_adr = mj_model.joint("hinge").qposadr[0]
        self._xd_adr = mj_model.joint("slider").dofadr[0]
        self._thetad_adr = mj_model.joint("hinge").dofadr[0]
        self._plain_layout = (
            mj_model.nq == 2
            and mj_model.nv == 2
            and (self._x_adr, self._theta_adr, self._xd_adr, self._thetad_adr) == (0, 1, 0, 1)
        )
        self._act = mj_model.actuator("cart_force").id
        self.max_force = float(mj_model.actuator_gear[self._act, 0])

        if action_type == "discrete":
            self._levels = np.linspace(-1.0, 1.0, force_levels).tolist()
            self._force_of = dict(enumerate(self._levels))
            self.action_space = spaces.Discrete(force_levels)
        else:
            self._levels = []
            self._force_of = {}
            self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        obs_dim = 4 if task == "balance" else 5
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)

    @staticmethod
    def _check_reset_noise(
        scale: Any, task: str, angle_threshold: float, position_threshold: float, model: Any
    ) -> float:
        """The reset noise half-width, bounded so that every start is a valid one: inside
        both termination limits for ``balance`` (else an episode could end before its first
        step), and on the rail for ``swingup`` (which has no termination)."""
        slider = model.joint("slider")
        rail = float(np.min(np.abs(slider.range))) if slider.limited[0] else math.inf
        if task == "balance":
            limit = min(angle_threshold, position_threshold)
            why = "the start must lie inside angle_threshold and position_threshold"
        else:
            limit = rail if math.isfinite(rail) else position_threshold
            why = "the cart must start on its rail"
        try:
            return float(check_number("reset_noise_scale", scale, 0.0, limit))
        except ValueError as err:
            raise ValueError(f"{err} ({why})") from None

    # -- read-only settings (dm_control-style accessors for other packages) ---------------
    @property
    def task(self) -> str:
        """``"balance"`` or ``"swingup"``."""
        return self._task

    @property
    def action_type(self) -> str:
        """``"discrete"`` or ``"continuous"``."""
        return self._action_type

    @property
    def force_levels(self) -> tuple[float, ...]:
        """The discrete actions' forces as fractions of ``max_force`` (empty if continuous)."""
        return tuple(self._levels)

    @property
    def reset_noise_scale(self) -> float:
        return self._reset_noise_scale

    @property
    def angle_threshold(self) -> float:
        """``|theta|`` [rad] beyond which a balance episode terminates."""
        return self._angle_threshold

    @property
    def position_threshold(self) -> float:
        """``|x|`` [m] beyond which an episode terminates."""
        return self._position_threshold

    @property
    def actuator_id(self) -> int:
        """MuJoCo id of the ``cart_force`` actuator."""
        return int(self._act)

    @property
    def state_addresses(self) -> tuple[int, int, int, int]:
        """Addresses of x and theta in ``qpos`` and of x_dot and theta_dot in ``qvel``."""
        return (int(self._x_adr), int(self._theta_adr), int(self._xd_adr), int(self._thetad_adr))

    # -- accessors ----------------------------------------------------------------------
    def cart_position(self) -> float:
        return float(self._qpos[self._x_adr])

    def pole_angle(self) -> float:
        """Pole angle in [-pi, pi), 0 upright."""
        return wrap_angle(float(self._qpos[self._theta_adr]))

    def state(self) -> np.ndarray:
        """The true state ``[x, theta, x_dot, theta_dot]``, theta wrapped to [-pi, pi)."""
        x, theta, xd, thetad = self._read_state()
        return np.array((x, wrap_angle(theta), xd, thetad))

    def _read_state(self) -> tuple[float, float, float, float]:
        if self._plain_layout:  # the shipped model: qpos = [x, theta], qvel = [x_dot, theta_dot]
            (x, theta), (xd, thetad) = self._qpos.tolist(), self._qvel.tolist()
            return x, theta, xd, thetad
        q, v = self._qpos, self._qvel
        return (
            float(q[self._x_adr]),
            float(q[self._theta_adr]),
            float(v[self._xd_adr]),
            float(v[self._thetad_adr]),
        )

    def set_state(self, state: np.ndarray) -> None:
        """Put the simulation in ``[x, theta, x_dot, theta_dot]`` (recomputes derived quantities).

        An episode continues (or starts) from there: ``step`` may follow without ``reset``.
        """
        import mujoco

        x, theta, xd, thetad = (float(s) for s in state)
        self._qpos[self._x_adr], self._qpos[self._theta_adr] = x, theta
        self._qvel[self._xd_adr], self._qvel[self._thetad_adr] = xd, thetad
        mujoco.mj_forward(self.model, self.data)
        self._last_obs = self._get_obs()
        self._needs_reset = False

    def show_estimate(self, state: np.ndarray | None) -> None:
        """Draw a translucent "ghost" cart-pole at ``state`` ([x, theta, ...]) in rendered
        frames, beside the true one (an estimator's belief); ``None`` removes it."""
        self._ghost = None if state is None else (float(state[0]), float(state[1]))

    def _decorate_scene(self, scene) -> None:
        import mujoco

        ghost = getattr(self, "_ghost", None)
        if ghost is None or scene.ngeom + 2 > scene.maxgeom:
            return
        x, theta = ghost
        cart_z = float(self.model.body("cart").pos[2])
        y = float(self.model.body("pole").pos[1]) - 0.05  # just in front of the true pole
        color = np.array([1.0, 0.2, 0.6, 0.55], dtype=np.float32)
        _render.add_decor(
            scene,
            mujoco.mjtGeom.mjGEOM_BOX,
            color,
            size=np.array([0.2, 0.02, 0.08]),
            pos=np.array([x, y, cart_z]),
        )
        tip = np.array([x + math.sin(theta), y, cart_z + math.cos(theta)])
        _render.add_decor(
            scene,
            mujoco.mjtGeom.mjGEOM_CAPSULE,
            color,
            connect=(0.02, np.array([x, y, cart_z]), tip),
        )

    def is_terminal(self, state: np.ndarray) -> bool:
        """Balance termination: ``|theta| > angle_threshold`` or ``|x| > position_threshold``."""
        return self._task == "balance" and self._beyond_limits(float(state[0]), float(state[1]))

    def _beyond_limits(self, x: float, theta: float) -> bool:
        # The one termination predicate, used by step() and is_terminal().
        return abs(theta) > self._angle_threshold or abs(x) > self._position_threshold

    # -- MujocoEnv ----------------------------------------------------------------------
    def _reset_model(self) -> None:
        s = self._reset_noise_scale
        noise = self.np_random.uniform(-s, s, size=4)
        if self._task == "swingup":
            noise[1] += math.pi
        self._qpos[self._x_adr], self._qpos[self._theta_adr] = noise[0], noise[1]
        self._qvel[self._xd_adr], self._qvel[self._thetad_adr] = noise[2], noise[3]

    def _get_obs(self) -> np.ndarray:
        self._last_state = self.state()
        return self._obs_of(self._last_state)

    def _obs_of(self, state: np.ndarray) -> np.ndarray:
        if self._task == "balance":
            return state.copy()
        x, theta, xd, thetad = state.tolist()
        return np.array((x, math.cos(theta), math.sin(theta), xd, thetad))

    def _reset_info(self) -> dict[str, Any]:
        return {"state": self._last_state.copy()}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise self._reset_error()
        if self._action_type == "discrete":
            # Fast path for plain integers (what agents pass); anything else is checked fully.
            u = self._force_of.get(action) if type(action) in _INT_TYPES else None
            if u is None:
                u = self._levels[self._check_discrete(action, len(self._levels))]
        else:
            u = float(self._check_box(action, (1,))[0])
        self._ctrl[self._act] = u
        warning = self._step_physics()

        if self._plain_layout:  # _read_state, inlined on the hot path
            (x, theta), (xd, thetad) = self._qpos.tolist(), self._qvel.tolist()
        else:
            x, theta, xd, thetad = self._read_state()
        # robolab.geometry.wrap_angle, inlined: the call would add ~2% to this step
        # (tests/robolab/test_cartpole.py checks that they agree).
        theta = (theta + math.pi) % TWO_PI - math.pi
        if theta >= math.pi:
            theta -= TWO_PI
        state = np.array((x, theta, xd, thetad))

        if self._task == "balance":
            obs = state.copy()
            terminated = self._beyond_limits(x, theta)
            reward = 0.0 if terminated else 1.0
            info: dict[str, Any] = {"reward_alive": reward, "state": state}
        else:
            obs = self._obs_of(state)
            terminated = False
            upright = (1.0 + math.cos(theta)) / 2.0
            centered = (1.0 + tolerance(x, margin=2.0)) / 2.0
            small_control = (
                4.0 + tolerance(u, margin=1.0, value_at_margin=0.0, sigmoid="quadratic")
            ) / 5.0
            small_velocity = (1.0 + tolerance(thetad, margin=5.0)) / 2.0
            reward = upright * centered * small_control * small_velocity
            info = {
                "reward_upright": upright,
                "reward_centered": centered,
                "reward_small_control": small_control,
                "reward_small_velocity": small_velocity,
                "state": state,
            }

        truncated = False
        if warning is not None:
            # MuJoCo has reset the data: report the last finite observation and state, no
            # reward, and end the episode.
            assert self._last_obs is not None
            obs, reward, terminated, truncated = self._last_obs.copy(), 0.0, False, True
            info = {k: 0.0 for k in info if k.startswith("reward_")}
            info["state"] = self._last_state.copy()
            info["physics_warning"] = warning
        else:
            self._last_obs, self._last_state = obs, state
        if terminated or truncated:
            self._needs_reset = "terminated" if terminated else "truncated: physics warning"
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _reset_error(self) -> ResetNeeded:
        if self._needs_reset == "before reset":
            return ResetNeeded(STEP_BEFORE_RESET)
        return episode_over(str(self._needs_reset))
