"""The MuJoCo plumbing every robolab environment shares.

An environment subclasses :class:`MujocoEnv` and writes ``_reset_model`` (set the initial
state with ``self.np_random``), ``_get_obs`` and ``step``. The base owns the model and data,
the control step (``frame_skip`` physics steps), physics-warning detection, action checks,
the episode order (no step before ``reset`` or after the episode ended), copying and
pickling, and rendering.

Copies (``pickle``, ``copy.deepcopy``) are rebuilt from the constructor's keyword arguments
(``self._init_kwargs``, which every env records) plus the simulation state
(``mj_getState(mjSTATE_INTEGRATION)`` and MuJoCo's warning counters) and the env's own
Python state (RNGs, episode counters, coverage). The compiled model is not pickled: that
keeps a pickled cart-pole at 3.4 KB instead of 11 MB (most of it the skybox texture), as
Gymnasium's MuJoCo envs pickle their constructor arguments. So edits made to ``env.model``
after construction are not carried into a copy. The renderer and viewer are not copied; a
copy opens its own on its first ``render()``.
"""

from __future__ import annotations

import operator
import os
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from robolab import render as _render
from robolab.checks import check_count

__all__ = [
    "MAX_FRAME_SKIP",
    "MujocoEnv",
    "ResetNeeded",
    "RENDER_MODES",
    "WARNING_NAMES",
    "check_frame_skip",
]

# Physics steps per env step: 1000 is 10 s of the 10 ms models between two observations;
# more is a typo that makes step() run for hours (frame_skip=10**9).
MAX_FRAME_SKIP = 1000


def check_frame_skip(frame_skip: Any) -> int:
    """``frame_skip`` as an int in [1, :data:`MAX_FRAME_SKIP`], else a ValueError saying so."""
    return check_count("frame_skip", frame_skip, MAX_FRAME_SKIP, what="physics steps per env step")



__all__ = [
    "MAX_FRAME_SKIP",
    "RENDER_MODES",
    "WARNING_NAMES",
    "MujocoEnv",
    "ResetNeeded",
    "check_frame_skip",
    "physics_state",
    "restore_physics",
]

RENDER_MODES = ("human", "rgb_array", "depth_array")
_NO_SENSORS = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
# MuJoCo's warning counters (mjData.warning), by index: INERTIA, CONTACTFULL, BADQACC, ...
WARNING_NAMES = {
    int(v): k.removeprefix("mjWARN_")
    for k, v in mujoco.mjtWarning.__members__.items()
    if k.startswith("mjWARN_")
}


class ResetNeeded(gym.error.ResetNeeded, RuntimeError):
    """``step()`` before ``reset()``, or after the episode ended (terminated or truncated by
    the env itself).

    Gymnasium raises :class:`gymnasium.error.ResetNeeded` for a step before reset through
    its order-enforcing wrapper; robolab's envs raise it unwrapped as well, and also after
    the end, where continuing would run a finished (or, after a physics warning, reset)
    simulation. It is a RuntimeError too, so the ``robolab`` command reports it in one line.
    """


STEP_BEFORE_RESET = "step() was called before reset(): call env.reset() first"


def episode_over(reason: str) -> ResetNeeded:
    """The error for a step after the episode ended (``reason``: "terminated", ...)."""
    return ResetNeeded(
        f"step() was called after the episode ended ({reason}): call env.reset() to start "
        "a new episode"
    )


def init_kwargs(arguments: dict[str, Any]) -> dict[str, Any]:
    """A constructor's arguments from its ``locals()`` (called first thing in ``__init__``)."""
    return {k: v for k, v in arguments.items() if k not in ("self", "__class__")}


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def warn_no_render_mode() -> None:
    """Gymnasium's warning for ``render()`` on an env made without a ``render_mode``."""
    gym.logger.warn(
        "render() was called without a render_mode; pass render_mode='rgb_array' when you "
        "make the env to get frames."
    )


_MJ_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


# What mj_step leaves computed at the start of its last substep, while mj_forward of the
# restored state computes it at the end: the sensors (a frame draws the rangefinders' rays
# from them) and the cameras and lights that follow a body. A copy takes them as they were read.
_AS_READ = ("sensordata", "cam_xpos", "cam_xmat", "light_xpos", "light_xdir")


def physics_state(model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
    """What a copy of ``data`` needs to go on exactly: MuJoCo's integration state (time,
    positions, velocities, controls, applied forces, warm start), its warning counters and
    the sensors, cameras and lights as the last step left them."""
    physics = np.empty(mujoco.mj_stateSize(model, _MJ_STATE))
    mujoco.mj_getState(model, data, physics, _MJ_STATE)
    return {
        "integration": physics,
        "warnings": data.warning.number.copy(),
        "warning_info": data.warning.lastinfo.copy(),
        "derived": {name: getattr(data, name).copy() for name in _AS_READ},
    }


def restore_physics(model: mujoco.MjModel, data: mujoco.MjData, state: dict[str, Any]) -> None:
    """Put :func:`physics_state`'s ``state`` into ``data`` (of the same model). mj_forward
    recomputes the derived quantities (positions, contacts) for readers and frames, and the
    sensors, cameras and lights are put back as they were read; it changes no state."""
    mujoco.mj_setState(model, data, state["integration"], _MJ_STATE)
    data.warning.number[:] = state["warnings"]
    data.warning.lastinfo[:] = state["warning_info"]
    mujoco.mj_forward(model, data)
    for name, value in state.get("derived", {}).items():
        getattr(data, name)[:] = value


class MujocoEnv(gym.Env):
    """Base class: a compiled MuJoCo model stepped ``frame_skip`` times per env step."""

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        frame_skip: int,
        render_mode: str | None,
        width: int,
        height: int,
        camera: str | int,
    ) -> None:
        frame_skip = check_frame_skip(frame_skip)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}"
            )
        # Checked here, not when the first frame is drawn, so a size that cannot be rendered
        # fails at once with the size message instead of as a GL error later.
        width, height = _render.check_frame_size(width, height)
        self.model = model
        self.data = mujoco.MjData(model)
        self.render_mode = render_mode
        self._frame_skip = frame_skip
        self._width, self._height = width, height
        self._camera = camera
        self._camera_id = _render.camera_id(model, camera)
        # "human" is listed only where a window can open, so tools that try every listed
        # mode (Gymnasium's env checker) test what works on this machine.
        modes = [m for m in RENDER_MODES if m != "human" or _has_display()]
        self.metadata = {
            **type(self).metadata,
            "render_modes": modes,
            "render_fps": int(round(1.0 / self.dt)),
        }
        self._bind_data()
        self._last_obs: np.ndarray | None = None
        # False while an episode runs; otherwise why step() must wait for reset().
        self._needs_reset: str | bool = "before reset"
        self._renderer: _render.FrameRenderer | None = None
        self._viewer: Any = None
        if render_mode == "human" and not _has_display():
            raise RuntimeError(
                "render_mode='human' opens a window and needs a display, and this machine has "
                "none. Use render_mode='rgb_array' and write a video instead "
                "('robolab render --env ID --out video.mp4')."
            )

    def _bind_data(self) -> None:
        # Views into MjData, resolved once: reading them per step costs nothing extra.
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._ctrl = self.data.ctrl
        self._warnings = self.data.warning.number
        self._no_warnings = bytes(self._warnings.nbytes)
        self._opt = self.model.opt  # a view: model.opt builds a new wrapper at every access

    def _swap_model(self, model: mujoco.MjModel) -> None:
        """Replace the model (an env that builds a new room per episode): new data, views
        into it, camera id and warning buffers; the renderer and viewer are closed, so the
        next ``render()`` opens them for the new model. A subclass re-resolves its own
        ids and views (its ``_DATA_VIEWS``) after calling this."""
        self.close()
        self.model = model
        self.data = mujoco.MjData(model)
        self._camera_id = _render.camera_id(model, self._camera)
        self._bind_data()

    # What __init__ rebuilds from the model and data and a copy must not take from the
    # original: views into MjData (a subclass adds its own) and the GL objects.
    _DATA_VIEWS: tuple[str, ...] = ("_qpos", "_qvel", "_ctrl", "_warnings", "_opt")
    _NOT_COPIED = ("model", "data", "_no_warnings", "_renderer", "_viewer")

    # -- copies and pickles -------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        if "_init_kwargs" not in self.__dict__:
            raise TypeError(f"{type(self).__name__} does not record its _init_kwargs")
        skip = set(self._NOT_COPIED) | set(self._DATA_VIEWS)
        state = {k: v for k, v in self.__dict__.items() if k not in skip}
        state["_mj_state"] = physics_state(self.model, self.data)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        physics = state.pop("_mj_state")
        # Rebuild the model, data and views exactly as the original was built ...
        type(self).__init__(self, **state["_init_kwargs"])
        # ... with the model the state belongs to (an env that changes rooms) ...
        self._restore_model(state)
        # ... then take over its Python state (RNGs, spaces, episode counters, coverage) ...
        self.__dict__.update(state)
        # ... and its simulation state.
        restore_physics(self.model, self.data, physics)

    def _restore_model(self, state: dict[str, Any]) -> None:
        """Hook for ``__setstate__``: swap in the model the copied state was taken on, where
        it is not the one the constructor builds."""

    # -- time ---------------------------------------------------------------------------
    @property
    def frame_skip(self) -> int:
        """Physics steps per env step."""
        return self._frame_skip

    @property
    def dt(self) -> float:
        """Seconds of simulated time per env step."""
        return float(self.model.opt.timestep) * self._frame_skip

    # -- physics ------------------------------------------------------------------------
    # An env whose sensordata is read only after a control step may skip the sensors in its
    # first frame_skip - 1 physics steps: sensors do not feed back into the dynamics, so the
    # trajectory and the final sensordata are bit for bit those of mj_step(nstep=frame_skip).
    _sensors_last_step_only = False

    def _step_physics(self) -> str | None:
        """Advance one control step; return a description of any MuJoCo warning, else None.

        MuJoCo answers a diverging simulation by resetting the data and counting a warning,
        so the counters, not the state, tell that a step went wrong.
        """
        if self._sensors_last_step_only and self._frame_skip > 1:
            opt = self._opt
            flags = opt.disableflags
            opt.disableflags = flags | _NO_SENSORS
            try:
                mujoco.mj_step(self.model, self.data, nstep=self._frame_skip - 1)
            finally:
                opt.disableflags = flags
            mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, nstep=self._frame_skip)
        # Comparing bytes is about 5x cheaper than ndarray.any() on this tiny array.
        if self._warnings.tobytes() != self._no_warnings:
            return self._warning_text()
        return None

    def _warning_text(self) -> str:
        return "MuJoCo warning(s): " + ", ".join(
            f"{name} x{count}" for name, count in self.physics_warnings().items()
        )

    def physics_warnings(self) -> dict[str, int]:
        """Counts of MuJoCo warnings raised since the last reset, by name."""
        counts = self._warnings.tolist()
        return {name: counts[i] for i, name in WARNING_NAMES.items() if counts[i]}

    # -- actions ------------------------------------------------------------------------
    @staticmethod
    def _check_discrete(action: Any, n: int) -> int:
        try:
            index = operator.index(action)
        except TypeError:
            raise ValueError(
                f"expected an integer action in [0, {n - 1}], got {action!r} "
                f"({type(action).__name__})"
            ) from None
        if not 0 <= index < n:
            raise ValueError(f"expected an integer action in [0, {n - 1}], got {index}")
        return index

    @staticmethod
    def _check_box(action: Any, shape: tuple[int, ...]) -> np.ndarray:
        """A finite real action of the given shape, clipped to [-1, 1]."""
        try:
            a = np.asarray(action)
        except ValueError:  # a ragged nesting
            raise ValueError(f"expected a float action of shape {shape}, got {action!r}") from None
        # Real numbers only: a complex action would lose its imaginary part in the cast,
        # and bools, strings and objects are not forces.
        if a.dtype.kind not in "fiu":
            raise ValueError(
                f"expected a float action of shape {shape}, got {action!r} (dtype {a.dtype})"
            )
        a = a.astype(np.float64)
        if a.shape != shape:
            raise ValueError(f"expected an action of shape {shape}, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return np.clip(a, -1.0, 1.0)

    # -- episode ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._begin_episode()
        mujoco.mj_resetData(self.model, self.data)
        self._reset_model()
        mujoco.mj_forward(self.model, self.data)
        obs = self._get_obs()
        # What a step reports if MuJoCo diverges: the last finite observation.
        self._last_obs = obs
        self._needs_reset = False
        if self.render_mode == "human":
            self.render()
        return obs, self._reset_info()

    def _begin_episode(self) -> None:
        """Hook: called in ``reset`` after seeding, before the data is reset (a new room)."""

    def _reset_model(self) -> None:
        raise NotImplementedError

    def _get_obs(self) -> np.ndarray:
        raise NotImplementedError

    def _reset_info(self) -> dict[str, Any]:
        return {}

    # -- rendering ----------------------------------------------------------------------
    def _decorate_scene(self, scene: mujoco.MjvScene) -> None:
        """Hook: add geoms (trails, painted floor) to the scene before it is drawn."""

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode()
            return None
        if self.render_mode == "human":
            if self._viewer is None:
                import mujoco.viewer

                self._viewer = mujoco.viewer.launch_passive(self.model, self.data)
            self._viewer.sync()
            return None
        if self._renderer is None:
            self._renderer = _render.FrameRenderer(self.model, self._width, self._height)
        return self._renderer.render(
            self.data,
            self._camera_id,
            depth=self.render_mode == "depth_array",
            decorate=self._decorate_scene,
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
