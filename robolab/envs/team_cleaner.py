"""A team of k MuJoCo cleaners in one room: a PettingZoo ``ParallelEnv``."""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from robolab import render as _render
from robolab.checks import MAX_EPISODE_STEPS, check_number, check_rewards
from robolab.envs.base import (
    WARNING_NAMES,
    MujocoEnv,
    ResetNeeded,
    check_frame_skip,
    init_kwargs,
    physics_state,
    restore_physics,
    warn_no_render_mode,
)
from robolab.envs.cleaner import (
    DEFAULT_REWARDS,
    FRAME_SKIP,
    MAX_CELLS_PER_TILE,
    MAX_PATCH_SIZE,
    MAX_RANGEFINDERS,
    RANGE_MAX,
    ROBOT_RADIUS,
    draw_cleaned,
    draw_trail,
)
from robolab.envs.room import CoverageGrid, RoomFrame, build_team_room, push_direction
from robolab.envs.team_robots import MAX_ROBOTS, ROBOT_COLORS, ContactCounter, TeamRobot
from robolab.generate import LayoutSource
from robolab.layouts import Layout, Tile

__all__ = ["MAX_ROBOTS", "ROBOT_COLORS", "TeamCleanerEnv"]

# A robot enters when no teammate's centre is this close to the entrance centre: two robot
# radii (0.34 m) and a margin, so the entering robot touches nobody.
ENTRY_CLEARANCE = 0.45
_NO_SENSORS = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
_TEAMMATE = 3  # forward offset, left offset, in the room (per teammate in the observation)


class TeamCleanerEnv(ParallelEnv):
    """
    ## Description
    ``robots`` (1 to 4) of ``robolab/Cleaner-v0``'s robots (``models/cleaner.xml``, attached to
    the room's MjSpec with the prefixes ``robot0/`` .. ``robot3/``) clean one room built from
    a layout together. The robots are solid to each other: a bumper-to-bumper contact is a
    collision for both (``infos[agent]["robot_collisions"]``). There is one coverage grid
    for the team, swept by every robot's footprint in agent order each control step, so a
    cell is counted (and rewarded) once, to the first robot that passes over it.

    Robots enter one after another from the entrance: at ``reset`` robot 0 stands on the
    entrance tile facing into the room and the others wait outside the map (parked beside
    it, out of every ray's reach); at each step the next waiting robot (in agent order) is
    placed on the entrance, facing in, as soon as no teammate's centre is within 0.45 m of
    the entrance centre. A waiting robot's actions are ignored and it shows as absent in
    its teammates' observations. With ``starts=`` every robot starts on its own tile at once.
    :meth:`leave` takes a robot standing on the entrance out of the room (a team follower
    whose walk ended there frees the entrance): its agent terminates at the next step.

    ## Agents
    ``robot_0`` .. ``robot_{k-1}``; every agent has the same spaces (parameter sharing
    through SuperSuit needs that).

    ## Action Space
    Per agent as ``robolab/Cleaner-v0``: ``Box(-1, 1, (2,), float32)``, left and right wheel
    speed (MJCF ``robot{i}/left_motor``, ``robot{i}/right_motor``, x 11.4 rad/s), clipped to
    [-1, 1]. An agent missing from the actions dict stands still.

    ## Observation Space
    ``Box(-inf, inf, (8 + n + p*p + 3 (k - 1),), float64)``: Cleaner-v0's observation from
    the robot's own pose (its rangefinders also see the teammates' bodies; the coverage
    patch and fraction are the team's shared grid), then for each teammate in agent order:

    | Num            | Observation                                    | Unit |
    |----------------|------------------------------------------------|------|
    | 0 .. 7+n+p*p   | as Cleaner-v0 (x, y, cos, sin, velocities, rangefinders, patch, coverage) | |
    | +0, +1         | teammate's position ahead of and left of the robot | m    |
    | +2             | 1 if the teammate is in the room, else 0 (then its offsets read 0) | - |

    ## Rewards
    Per agent and step, as Cleaner's (each term in ``infos[agent]``): ``reward_clean`` (its
    newly cleaned area in tiles), ``reward_collision`` (while its bumper touches a wall, an
    obstacle or a teammate), ``reward_time``, ``reward_complete`` (to every agent on the
    step the team reaches ``coverage_goal``). With ``team_reward`` every agent receives the
    sum over the team.

    ## Starting State
    See Description; the reset noise as Cleaner's (+-``reset_noise_scale`` m and rad), on
    entering too.

    ## Episode End
    Termination: the team's coverage >= ``coverage_goal`` (every agent), or the agent left
    by :meth:`leave`. Truncation: ``max_steps`` control steps (every agent) or a MuJoCo
    physics warning (every agent, ``infos[agent]["physics_warning"]``).

    ## Arguments
    | Name           | Type | Default | Meaning |
    |----------------|------|---------|---------|
    | `robots`       | int  | 2       | robots in the team, 1 to 4 |
    | `layout`       | str, Path, Layout | `"seed-room-a"` | as Cleaner's (`random`, `random-WxH`: a new generated room at every reset, from the reset's seed) |
    | `starts`       | list of tiles | None | a (row, col) free tile per robot to start on instead of entering |
    | `team_reward`  | bool | False   | every agent receives the team's total reward |
    | `max_steps`    | int  | 3000    | control steps (0.05 s) before truncation |
    | `tile_size`, `cells_per_tile`, `coverage_goal`, `push_force`, `sensor_noise`, `rangefinders`, `patch_size`, `rewards`, `frame_skip`, `reset_noise_scale` | | as Cleaner | as ``robolab/Cleaner-v0`` |
    | `render_mode`, `width`, `height`, `camera` | | None, 640, 480, `"top"` | `"rgb_array"` only: the top view with the shared cleaned floor and each robot's trail in its colour |

    ``infos[agent]`` also has ``coverage`` (the team's), ``collisions`` (its contacts begun,
    walls and teammates), ``robot_collisions`` (its contacts begun with teammates),
    ``touching`` (the teammates its bumper touches now), ``distance``, ``tile``,
    ``in_room`` and ``layout``. ``pickle`` and ``copy.deepcopy`` give an independent env in
    the same state (simulation, coverage, contacts, RNGs) that steps exactly as the original.

    ## Version History
    * v0: initial version.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "name": "team_cleaner_v0",
        "render_fps": 20,
        "is_parallelizable": True,
    }
    _REWARD_TERMS = ("reward_clean", "reward_collision", "reward_time", "reward_complete")

    def __init__(
        self,
        robots: int = 2,
        layout: str | Path | Layout = "seed-room-a",
        starts: list[Tile] | None = None,
        team_reward: bool = False,
        max_steps: int = 3000,
        tile_size: float = 0.5,
        cells_per_tile: int = 4,
        coverage_goal: float = 0.95,
        push_force: float = 30.0,
        sensor_noise: float = 1.0,
        rangefinders: int = 8,
        patch_size: int = 7,
        rewards: dict[str, float] | None = None,
        frame_skip: int = FRAME_SKIP,
        reset_noise_scale: float = 0.02,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str | int = "top",
    ) -> None:
        self._init_kwargs = init_kwargs(locals())
        k = check_number("robots", robots, 1, MAX_ROBOTS, integer=True)
        # A fixed layout, or (random, random-WxH) a new generated room at every reset.
        self._layouts = LayoutSource.from_spec(layout)
        self.layout = self._layouts.default
        # A copy rebuilds from the resolved layout, not from a file that may have moved.
        self._init_kwargs["layout"] = self._layouts if self._layouts.is_random else self.layout
        tile_size = check_number("tile_size", tile_size, 0.4, 5.0)
        self._cells = check_number(
            "cells_per_tile", cells_per_tile, 1, MAX_CELLS_PER_TILE, integer=True
        )
        self._rangefinders = check_number(
            "rangefinders", rangefinders, 1, MAX_RANGEFINDERS, integer=True
        )
        self._patch = check_number("patch_size", patch_size, 1, MAX_PATCH_SIZE, integer=True)
        if self._patch % 2 == 0:
            raise ValueError(
                f"patch_size must be odd so the robot sits in its centre cell, got {patch_size}"
            )
        self._goal = check_number("coverage_goal", coverage_goal, 0.0, 1.0, low_open=True)
        self._push_force = check_number("push_force", push_force, 0.0)
        self._sensor_noise = check_number("sensor_noise", sensor_noise, 0.0)
        self._max_steps = check_number("max_steps", max_steps, 1, MAX_EPISODE_STEPS, integer=True)
        self._noise = check_number(
            "reset_noise_scale", reset_noise_scale, 0.0, round(tile_size / 2 - ROBOT_RADIUS, 9)
        )
        frame_skip = check_frame_skip(frame_skip)
        if not isinstance(team_reward, (bool, np.bool_)):
            raise ValueError(f"team_reward must be True or False, got {team_reward!r}")
        self._rewards = check_rewards(rewards, DEFAULT_REWARDS)
        if starts is not None and self._layouts.is_random:
            raise ValueError(
                f"starts names tiles of one room; layout={self._layouts.name!r} draws a new "
                "room at every reset: give a fixed layout, or leave starts out"
            )
        self._starts = None if starts is None else self._check_starts(starts, k)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self._width, self._height = _render.check_frame_size(width, height)

        self.k = k
        self._team_reward = bool(team_reward)
        self._frame_skip = frame_skip
        self.render_mode = render_mode
        self._tile_size = float(tile_size)
        self._camera = camera
        self._renderer: _render.FrameRenderer | None = None
        self._build_room(self.layout)

        self.possible_agents = [f"robot_{i}" for i in range(k)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_dim = 8 + self._rangefinders + self._patch**2 + _TEAMMATE * (k - 1)
        self._observation_spaces = {
            a: spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
            for a in self.possible_agents
        }
        self._action_spaces = {
            a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents
        }
        self.trails = [deque(maxlen=600) for _ in range(k)]
        self._np_random, _ = seeding.np_random(None)
        self._ready = False
        self._in_room = [False] * k
        self._left = [False] * k
        self._leaving: set[int] = set()

    def _build_room(self, layout: Layout) -> None:
        """Build ``layout`` with the team into a new model and make it the env's room (in
        ``__init__``, and at every reset into a generated room)."""
        k = self.k
        self.layout = layout
        self.frame = RoomFrame(layout, self._tile_size)
        # Parked robots wait in a row south-west of the map, beyond the boundary wall.
        parking = [(-1.5 - 1.0 * i, -1.5) for i in range(k)]
        self.model = build_team_room(
            layout, self._tile_size, k, self._rangefinders, parking, list(ROBOT_COLORS[:k])
        )
        self.data = mujoco.MjData(self.model)
        self._camera_id = _render.camera_id(self.model, self._camera)
        self._robots = [TeamRobot(self.model, self.data, i, self._rangefinders) for i in range(k)]
        m = self.model
        self._max_speed = float(m.actuator_ctrlrange[self._robots[0].ctrl[0], 1])
        self._wheel_radius = float(m.geom_size[m.geom("robot0/left_wheel").id, 0])
        self._track = float(2 * abs(m.body("robot0/left_wheel").pos[1]))
        radius = float(m.site_size[m.site("robot0/footprint").id, 0])
        self.coverage = CoverageGrid(self.frame, self._cells, radius)
        self._contacts = ContactCounter(m, self._robots, self.dt)
        if self._renderer is not None:  # it holds the old model's GL context
            self._renderer.close()
            self._renderer = None

    def _check_starts(self, starts: Any, k: int) -> tuple[Tile, ...]:
        try:
            tiles = tuple((int(r), int(c)) for r, c in starts)
        except (TypeError, ValueError):
            raise ValueError(f"starts must be a list of (row, col) tiles, got {starts!r}") from None
        if len(tiles) != k:
            raise ValueError(f"starts must name one tile per robot ({k}), got {len(tiles)}")
        for tile in tiles:
            if not self.layout.is_free(tile):
                raise ValueError(f"start tile {tile} is not a free tile of {self.layout.name!r}")
        if len(set(tiles)) != k:
            raise ValueError(f"starts must be {k} different tiles, got {list(tiles)}")
        return tiles

    # -- copies (pickle, deepcopy; SuperSuit's vector envs pickle the env) ------------------
    # As MujocoEnv's copies: the constructor's arguments rebuild the model, then the Python
    # state and MuJoCo's state are taken over. Not copied: the model and data, the robots'
    # ids and views into the data, and the GL renderer (a copy opens its own).
    _NOT_COPIED = ("model", "data", "_robots", "_renderer")

    def __getstate__(self) -> dict[str, Any]:
        state = {k: v for k, v in self.__dict__.items() if k not in self._NOT_COPIED}
        state["_mj_state"] = physics_state(self.model, self.data)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        physics = state.pop("_mj_state")
        type(self).__init__(self, **state["_init_kwargs"])
        if state["layout"] != self.layout:  # a generated room drawn at a reset
            self._build_room(state["layout"])
        self.__dict__.update(state)
        restore_physics(self.model, self.data, physics)

    # -- PettingZoo ---------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[agent]  # the same object every call (PettingZoo)

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[agent]

    @property
    def dt(self) -> float:
        """Seconds of simulated time per control step."""
        return float(self.model.opt.timestep) * self._frame_skip

    @property
    def robots(self) -> int:
        return self.k

    @property
    def max_steps(self) -> int:
        """Steps of an episode before it is truncated."""
        return self._max_steps

    @property
    def range_sensor_names(self) -> tuple[str, ...]:
        """One robot's rangefinder names (without its prefix), in observation order."""
        return tuple(f"range_{i}" for i in range(self._rangefinders))

    @property
    def coverage_goal(self) -> float:
        return self._goal

    @property
    def starts(self) -> tuple[Tile, ...] | None:
        return self._starts

    def wheel_speeds(self, v: float, w: float) -> tuple[float, float]:
        """Wheel commands in [-1, 1] for forward speed v (m/s) and yaw rate w (rad/s)."""
        scale = self._wheel_radius * self._max_speed
        left = (v - w * self._track / 2) / scale
        right = (v + w * self._track / 2) / scale
        peak = max(1.0, abs(left), abs(right))
        return left / peak, right / peak

    def collision_counts(self) -> tuple[int, int]:
        """Contacts begun this episode: robot-robot contacts (each counted once, not once
        per robot) and all contacts of every robot (walls, obstacles and teammates)."""
        return sum(self._contacts.robot_collisions) // 2, sum(self._contacts.collisions)

    def robot_collisions(self, agent: str) -> int:
        """The robot-robot contacts the agent's robot began this episode."""
        return self._contacts.robot_collisions[self._index[agent]]

    def has_left(self, agent: str) -> bool:
        """Whether the agent's robot has left the room through the entrance (:meth:`leave`)."""
        return self._left[self._index[agent]]

    def in_room(self, agent: str) -> bool:
        """Whether the agent's robot has entered (and not left) the room."""
        return self._in_room[self._index[agent]]

    def robot_position(self, i: int) -> tuple[float, float]:
        q = self._robots[i].qpos
        return float(self.data.qpos[q]), float(self.data.qpos[q + 1])

    def robot_heading(self, i: int) -> float:
        q = self._robots[i].qpos
        w, x, y, z = self.data.qpos[q + 3 : q + 7].tolist()
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    def robot_tile(self, i: int) -> Tile:
        return self.frame.tile_at(*self.robot_position(i))

    def leave(self, agent: str) -> None:
        """Take the agent's robot, standing on the entrance tile, out of the room: it is
        parked outside and its agent terminates at the next step."""
        i = self._index[agent]
        if agent not in self.agents or not self._in_room[i]:
            raise ValueError(f"{agent} is not in the room")
        if self.robot_tile(i) != self.layout.entrance:
            raise ValueError(
                f"{agent} is on tile {self.robot_tile(i)}: a robot leaves from the entrance "
                f"{self.layout.entrance}"
            )
        self._leaving.add(i)

    # -- episode ------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
            for i, agent in enumerate(self.possible_agents):
                self._action_spaces[agent].seed(seed + i)
        if self._layouts.is_random:
            self._build_room(self._layouts.sample(self._np_random))
        mujoco.mj_resetData(self.model, self.data)
        self._in_room = [False] * self.k
        self._left = [False] * self.k
        self._leaving = set()
        if self._starts is None:
            self._enter(0)
        else:
            for i, tile in enumerate(self._starts):
                self._place_on(i, tile)
        # Let the robots settle on their wheels (as Cleaner's reset).
        self.data.ctrl[:] = 0.0
        mujoco.mj_step(self.model, self.data, nstep=20)
        self.data.time = 0.0
        self.coverage.reset()
        self._contacts.reset()
        self._distance = [0.0] * self.k
        self._touching: list[list[str]] = [[] for _ in range(self.k)]
        self._touching_now = [False] * self.k
        for trail in self.trails:
            trail.clear()
        for i in range(self.k):
            if self._in_room[i]:
                x, y = self.robot_position(i)
                self.coverage.sweep(x, y, x, y)
                self.trails[i].append((x, y))
        self._steps = 0
        self.agents = self.possible_agents[:]
        self._ready = True
        terms = [dict.fromkeys(self._REWARD_TERMS, 0.0) for _ in range(self.k)]
        return self._observations(), self._infos(terms)

    def _facing_in(self, tile: Tile) -> float:
        inside = self.layout.neighbours(tile)
        dr, dc = (inside[0][0] - tile[0], inside[0][1] - tile[1]) if inside else (-1, 0)
        return math.atan2(-dr, dc)

    def _place_on(self, i: int, tile: Tile) -> None:
        x, y = self.frame.center(tile)
        s = self._noise
        nx, ny, nh = self._np_random.uniform(-s, s, size=3)
        self._place(i, x + nx, y + ny, self._facing_in(tile) + nh)
        self._in_room[i] = True

    def _enter(self, i: int) -> None:
        self._place_on(i, self.layout.entrance)

    def _place(self, i: int, x: float, y: float, heading: float) -> None:
        r = self._robots[i]
        self.data.qpos[r.qpos : r.qpos + 3] = (x, y, 0.0)
        self.data.qpos[r.qpos + 3 : r.qpos + 7] = (
            math.cos(heading / 2),
            0.0,
            0.0,
            math.sin(heading / 2),
        )
        self.data.qvel[r.qvel : r.qvel + 6] = 0.0

    def _next_to_enter(self) -> int | None:
        if self._starts is not None:
            return None
        for i in range(self.k):
            if not self._in_room[i] and not self._left[i]:
                ex, ey = self.frame.center(self.layout.entrance)
                for j in range(self.k):
                    if self._in_room[j]:
                        x, y = self.robot_position(j)
                        if math.hypot(x - ex, y - ey) < ENTRY_CLEARANCE:
                            return None
                return i
        return None

    def _begin_step(
        self, actions: dict[str, Any]
    ) -> tuple[set[str], list[dict[str, float]], set[str]]:
        """A step's checks and its first move: the robots that :meth:`leave` took out are
        parked. The agents at the step's start, zeroed reward terms per robot, and the agents
        that left now."""
        if not self._ready or not self.agents:
            raise ResetNeeded(
                "step() was called before reset() or after every agent finished: call "
                "env.reset() first"
            )
        live = set(self.agents)
        unknown = set(actions) - set(self.possible_agents)
        if unknown:
            raise ValueError(
                f"actions for unknown agents {sorted(unknown)}; the agents are {self.agents}"
            )
        terms = [dict.fromkeys(self._REWARD_TERMS, 0.0) for _ in range(self.k)]
        left_now = set()
        for i in sorted(self._leaving):
            self._place(i, *self._robots[i].parking, 0.0)
            self._in_room[i], self._left[i] = False, True
            left_now.add(self.possible_agents[i])
        self._leaving.clear()
        return live, terms, left_now

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        live, terms, left_now = self._begin_step(actions)
        entering = self._next_to_enter()
        if entering is not None:
            self._enter(entering)
            x, y = self.robot_position(entering)
            self.trails[entering].append((x, y))
        wheels = []
        for i, agent in enumerate(self.possible_agents):
            left = right = 0.0
            if self._in_room[i] and agent in live and agent in actions:
                a = MujocoEnv._check_box(actions[agent], (2,))
                left, right = float(a[0]), float(a[1])
            wheels.append((left, right))
        warning = self._tick(wheels, terms)
        self._steps += 1
        return self._end_step(terms, live, left_now, warning)

    def _end_step(
        self,
        terms: list[dict[str, float]],
        live: set[str],
        left_now: set[str],
        warning: str | None,
        ticks: int = 1,
    ) -> tuple[dict, dict, dict, dict, dict]:
        """A step's rewards, ends, observations and infos once the robots have moved: the time
        term per control tick of the step (``ticks``), the completion bonus, no reward at all
        after a physics warning (which truncates), the team's total to every robot with
        ``team_reward``; ``live`` the agents at the step's start, ``left_now`` those that left."""
        done = warning is None and self.coverage.fraction >= self._goal
        for i, agent in enumerate(self.possible_agents):
            if agent in live:
                terms[i]["reward_time"] += self._rewards["time"] * ticks
                if done:
                    terms[i]["reward_complete"] = self._rewards["complete"]
        if warning is not None:
            for t in terms:
                for name in t:
                    t[name] = 0.0
        own = [sum(t.values()) for t in terms]
        total = sum(own[i] for i, a in enumerate(self.possible_agents) if a in live)
        obs = self._observations()
        infos = self._infos(terms)
        rewards, terminations, truncations = {}, {}, {}
        truncated = warning is not None or self._steps >= self._max_steps
        all_left = all(self._left[i] or self.possible_agents[i] in left_now for i in range(self.k))
        for agent in self.agents:
            j = self._index[agent]
            rewards[agent] = total if self._team_reward else own[j]
            terminations[agent] = done or agent in left_now or all_left
            truncations[agent] = truncated and not terminations[agent]
            if warning is not None:
                infos[agent]["physics_warning"] = warning
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        obs = {a: obs[a] for a in live}
        infos = {a: infos[a] for a in live}
        return obs, rewards, terminations, truncations, infos

    def _tick(self, wheels: list[tuple[float, float]], terms: list[dict[str, float]]) -> str | None:
        """One control step with robot i's wheel commands ``wheels[i]`` in [-1, 1] (a robot
        outside the room is held at 0): push tiles' forces, the physics, then the sweeps and
        contacts into ``terms``. A MuJoCo warning's text, or None."""
        starts = []
        for i, (left, right) in enumerate(wheels):
            r = self._robots[i]
            if not self._in_room[i]:
                left = right = 0.0
            self.data.ctrl[r.ctrl[0]] = left * self._max_speed
            self.data.ctrl[r.ctrl[1]] = right * self._max_speed
            x0, y0 = self.robot_position(i)
            starts.append((x0, y0))
            push = None
            if self._in_room[i] and self._push_force:
                push = push_direction(self.layout, self.frame.tile_at(x0, y0))
            r.xfrc[:3] = (
                0.0
                if push is None
                else (push[0] * self._push_force, push[1] * self._push_force, 0.0)
            )
        warning = self._step_physics()
        if warning is None:
            self._sweep_and_touch(starts, terms)
        return warning

    def _step_physics(self) -> str | None:
        # Sensors are read only by the observation (mj_sensorPos there): skip them here.
        opt = self.model.opt
        flags = opt.disableflags
        opt.disableflags = flags | _NO_SENSORS
        try:
            mujoco.mj_step(self.model, self.data, nstep=self._frame_skip)
        finally:
            opt.disableflags = flags
        counts = self.data.warning.number
        if counts.any():
            return "MuJoCo warning(s): " + ", ".join(
                f"{name} x{int(counts[i])}" for i, name in WARNING_NAMES.items() if counts[i]
            )
        return None

    def _sweep_and_touch(self, starts: list[tuple[float, float]], terms: list[dict]) -> None:
        area = self._cells**2
        for i in range(self.k):
            if not self._in_room[i]:
                continue
            x0, y0 = starts[i]
            x1, y1 = self.robot_position(i)
            self._distance[i] += math.hypot(x1 - x0, y1 - y0)
            new = self.coverage.sweep(x0, y0, x1, y1)
            terms[i]["reward_clean"] += self._rewards["clean"] * new / area
            if new:
                self._swept(x0, y0, x1, y1, terms[i])
            trail = self.trails[i]
            if not trail or math.hypot(x1 - trail[-1][0], y1 - trail[-1][1]) > 0.03:
                trail.append((x1, y1))
        touching = self._contacts.update(self.data)
        self._touching_now = touching
        for i in range(self.k):
            terms[i]["reward_collision"] += self._rewards["collision"] * touching[i]
        self._touching = [
            [self.possible_agents[j] for j in mates] for mates in self._contacts.mates
        ]

    def _swept(self, x0: float, y0: float, x1: float, y1: float, terms: dict[str, float]) -> None:
        """A robot's footprint from (x0, y0) to (x1, y1) has just cleaned new cells (a hook:
        the tile team's maps and total variation take them up)."""

    # -- observations and infos ---------------------------------------------------------------
    def _observations(self) -> dict[str, np.ndarray]:
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_sensorPos(m, d)
        poses = [(*self.robot_position(i), self.robot_heading(i)) for i in range(self.k)]
        out = {}
        for i, agent in enumerate(self.possible_agents):
            r = self._robots[i]
            x, y, h = poses[i]
            ch, sh = math.cos(h), math.sin(h)
            v = d.qvel[r.qvel : r.qvel + 6]
            vx, vy = float(v[0]), float(v[1])
            reading = self._readings(i)
            mates = []
            for j in range(self.k):
                if j == i:
                    continue
                if self._in_room[j]:
                    dx, dy = poses[j][0] - x, poses[j][1] - y
                    mates.extend((dx * ch + dy * sh, -dx * sh + dy * ch, 1.0))
                else:
                    mates.extend((0.0, 0.0, 0.0))
            out[agent] = np.concatenate(
                (
                    (x, y, ch, sh, vx * ch + vy * sh, -vx * sh + vy * ch, float(v[5])),
                    reading,
                    self.coverage.patch(x, y, h, self._patch).ravel(),
                    (self.coverage.fraction,),
                    mates,
                )
            )
        return out

    def _readings(self, i: int) -> np.ndarray:
        """Robot i's noisy rangefinder distances (m; RANGE_MAX where nothing is in reach),
        from ``sensordata`` after ``mj_sensorPos``."""
        r = self._robots[i]
        reading = self.data.sensordata[r.range_adr].copy()
        reading[reading < 0] = RANGE_MAX
        if self._sensor_noise > 0:
            noise = self._np_random.standard_normal(len(reading))
            reading += self._sensor_noise * r.range_sigma * noise
        return np.minimum(np.maximum(reading, 0.0), RANGE_MAX)

    def _infos(self, terms: list[dict[str, float]]) -> dict[str, dict[str, Any]]:
        return {
            agent: {
                **terms[i],
                "coverage": self.coverage.fraction,
                "collisions": self._contacts.collisions[i],
                "robot_collisions": self._contacts.robot_collisions[i],
                "touching": list(self._touching[i]),
                "distance": self._distance[i],
                "tile": self.robot_tile(i),
                "in_room": self._in_room[i],
                "layout": self.layout.name,
            }
            for i, agent in enumerate(self.possible_agents)
        }

    # -- rendering ----------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode()
            return None
        if self._renderer is None:
            self._renderer = _render.FrameRenderer(self.model, self._width, self._height)
        return self._renderer.render(self.data, self._camera_id, decorate=self._decorate_scene)

    def _decorate_scene(self, scene: mujoco.MjvScene) -> None:
        if not draw_cleaned(scene, self.coverage):
            return
        for i, trail in enumerate(self.trails):
            # max_jump: the jump of entering, no line from outside the map
            if not draw_trail(scene, list(trail), ROBOT_COLORS[i], max_jump=1.0):
                return

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
