"""A differential-drive cleaning robot in a walled room of tiles (continuous and macro actions)."""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import mujoco
import numpy as np
from gymnasium import spaces

from robolab import render as _render
from robolab.checks import check_number, check_rewards
from robolab.envs.base import STEP_BEFORE_RESET, MujocoEnv, ResetNeeded, episode_over, init_kwargs
from robolab.envs.room import CoverageGrid, RoomFrame, build_room, push_direction
from robolab.envs.tile_moves import (
    CARDINALS,
    KINEMATIC_BUMP_S,
    KINEMATIC_MOVE_S,
    KINEMATIC_REFUSE_S,
    PUSH_S,
    TILE_MOVES,
    TileMove,
    bumper_blocked_towards,
    clamp,
    kinematic_move,
    tile_target,
)
from robolab.generate import LayoutSource
from robolab.generate import room_params as room_params_of
from robolab.geometry import wrap_angle
from robolab.layouts import Layout, Tile

__all__ = [
    "draw_cleaned",
    "draw_trail",
    "ACTION_TYPES",
    "DEFAULT_REWARDS",
    "DYNAMICS",
    "MACROS",
    "RANGE_MAX",
    "TILE_MOVES",
    "CleanerEnv",
    "PoseEstimator",
]

ACTION_TYPES = ("continuous", "discrete", "tiles")
MACROS = ("forward", "turn_left", "turn_right")
DYNAMICS = ("mujoco", "kinematic")
# The tile moves' clock constants live with their controller (robolab.envs.tile_moves).
_KINEMATIC_MOVE_S = KINEMATIC_MOVE_S
_KINEMATIC_BUMP_S = KINEMATIC_BUMP_S
_KINEMATIC_REFUSE_S = KINEMATIC_REFUSE_S
_PUSH_S = PUSH_S
DEFAULT_REWARDS = {"clean": 1.0, "collision": -0.1, "time": -0.01, "complete": 10.0}
RANGE_MAX = 5.0  # m; a rangefinder that sees nothing reads this
FRAME_SKIP = 5  # physics steps of models/room.xml (10 ms) per 50 ms control step
ROBOT_RADIUS = 0.17  # m, the bumper of models/cleaner.xml (checked against it in the tests)
_CARDINALS = CARDINALS
# Upper bounds on the sizes, so a typo fails here instead of exhausting memory or time.
MAX_CELLS_PER_TILE = 64
MAX_RANGEFINDERS = 360
MAX_PATCH_SIZE = 101


_clamp = clamp


Pose = tuple[float, float, float]  # x (m), y (m), heading (rad) in the map frame


@runtime_checkable
class PoseEstimator(Protocol):
    """What :meth:`CleanerEnv.set_pose_estimator` takes: a localiser the robot runs itself.

    ``reset(env, start)`` is called at the end of every ``env.reset`` (the robot settled on
    its wheels) with ``start``, the pose the reset aims for (the entrance centre facing in,
    without the reset noise: what the robot knows); ``update(env)`` after every control
    step. Both return the believed pose ``(x, y, heading)``. The estimator reads what it
    needs from ``env`` (its sensors, ``env.data``) and must not change the simulation. It
    is copied and pickled with the env, so it keeps no reference to it. It may also have a
    ``sure`` attribute: while that is False (a belief still spread over the room, as a
    particle filter's that was not told the start) the robot's own coverage map is not
    swept, since the robot cannot know where it cleaned.
    """

    def reset(self, env: CleanerEnv, start: Pose) -> Pose: ...

    def update(self, env: CleanerEnv) -> Pose: ...


class CleanerEnv(MujocoEnv):
    """
    ## Description
    A round robot vacuum (``models/cleaner.xml``: radius 0.17 m, two driven wheels 0.23 m
    apart, top speed 0.4 m/s) in a room of square tiles built from a text layout
    (:mod:`robolab.layouts`) into ``models/room.xml`` with ``mujoco.MjSpec``: walls and
    no-entry tiles are solid boxes, push tiles are coloured floor patches that push the
    robot while its centre is over them. The robot starts on the entrance tile facing into the
    room and must clean (pass its footprint over: 0.5 m wide with its side brushes) ``coverage_goal`` of the
    free floor, and, with ``return_to_entrance``, end on the entrance again.

    Coverage is tracked on a grid of ``cells_per_tile``^2 cells per tile, swept along the
    path of the footprint (see :class:`robolab.envs.room.CoverageGrid`).

    ## Action Space
    ``action_type="continuous"`` (``robolab/Cleaner-v0``): ``Box(-1, 1, (2,), float32)``;
    values outside [-1, 1] are clipped.

    | Num | Action                 | Min | Max | MJCF name     | Unit                   |
    |-----|------------------------|-----|-----|---------------|------------------------|
    | 0   | left wheel speed       | -1  | 1   | `left_motor`  | x 11.4 rad/s (0.4 m/s) |
    | 1   | right wheel speed      | -1  | 1   | `right_motor` | x 11.4 rad/s           |

    ``action_type="discrete"`` (``robolab/CleanerDiscrete-v0``): ``Discrete(3)``, macro-actions
    run by a small closed-loop controller until done (or a time-out): 0 forward one tile to
    the centre of the next tile in the nearest cardinal direction, 1 turn left 90 degrees,
    2 turn right 90 degrees (in place, to the next cardinal heading).

    ``action_type="tiles"`` (``robolab/CleanerTiles-v0``): ``Discrete(4)``, tile moves 0 forward,
    1 left, 2 right, 3 back: drive to the centre of that neighbour tile, relative to the
    heading of the last move (turning in place first when it is more than 0.6 rad off, then at
    full speed with proportional steering; the move ends within 6 cm of the centre without
    braking, so straight moves flow into each other). A bumper contact towards the target (a
    wall, a no-entry tile) ends the move: the robot reverses to its tile's centre. A move off
    the map (out through the entrance) is refused: the robot turns to face it and stands for
    0.25 s. A push tile is reached anywhere on it. Straight on takes about 1.26-1.30 s, a
    quarter turn and on 1.77 s, a half turn and on 2.27 s (measured on empty-10x10). With
    ``dynamics="kinematic"`` the same moves run without physics (about 25x faster, for
    training): the robot is put on the target tile's centre, the footprint cleans the path
    between the centres and the clock advances by the MuJoCo durations above; a push tile
    cannot be left against its push (in MuJoCo the move times out), and moves on and off push
    tiles take their measured times. On the exact walks of seed-room-a and seed-office the twin's clock and return are
    MuJoCo's within 1 % (49.8 against 49.75 s, 219.4 against 221.2 s to 95 %, with 10 ms
    physics steps; 49.5 and 218.5 s in MuJoCo at 5 ms).

    ## Observation Space
    ``Box(-inf, inf, (8 + n + p*p,), float64)`` for ``n = rangefinders`` (default 8) and
    ``p = patch_size`` (default 7): 65 by default.

    | Num          | Observation                                          | Unit  |
    |--------------|------------------------------------------------------|-------|
    | 0, 1         | robot position x, y (map frame, origin bottom-left)  | m     |
    | 2, 3         | cos, sin of the heading (0 = facing +x, east)        | -     |
    | 4, 5         | forward and leftward body velocity                   | m/s   |
    | 6            | yaw rate                                             | rad/s |
    | 7 .. 6+n     | rangefinders `range_0..`, counter-clockwise from ahead, noisy | m (5 if nothing) |
    | 7+n .. 6+n+p*p | egocentric coverage patch, row-major, first row ahead: 1 cleaned, 0 dirty, -1 blocked | - |
    | 7+n+p*p      | fraction of the free floor cleaned                   | -     |

    ## Rewards
    Per step, each term in ``info``: ``reward_clean`` = ``rewards["clean"]`` x newly cleaned
    area in tiles; ``reward_collision`` = ``rewards["collision"]`` while the bumper touches a
    wall or obstacle; ``reward_time`` = ``rewards["time"]`` per control step;
    ``reward_complete`` = ``rewards["complete"]`` on the step that finishes the task.
    Defaults: clean 1.0, collision -0.1, time -0.01, complete 10.0. A macro-action's reward
    is the sum over the control steps it ran.

    ## Starting State
    On the entrance tile's centre, facing the free neighbour tile, with a uniform position
    noise of +-``reset_noise_scale`` m and heading noise of +-``reset_noise_scale`` rad.
    ``reset_noise_scale`` is at most ``tile_size / 2 - 0.17`` (0.08 m for 0.5 m tiles), so
    the robot (radius 0.17 m) starts on the entrance tile clear of the walls beside it.

    ## Episode End
    Termination: coverage >= ``coverage_goal`` (and, with ``return_to_entrance``, the robot's
    centre on the entrance tile). Truncation: registered (``Cleaner-v0`` 3000 control steps of
    0.05 s; ``CleanerDiscrete-v0`` 500 macro-actions; ``CleanerTiles-v0`` 1000 tile moves), or
    a MuJoCo physics warning
    (``info["physics_warning"]``). A ``step`` before ``reset``, or after a step that
    returned ``terminated`` or (by a physics warning) ``truncated``, raises
    :class:`robolab.envs.base.ResetNeeded` (also without Gymnasium's wrappers).

    ## Arguments
    | Name                 | Type          | Default         | Meaning                                   |
    |----------------------|---------------|-----------------|-------------------------------------------|
    | `layout`             | str, Path, Layout | `"seed-room-a"` | built-in name, map text, file, Layout, or a generated room (below) |
    | `action_type`        | str           | `"continuous"`  | `"continuous"`, `"discrete"` (macros) or `"tiles"` |
    | `tile_size`          | float         | 0.5             | tile edge (m), in [0.4, 5]                |
    | `cells_per_tile`     | int           | 4               | coverage cells along a tile edge (1 to 64) |
    | `coverage_goal`      | float         | 0.95            | fraction of free floor to clean, in (0, 1] |
    | `return_to_entrance` | bool          | False           | also end on the entrance tile             |
    | `push_force`         | float         | 30.0            | N applied on push tiles, >= 0             |
    | `sensor_noise`       | float         | 1.0             | scale s on the MJCF rangefinder sigma: reading += s sigma N(0, 1); 0 is noise-free |
    | `rangefinders`       | int           | 8               | rangefinders in the ring (1 to 360)       |
    | `patch_size`         | int           | 7               | coverage patch edge (cells, odd, 1 to 101) |
    | `rewards`            | dict          | see Rewards     | reward weights to override (finite numbers) |
    | `frame_skip`         | int           | 5               | physics steps (0.01 s) per control step   |
    | `reset_noise_scale`  | float         | 0.02            | start pose noise (see Starting State)     |
    | `dynamics`           | str           | `"mujoco"`      | `"kinematic"`: tile moves without physics  |
    | `render_mode`, `width`, `height`, `camera` |   | None, 640, 480, `"top"` | as the cart-pole; cameras `top`, `chase` |
    | `room_params`        | dict          | None            | generated rooms: overrides of :class:`robolab.generate.RoomParams` (e.g. `{"max_size": 16}`); a fixed layout uses none |

    ``layout="random"`` (size drawn) or ``"random-WxH"`` (W x H interior tiles) draws a new
    room (:mod:`robolab.generate`) from the env's ``np_random`` at every ``reset``, so the
    seed fixes the sequence of rooms; the model, coverage grid and renderer are rebuilt for
    it (16 CPU ms a reset, under 1 % of a 3000-step episode: `benchmarks/generate.py --only reset`).
    ``"random-WxH@SEED"`` is one fixed generated room. The observation does not depend on
    the room.

    ``info`` also has ``coverage``, ``collisions`` (contacts begun), ``distance`` (m
    travelled), ``tile``, ``heading`` (cardinal index 0 east, 1 north, 2 west, 3 south) and
    ``layout`` (the room's name; a generated room's name, ``random@SEED``, regenerates it).

    ``pickle`` and ``copy.deepcopy`` give an independent env in the same state that steps
    exactly as the original (see :mod:`robolab.envs.base`).

    ## Pose estimate (a robot without a true pose)
    With tile moves in MuJoCo, :meth:`set_pose_estimator` installs a localiser
    (:class:`PoseEstimator`; :class:`robolab.estimation.observe.TilePoseEstimate` plugs robolab's
    EKF, UKF or dead reckoning in) that runs every control step. The robot then acts on its
    belief: the tile-move controller steers to where it believes the target centre is (so
    it really ends off by the estimate's error), the tile it moves from is the one it
    believes it is on, and a bumper contact (a body-fixed switch) is towards the target if
    it is so in the believed frame. It keeps its own coverage grid
    (``coverage_believed``), swept by the footprint at the believed poses, and the
    observation shows the believed pose, coverage patch and fraction (``CleanerMapsEnv``:
    its maps, drawn at the believed pose). The floor is cleaned by the true footprint: the
    reward, ``info["coverage"]`` and the episode end stay the truth's. ``info`` adds
    ``pose_true``, ``pose_believed`` (``(x, y, heading)``), ``position_error`` (m),
    ``heading_error`` (rad, believed minus true) and ``coverage_believed``. Yaw rates
    (the observation's velocities, the refused move's stop test) stay the simulator's: the
    gyro measures them within its noise.

    ## Version History
    * v0: initial version.
    """

    metadata = {**MujocoEnv.metadata, "render_fps": 20}
    # The rangefinder rays are about a third of the physics time, and sensordata is read
    # only after a control step: compute the sensors in its last physics step only.
    _sensors_last_step_only = True
    _DATA_VIEWS = (*MujocoEnv._DATA_VIEWS, "_xfrc", "_sensordata")
    # The reward terms in ``info``; they add up to the reward.
    _REWARD_TERMS: tuple[str, ...] = (
        "reward_clean",
        "reward_collision",
        "reward_time",
        "reward_complete",
    )

    def __init__(
        self,
        layout: str | Path | Layout = "seed-room-a",
        action_type: str = "continuous",
        tile_size: float = 0.5,
        cells_per_tile: int = 4,
        coverage_goal: float = 0.95,
        return_to_entrance: bool = False,
        push_force: float = 30.0,
        sensor_noise: float = 1.0,
        rangefinders: int = 8,
        patch_size: int = 7,
        rewards: dict[str, float] | None = None,
        frame_skip: int = FRAME_SKIP,
        reset_noise_scale: float = 0.02,
        dynamics: str = "mujoco",
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str | int = "top",
        room_params: dict[str, Any] | None = None,
    ) -> None:
        self._init_kwargs = init_kwargs(locals())
        if action_type not in ACTION_TYPES:
            raise ValueError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
        if dynamics == "kinematic" and action_type != "tiles":
            raise ValueError(
                "dynamics='kinematic' moves the robot from tile to tile: it needs "
                f"action_type='tiles', got action_type={action_type!r}"
            )
        try:
            tile_size = check_number("tile_size", tile_size, 0.4, 5.0)
        except ValueError as err:
            raise ValueError(f"{err} (m; the robot is 0.34 m wide)") from None
        cells_per_tile = check_number(
            "cells_per_tile", cells_per_tile, 1, MAX_CELLS_PER_TILE, integer=True
        )
        rangefinders = check_number("rangefinders", rangefinders, 1, MAX_RANGEFINDERS, integer=True)
        patch_size = check_number("patch_size", patch_size, 1, MAX_PATCH_SIZE, integer=True)
        if patch_size % 2 == 0:
            raise ValueError(
                f"patch_size must be odd so the robot sits in its centre cell, got {patch_size}"
            )
        coverage_goal = check_number("coverage_goal", coverage_goal, 0.0, 1.0, low_open=True)
        if not isinstance(return_to_entrance, (bool, np.bool_)):
            raise ValueError(
                f"return_to_entrance must be True or False, got {return_to_entrance!r}"
            )
        push_force = check_number("push_force", push_force, 0.0)
        sensor_noise = check_number("sensor_noise", sensor_noise, 0.0)
        weights = check_rewards(rewards, DEFAULT_REWARDS)
        # The start pose must keep the robot (radius 0.17 m) on the entrance tile, clear of
        # the walls on either side of it.
        noise_limit = round(tile_size / 2 - ROBOT_RADIUS, 9)  # 0.25 - 0.17 is 0.0799...
        try:
            reset_noise_scale = check_number(
                "reset_noise_scale", reset_noise_scale, 0.0, noise_limit
            )
        except ValueError as err:
            raise ValueError(
                f"{err} (m and rad: the robot must start on the entrance tile clear of its walls, "
                f"tile_size / 2 - robot radius {ROBOT_RADIUS} m)"
            ) from None

        # A fixed layout, or (random, random-WxH) a new generated room at every reset.
        # room_params shape generated rooms only: a run trained on them is evaluated on a
        # built-in layout with its settings, so a fixed layout takes them and uses none.
        params = None if room_params is None else room_params_of(room_params)
        self._layouts = LayoutSource.from_spec(layout, params)
        self.layout = self._layouts.default
        # A copy rebuilds from the resolved layout, not from a file that may have moved.
        self._init_kwargs["layout"] = self._layouts if self._layouts.is_random else self.layout
        self._tile_size = float(tile_size)
        self._rangefinders = rangefinders
        self._cells_per_tile = cells_per_tile
        self.frame = RoomFrame(self.layout, self._tile_size)
        model = build_room(self.layout, self._tile_size, rangefinders)
        super().__init__(
            model,
            frame_skip=frame_skip,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
        )
        self._action_type = action_type
        self._kinematic = dynamics == "kinematic"
        self._coverage_goal = coverage_goal
        self._return = bool(return_to_entrance)
        self._push_force = push_force
        self._sensor_noise = sensor_noise
        self._patch = patch_size
        self._rewards = weights
        self._reset_noise_scale = reset_noise_scale
        # set_pose_estimator: the robot's own localiser, its belief and its coverage grid.
        self._pose_estimator: PoseEstimator | None = None
        self._belief: Pose | None = None
        self.coverage_believed: CoverageGrid | None = None
        self._bind_room()

        if action_type == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        elif action_type == "tiles":
            self.action_space = spaces.Discrete(len(TILE_MOVES))
        else:
            self.action_space = spaces.Discrete(len(MACROS))
        obs_dim = 8 + rangefinders + patch_size * patch_size
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
        self.trail: deque[tuple[float, float]] = deque(maxlen=600)
        self._free_steps = 10**9
        self._collisions = 0
        self._distance = 0.0

    # -- the room ---------------------------------------------------------------------------
    def _bind_room(self) -> None:
        """Resolve the model's ids and views and build the coverage grid for ``self.layout``
        (in ``__init__`` and after every change of room)."""
        m = self.model
        self._robot = m.body("robot").id
        self._bumper = m.geom("body").id
        self._root_qpos = m.jnt_qposadr[m.joint("root").id]
        self._root_qvel = m.jnt_dofadr[m.joint("root").id]
        self._max_speed = float(m.actuator_ctrlrange[m.actuator("left_motor").id, 1])
        self._wheel_radius = float(m.geom_size[m.geom("left_wheel").id, 0])
        self._track = float(2 * abs(m.body("left_wheel").pos[1]))
        footprint = m.site("footprint").id
        self.coverage = CoverageGrid(
            self.frame, self._cells_per_tile, float(m.site_size[footprint, 0])
        )
        self._tile_area_cells = self._cells_per_tile**2
        self._range_adr = np.array(
            [m.sensor_adr[m.sensor(f"range_{i}").id] for i in range(self._rangefinders)]
        )
        self._range_sigma = np.array(
            [m.sensor_noise[m.sensor(f"range_{i}").id] for i in range(self._rangefinders)]
        )
        # reading += sensor_noise * sigma * N(0, 1): the scale folded in once, not per step.
        self._range_noise = self._sensor_noise * self._range_sigma
        self._xfrc = self.data.xfrc_applied[self._robot]
        self._xfrc[:3] = 0.0
        self._pushed = False  # whether _xfrc holds a push tile's force
        self._has_push_tiles = self.layout.has_push_tiles
        self._sensordata = self.data.sensordata
        adr = self._range_adr
        # The ring's readings are consecutive in sensordata: a slice copies them, cheaper
        # than indexing by an address array.
        contiguous = len(adr) > 0 and bool(np.all(np.diff(adr) == 1))
        self._range_slice = slice(int(adr[0]), int(adr[-1]) + 1) if contiguous else None
        if self._pose_estimator is not None:
            radius = self.coverage.radius
            self.coverage_believed = CoverageGrid(self.frame, self._cells_per_tile, radius)

    def _new_room(self, layout: Layout) -> None:
        """Build ``layout`` into a new model and make it the env's room."""
        self.layout = layout
        self.frame = RoomFrame(layout, self._tile_size)
        self._swap_model(build_room(layout, self._tile_size, self._rangefinders))
        self._bind_room()

    def _begin_episode(self) -> None:
        if self._layouts.is_random:
            self._new_room(self._layouts.sample(self.np_random))

    def _restore_model(self, state: dict[str, Any]) -> None:
        if state["layout"] != self.layout:
            self._new_room(state["layout"])

    @property
    def layout_source(self) -> LayoutSource:
        """Where the rooms come from (``is_random``: a new room at every reset)."""
        return self._layouts

    # -- read-only settings (dm_control-style accessors for other packages) ---------------
    @property
    def action_type(self) -> str:
        """``"continuous"`` (wheel speeds), ``"discrete"`` (macro-actions) or ``"tiles"``."""
        return self._action_type

    @property
    def reset_noise_scale(self) -> float:
        return self._reset_noise_scale

    @property
    def push_force(self) -> float:
        """The force (N) a push tile applies to the robot while its centre is over it."""
        return self._push_force

    @property
    def coverage_goal(self) -> float:
        """The fraction of the free floor an episode must clean to end (terminated)."""
        return self._coverage_goal

    @property
    def sensor_noise(self) -> float:
        return self._sensor_noise

    @property
    def wheel_radius(self) -> float:
        """Wheel radius [m], from the ``left_wheel`` geom."""
        return self._wheel_radius

    @property
    def track(self) -> float:
        """Distance between the wheels' contact points [m], from the wheel bodies."""
        return self._track

    @property
    def max_wheel_speed(self) -> float:
        """The motors' control limit [rad/s] that an action of 1 commands."""
        return self._max_speed

    @property
    def patch_size(self) -> int:
        """Edge of the egocentric coverage patch in the observation (cells, odd)."""
        return self._patch

    @property
    def range_sensor_names(self) -> tuple[str, ...]:
        """The rangefinders' MJCF names, in observation order."""
        return tuple(f"range_{i}" for i in range(len(self._range_adr)))

    @property
    def range_addresses(self) -> np.ndarray:
        """The rangefinders' addresses in ``sensordata`` (a copy)."""
        return self._range_adr.copy()

    @property
    def range_sigma(self) -> np.ndarray:
        """The rangefinders' noise standard deviations [m] from the MJCF (a copy)."""
        return self._range_sigma.copy()

    @property
    def move_tile(self) -> Tile:
        """``action_type="tiles"``: the tile the robot moves from, by the moves it made."""
        return self._move_tile

    @property
    def move_heading(self) -> int:
        """``action_type="tiles"``: the cardinal heading (0 east, 1 north, 2 west, 3 south)
        the tile moves are relative to: the direction of the last move."""
        return self._move_heading

    # -- the robot's own pose estimate ------------------------------------------------------
    @property
    def pose_estimator(self) -> PoseEstimator | None:
        """The installed :class:`PoseEstimator`, or None (the robot knows its true pose)."""
        return self._pose_estimator

    def set_pose_estimator(self, estimator: PoseEstimator | None) -> None:
        """Make the robot act on ``estimator``'s pose instead of the truth (None: the truth
        again); see the class docstring (Pose estimate). Takes effect at the next
        ``reset``, which the next ``step`` requires."""
        if estimator is not None:
            if self._action_type != "tiles":
                raise ValueError(
                    "set_pose_estimator needs action_type='tiles' (the controller steers by the "
                    f"estimate), got action_type={self._action_type!r}; for the continuous "
                    "cleaner use the wrapper robolab.estimation.observe.CleanerPoseEstimate"
                )
            if self._kinematic:
                raise ValueError(
                    "dynamics='kinematic' has no pose estimate: it puts the robot on tile "
                    "centres without sensors to localise from; use dynamics='mujoco'"
                )
            if not isinstance(estimator, PoseEstimator):
                raise ValueError(
                    f"a pose estimator has reset(env, start) and update(env) methods; "
                    f"{type(estimator).__name__} has not"
                )
        self._pose_estimator = estimator
        self._belief = None
        self.coverage_believed = (
            None
            if estimator is None
            else CoverageGrid(self.frame, self._cells_per_tile, self.coverage.radius)
        )
        self._needs_reset = "before reset"

    def believed_pose(self) -> Pose:
        """The pose the robot acts on: its estimator's (x, y, heading), else the true pose."""
        if self._belief is not None:
            return self._belief
        x, y = self.robot_position()
        return x, y, self.robot_heading()

    def _set_belief(self, pose: Any) -> None:
        try:
            x, y, h = (float(v) for v in pose)
        except (TypeError, ValueError):
            raise ValueError(
                f"{type(self._pose_estimator).__name__} must return a pose (x, y, heading), "
                f"got {pose!r}"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(h)):
            raise ValueError(
                f"{type(self._pose_estimator).__name__} returned a non-finite pose {pose!r}"
            )
        self._belief = (x, y, h)

    def _observed_coverage(self) -> CoverageGrid:
        """The coverage grid the robot knows: its believed one with an estimator."""
        return self.coverage if self.coverage_believed is None else self.coverage_believed

    # -- accessors ----------------------------------------------------------------------
    def robot_position(self) -> tuple[float, float]:
        q = self._qpos
        return float(q[self._root_qpos]), float(q[self._root_qpos + 1])

    def robot_heading(self) -> float:
        """Yaw in radians, 0 facing +x (east), counter-clockwise positive."""
        # tolist(): Python floats, several times faster than NumPy scalars in this arithmetic.
        w, x, y, z = self._qpos[self._root_qpos + 3 : self._root_qpos + 7].tolist()
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    def robot_tile(self) -> Tile:
        return self.frame.tile_at(*self.robot_position())

    def heading_index(self) -> int:
        """The nearest cardinal heading: 0 east, 1 north, 2 west, 3 south."""
        return int(round(self.robot_heading() / (math.pi / 2))) % 4

    def body_velocity(self) -> tuple[float, float, float]:
        """Forward and leftward speed (m/s) and yaw rate (rad/s)."""
        v = self._qvel[self._root_qvel : self._root_qvel + 6]
        h = self.robot_heading()
        return (
            float(v[0] * math.cos(h) + v[1] * math.sin(h)),
            float(-v[0] * math.sin(h) + v[1] * math.cos(h)),
            float(v[5]),
        )

    def rangefinder_readings(self) -> np.ndarray:
        """Noisy rangefinder distances (m) at the current pose.

        ``mj_step`` computes sensors before it integrates, so after a step ``sensordata``
        describes the pose one physics step (10 ms) earlier; the position-stage computations
        are redone here so the readings match the pose the observation reports.
        """
        # Kinematics is all the rays need (site and geom poses): mj_fwdPosition's collision
        # detection and constraint set would be thrown away by the next mj_step.
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_sensorPos(self.model, self.data)
        at = self._range_slice
        reading = (
            self._sensordata[at].copy() if at is not None else self._sensordata[self._range_adr]
        )
        reading[reading < 0] = RANGE_MAX  # MuJoCo's -1: no surface within range
        if self._sensor_noise > 0:
            reading += self._range_noise * self.np_random.standard_normal(len(reading))
        np.maximum(reading, 0.0, out=reading)
        return np.minimum(reading, RANGE_MAX, out=reading)

    def set_pose(self, x: float, y: float, heading: float) -> None:
        """Place the robot at rest at (x, y) facing ``heading``; coverage is not changed."""
        self._place(x, y, heading)
        mujoco.mj_forward(self.model, self.data)

    def _place(self, x: float, y: float, heading: float) -> None:
        """Write the pose at rest into qpos and qvel, nothing derived (no mj_forward)."""
        q = self._root_qpos
        self._qpos[q : q + 3] = (x, y, 0.0)
        self._qpos[q + 3 : q + 7] = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))
        self._qvel[:] = 0.0

    # -- MujocoEnv ----------------------------------------------------------------------
    def _reset_model(self) -> None:
        entrance = self.layout.entrance
        inside = self.layout.neighbours(entrance)
        dr, dc = (inside[0][0] - entrance[0], inside[0][1] - entrance[1]) if inside else (-1, 0)
        heading = math.atan2(-dr, dc)
        x, y = self.frame.center(entrance)
        s = self._reset_noise_scale
        nx, ny, nh = self.np_random.uniform(-s, s, size=3)
        self.set_pose(x + nx, y + ny, heading + nh)
        # Let the robot settle on its wheels.
        self._ctrl[:] = 0.0
        mujoco.mj_step(self.model, self.data, nstep=20)
        self.data.time = 0.0
        self.coverage.reset()
        px, py = self.robot_position()
        self.coverage.sweep(px, py, px, py)
        self.trail.clear()
        self.trail.append((px, py))
        self._free_steps = 10**9
        self._collisions = 0
        self._distance = 0.0
        # action_type="tiles": the tile the robot is on and its heading, by the moves made.
        self._move_tile = entrance
        self._move_heading = int(round(heading / (math.pi / 2))) % 4
        self._move_blocked = False  # the last tile move did not reach its tile
        self._belief = None
        if self._pose_estimator is not None:
            self._set_belief(self._pose_estimator.reset(self, (x, y, heading)))
            bx, by, _ = self._belief
            grid = self._observed_coverage()
            grid.reset()
            if getattr(self._pose_estimator, "sure", True):
                grid.sweep(bx, by, bx, by)

    def _get_obs(self) -> np.ndarray:
        x, y = self.robot_position()
        h = self.robot_heading()
        # body_velocity() inlined: the heading is computed once per observation.
        ch, sh = math.cos(h), math.sin(h)
        v = self._qvel[self._root_qvel : self._root_qvel + 6]
        vx, vy = float(v[0]), float(v[1])
        fwd, left = vx * ch + vy * sh, -vx * sh + vy * ch
        grid = self._observed_coverage()
        if self._belief is not None:  # the pose and the patch as the robot believes them
            x, y, h = self._belief
            ch, sh = math.cos(h), math.sin(h)
        return np.concatenate(
            (
                (x, y, ch, sh, fwd, left, float(v[5])),
                self.rangefinder_readings(),
                grid.patch(x, y, h, self._patch).ravel(),
                (grid.fraction,),
            )
        )

    def _reset_info(self) -> dict[str, Any]:
        return self._info({})

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        info = {
            **terms,
            "coverage": self.coverage.fraction,
            "collisions": self._collisions,
            "distance": self._distance,
            "tile": self.robot_tile(),
            "heading": self.heading_index(),
            "layout": self.layout.name,
        }
        if self._belief is not None and self.coverage_believed is not None:
            x, y = self.robot_position()
            h = self.robot_heading()
            bx, by, bh = self._belief
            info.update(
                pose_true=(x, y, h),
                pose_believed=self._belief,
                position_error=math.hypot(bx - x, by - y),
                heading_error=wrap_angle(bh - h),
                coverage_believed=self.coverage_believed.fraction,
            )
        return info

    # -- one control step ------------------------------------------------------------------
    def _control_step(self, left: float, right: float, terms: dict[str, float]) -> str | None:
        """Run one control step with wheel speed commands in [-1, 1]; add to the reward terms."""
        q = self._root_qpos
        x0, y0 = self._qpos[q : q + 2].tolist()
        self._ctrl[0], self._ctrl[1] = left * self._max_speed, right * self._max_speed
        # Only a room with push tiles looks the tile up (the force is cleared on leaving one).
        push = (
            push_direction(self.layout, self.frame.tile_at(x0, y0))
            if self._push_force and self._has_push_tiles
            else None
        )
        if push is not None:
            self._xfrc[:3] = (push[0] * self._push_force, push[1] * self._push_force, 0.0)
            self._pushed = True
        elif self._pushed:
            self._xfrc[:3] = 0.0
            self._pushed = False
        warning = self._step_physics()
        if warning is not None:
            return warning
        x1, y1 = self._qpos[q : q + 2].tolist()
        self._sweep(x0, y0, x1, y1, terms)
        # The few contacts' geoms as a list: ``in`` on MuJoCo's array costs a NumPy compare.
        touching = self._bumper in self.data.contact.geom.ravel().tolist()
        # A collision is a contact that begins after at least 0.25 s without one, so a
        # bumper rattling against a wall counts once.
        if touching:
            if self._free_steps * self.dt >= 0.25:
                self._collisions += 1
            self._free_steps = 0
        else:
            self._free_steps += 1
        terms["reward_collision"] += self._rewards["collision"] * touching
        terms["reward_time"] += self._rewards["time"]
        if self._pose_estimator is not None and self.coverage_believed is not None:
            assert self._belief is not None, "a pose estimator is reset with the env"
            bx0, by0, _ = self._belief
            self._set_belief(self._pose_estimator.update(self))
            bx1, by1, _ = self._belief
            if getattr(self._pose_estimator, "sure", True):
                self.coverage_believed.sweep(bx0, by0, bx1, by1)
        return None

    def _sweep(self, x0: float, y0: float, x1: float, y1: float, terms: dict[str, float]) -> int:
        """Clean along the footprint's path from (x0, y0) to (x1, y1): coverage, distance,
        trail and ``reward_clean``; the number of cells newly cleaned."""
        self._distance += math.hypot(x1 - x0, y1 - y0)
        new = self.coverage.sweep(x0, y0, x1, y1)
        if (
            len(self.trail) == 0
            or math.hypot(x1 - self.trail[-1][0], y1 - self.trail[-1][1]) > 0.03
        ):
            self.trail.append((x1, y1))
        terms["reward_clean"] += self._rewards["clean"] * new / self._tile_area_cells
        return new

    def _task_done(self) -> bool:
        if self.coverage.fraction < self._coverage_goal:
            return False
        return not self._return or self.robot_tile() == self.layout.entrance

    def _wheel_action(self, action: Any) -> tuple[float, float]:
        """A continuous action as two wheel commands in [-1, 1] (``_check_box``'s checks)."""
        # The common case, a float array of shape (2,), without _check_box's NumPy calls
        # (a fifth of the step's Python time): the same numbers, clipped the same way.
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            left, right = action.tolist()
            if math.isfinite(left) and math.isfinite(right):
                return _clamp(left, -1.0, 1.0), _clamp(right, -1.0, 1.0)
        a = self._check_box(action, (2,))
        return float(a[0]), float(a[1])

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise (
                ResetNeeded(STEP_BEFORE_RESET)
                if self._needs_reset == "before reset"
                else episode_over(str(self._needs_reset))
            )
        terms = dict.fromkeys(self._REWARD_TERMS, 0.0)
        if self._action_type == "continuous":
            warning = self._control_step(*self._wheel_action(action), terms)
        elif self._action_type == "tiles":
            move = self._check_discrete(action, len(TILE_MOVES))
            if self._kinematic:
                self._kinematic_move(move, terms)
                warning = None
            else:
                warning = self._run_tile_move(move, terms)
        else:
            warning = self._run_macro(self._check_discrete(action, len(MACROS)), terms)
        terminated = False
        if warning is None and self._task_done():
            terms["reward_complete"] = self._rewards["complete"]
            terminated = True
            self._needs_reset = "terminated"
        reward = sum(terms.values())
        info = self._info(terms)
        truncated = False
        if warning is not None:
            # MuJoCo has reset the data: the last finite observation, no reward, episode over.
            assert self._last_obs is not None
            obs, reward, truncated = self._last_obs.copy(), 0.0, True
            info.update({k: 0.0 for k in terms})
            info["physics_warning"] = warning
            self._needs_reset = "truncated: physics warning"
        else:
            obs = self._get_obs()
            self._last_obs = obs
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    # -- macro-actions (CleanerDiscrete) --------------------------------------------------
    def wheel_speeds(self, v: float, w: float) -> tuple[float, float]:
        """Wheel commands in [-1, 1] for forward speed v (m/s) and yaw rate w (rad/s)."""
        scale = self._wheel_radius * self._max_speed
        left = (v - w * self._track / 2) / scale
        right = (v + w * self._track / 2) / scale
        peak = max(1.0, abs(left), abs(right))
        return left / peak, right / peak

    def _run_macro(self, macro: int, terms: dict[str, float]) -> str | None:
        heading_index = self.heading_index()
        if MACROS[macro] == "forward":
            target_heading = _CARDINALS[heading_index]
            dr, dc = ((0, 1), (-1, 0), (0, -1), (1, 0))[heading_index]
            r, c = self.robot_tile()
            tx, ty = self.frame.center((r + dr, c + dc))
            limit = 3.0
        else:
            turn = 1 if MACROS[macro] == "turn_left" else -1
            target_heading = _CARDINALS[(heading_index + turn) % 4]
            tx = ty = None
            limit = 2.5
        steps = max(1, int(limit / self.dt))
        for _ in range(steps):
            x, y = self.robot_position()
            h = self.robot_heading()
            if tx is None:
                err = wrap_angle(target_heading - h)
                if abs(err) < math.radians(2.0) and abs(self.body_velocity()[2]) < 0.2:
                    break
                v, w = 0.0, _clamp(4.0 * err, -3.0, 3.0)
            else:
                ex, ey = tx - x, ty - y
                along = ex * math.cos(target_heading) + ey * math.sin(target_heading)
                if along < 0.01:
                    break
                aim = math.atan2(ey, ex) if along > 0.05 else target_heading
                err = wrap_angle(aim - h)
                v = _clamp(2.0 * along, 0.05, 0.4) * max(0.0, math.cos(err))
                w = _clamp(5.0 * err, -3.0, 3.0)
            warning = self._control_step(*self.wheel_speeds(v, w), terms)
            if warning is not None:
                return warning
        # Come to rest so the next macro starts from standstill.
        for _ in range(3):
            warning = self._control_step(0.0, 0.0, terms)
            if warning is not None:
                return warning
        return None

    # -- tile moves (action_type="tiles"): the controller is robolab.envs.tile_moves' --------
    def _tile_target(self, move: int) -> tuple[Tile, int]:
        """The tile ``TILE_MOVES[move]`` leads to and the cardinal heading it faces."""
        return tile_target(self._move_tile, self._move_heading, move)

    def _on_map(self, tile: Tile) -> bool:
        return 0 <= tile[0] < self.layout.height and 0 <= tile[1] < self.layout.width

    def _run_tile_move(self, move: int, terms: dict[str, float]) -> str | None:
        """Drive to the centre of the neighbour tile ``TILE_MOVES[move]`` of the robot's
        heading with :class:`robolab.envs.tile_moves.TileMove` (turn in place while the
        target is more than 0.6 rad off, otherwise full speed with proportional steering;
        done within 6 cm of the centre without braking; on a bumper contact towards the
        target reverse to the tile's centre; after 4 s in any case). A target off the map
        (out through the entrance) is refused: the robot turns to face it and waits 0.25 s."""
        bx, by, _ = self.believed_pose()
        actual = self.frame.tile_at(bx, by)
        if actual != self._move_tile and self.layout.is_free(actual):
            self._move_tile = actual  # pushed off its tile: move on from where it is
        target, heading = self._tile_target(move)
        self._move_heading = heading
        self._move_blocked = True
        controller = TileMove(
            self.frame, self._move_tile, target, heading, self.dt, refuse=not self._on_map(target)
        )
        yaw_rate = self._root_qvel + 5
        while True:
            x, y, h = self.believed_pose()
            command = controller.command(x, y, h, float(self._qvel[yaw_rate]))
            if command is None:
                break
            warning = self._control_step(*self.wheel_speeds(*command), terms)
            if warning is not None:
                return warning
            if (
                controller.driving
                and self._free_steps == 0
                and self._blocked_towards(*controller.target_center)
            ):
                controller.bump()
        if controller.reached:
            self._move_tile = target
            self._move_blocked = False
        return None

    def _blocked_towards(self, tx: float, ty: float) -> bool:
        """Whether the bumper touches something on the side of (tx, ty) (within 60 degrees
        of it): the way to the target is blocked, not just grazed while turning or pushed."""
        x, y = self.robot_position()
        if self._belief is None:
            aim = math.atan2(ty - y, tx - x)
        else:
            # The bumper is fixed to the body: the robot senses a contact's direction in its
            # body frame and compares it with the target's direction in its believed frame.
            bx, by, bh = self._belief
            aim = math.atan2(ty - by, tx - bx) - bh + self.robot_heading()
        return bumper_blocked_towards(self.data, self._bumper, x, y, aim)

    def _kinematic_move(self, move: int, terms: dict[str, float]) -> None:
        """``dynamics="kinematic"``: the tile move without physics, for fast training
        (:func:`robolab.envs.tile_moves.kinematic_move`). The robot is put on the target
        tile's centre facing the move's direction (moving on at 0.4 m/s, as the controller
        leaves it); the footprint cleans the straight path between the centres; the clock
        and the time reward advance by what the move takes in MuJoCo (``KINEMATIC_MOVE_S``).
        A move into a wall or a no-entry tile is a collision: the robot turns to face it and
        stays; one off the map is refused as in MuJoCo (no collision). Push tiles as
        measured in MuJoCo (``PUSH_S``): they take their own times, and the robot cannot
        leave one against its push."""
        target, heading = self._tile_target(move)
        self._move_heading = heading
        yaw = _CARDINALS[heading]
        x0, y0 = self.frame.center(self._move_tile)
        outcome = kinematic_move(self.layout, self._move_tile, move, target)
        if outcome.collision:
            self._collisions += 1
            terms["reward_collision"] += self._rewards["collision"]
        self._move_tile = outcome.tile
        self._move_blocked = not outcome.reached
        x1, y1 = self.frame.center(outcome.tile)
        # qpos and qvel only: the observation's rangefinder read-out runs the kinematics.
        self._place(x1, y1, yaw)
        speed = outcome.speed
        self._qvel[self._root_qvel : self._root_qvel + 2] = (
            speed * math.cos(yaw),
            speed * math.sin(yaw),
        )
        self._sweep(x0, y0, x1, y1, terms)
        steps = max(1, round(outcome.seconds / self.dt))
        self.data.time += steps * self.dt
        terms["reward_time"] += self._rewards["time"] * steps

    # -- rendering -------------------------------------------------------------------------
    def _decorate_scene(self, scene: mujoco.MjvScene) -> None:
        if draw_cleaned(scene, self.coverage):
            draw_trail(scene, list(self.trail), (1.0, 0.45, 0.1))


_CLEANED_PAINT = np.array([0.25, 0.6, 1.0, 0.45], dtype=np.float32)


def draw_cleaned(scene: mujoco.MjvScene, coverage: CoverageGrid) -> bool:
    """Add the cleaned floor of ``coverage`` to ``scene`` as flat translucent boxes; False
    when the scene ran out of geoms."""
    head = _render.camera_head(scene)
    for x0, x1, y0, y1 in coverage.cleaned_boxes():
        if not _render.add_decor(
            scene,
            mujoco.mjtGeom.mjGEOM_BOX,
            _CLEANED_PAINT,
            size=np.array([(x1 - x0) / 2, (y1 - y0) / 2, 0.001]),
            pos=np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.003]),
            head=head,
        ):
            return False
    return True


def draw_trail(
    scene: mujoco.MjvScene,
    points: list[tuple[float, float]],
    rgb: tuple[float, float, float],
    max_jump: float | None = None,
) -> bool:
    """Add a trail (x, y points) to ``scene`` as GL lines in colour ``rgb``, skipping segments
    longer than ``max_jump`` m; False when the scene ran out of geoms."""
    color = np.array([*rgb, 0.9], dtype=np.float32)
    head = _render.camera_head(scene)
    for (xa, ya), (xb, yb) in zip(points, points[1:], strict=False):
        if max_jump is not None and math.hypot(xb - xa, yb - ya) > max_jump:
            continue
        # GL lines, not capsules: a few hundred tessellated capsules cut the frame rate 8x.
        ends = (np.array([xa, ya, 0.006]), np.array([xb, yb, 0.006]))
        if not _render.add_decor(
            scene, mujoco.mjtGeom.mjGEOM_LINE, color, connect=(3.0, *ends), head=head
        ):
            return False
    return True
