"""A team of cleaners on tile moves with the maps observation: a PettingZoo ``ParallelEnv``,
every robot a ``robolab/CleanerTiles-v0`` in one shared room."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from robolab.checks import check_rewards
from robolab.envs.base import MujocoEnv, init_kwargs
from robolab.envs.cleaner import DYNAMICS, FRAME_SKIP, RANGE_MAX
from robolab.envs.cleaner_maps import DEFAULT_REWARDS_V1
from robolab.envs.coverage_maps import CoverageMaps, TotalVariation
from robolab.envs.team_cleaner import TeamCleanerEnv
from robolab.envs.team_grid import resolve_moves
from robolab.envs.tile_moves import (
    CARDINALS,
    TILE_MOVES,
    TileMove,
    bumper_blocked_towards,
    kinematic_move,
    tile_target,
)
from robolab.layouts import Layout, Tile

__all__ = ["TeamCleanerTilesEnv"]


class TeamCleanerTilesEnv(TeamCleanerEnv):
    """
    ## Description
    ``robots`` (1 to 4) of ``robolab/CleanerTiles-v0``'s robots clean one room together,
    each by tile moves, in the shared MuJoCo world of ``robolab/TeamCleaner-v0`` (robots
    solid to each other, one coverage grid for the team: a cell counts once, to the first
    robot whose footprint passes over it, in agent order within a control step).

    **Synchronous moves.** One step is one tile move of every robot in the room at once:
    the robots' tile-move controllers (:class:`robolab.envs.tile_moves.TileMove`, the single
    cleaner's) run together, control step by control step, until every robot has finished
    its move; a robot that has finished stands still (wheels at 0). The step's clock is its
    slowest move.

    **Conflict rule** (deterministic, :func:`robolab.envs.team_grid.resolve_moves` of the
    grid twin, with ``follow=False``): a robot's tile-to-be is the target tile if that is
    free floor, else its own tile (a bump or a refusal). Two robots that would swap tiles
    are both refused; of robots that would move into one tile the lowest agent index goes
    and the others are refused; a move into a tile a teammate stands on now is refused
    (also when the teammate moves on: its move may take longer). A refused move is done as
    the single cleaner's refused move: the robot turns to face the tile and stands 0.25 s
    (``infos[agent]["refused"]``; no collision).

    Robots enter one after another from the entrance (or start on ``starts=`` tiles): at
    ``reset`` robot 0 stands on the entrance facing in; at the end of a step the next
    waiting robot is put on the entrance when no robot's tile is the entrance and no
    robot's centre is within 0.45 m of it. A waiting robot's actions are ignored.

    ``dynamics="kinematic"``: the same synchronous moves without physics, for training (the
    single cleaner's twin, :func:`robolab.envs.tile_moves.kinematic_move`): every robot is
    put on its move's end tile, its footprint cleans the straight path between the centres
    (in agent order), and the clock advances by the slowest move's MuJoCo duration.

    ## Action Space
    Per agent as ``robolab/CleanerTiles-v0``: ``Discrete(4)``, 0 forward, 1 left, 2 right,
    3 back: to that neighbour tile's centre, relative to the heading of the robot's last
    move. An agent missing from the actions dict makes no move.

    ## Observation Space
    Per agent exactly ``robolab/CleanerTiles-v0``'s (``Dict`` of ``maps`` ``(12, 16, 16)``
    uint8 and ``vector`` ``(n + 5,)`` float32 by default; see
    :class:`robolab.envs.cleaner_maps.CleanerMapsEnv`), from the robot's own pose over the
    team's shared coverage grid: its rangefinders see the teammates' bodies, its obstacle
    channel has the teammates' footprints (cells whose centres lie within the 0.25 m
    footprint radius of a teammate's centre) drawn in, the cleaned fraction is the team's
    and the last entry says whether its own last move was blocked or refused. So a policy
    of ``CleanerTiles-v0`` drives every robot of a team unchanged.

    ## Rewards
    Per agent and step as ``CleanerTiles-v0``'s, each term in ``infos[agent]``:
    ``reward_clean`` (its newly cleaned area in tiles), ``reward_tv`` (the change of the
    team's total variation its new cells made), ``reward_collision`` (MuJoCo: per control
    step its bumper touches a wall, obstacle or teammate; kinematic: per bump),
    ``reward_time`` (per control step of the team step: a waiting robot's time runs too),
    ``reward_complete`` (every agent, on the step the team reaches ``coverage_goal``).
    Defaults ``CleanerTiles-v0``'s: clean 1.0, tv 0.1, collision -0.1, time -0.01,
    complete 10. ``team_reward``: every agent receives the team's total.

    ## Starting State
    See Description; reset noise as Cleaner's.

    ## Episode End
    Termination (every agent): the team's coverage >= ``coverage_goal``. Truncation (every
    agent): ``max_steps`` team steps, or a MuJoCo physics warning
    (``infos[agent]["physics_warning"]``). Every agent stays in ``agents`` until then (the
    fixed slots SuperSuit's vector env needs).

    ## Arguments
    | Name           | Type | Default | Meaning |
    |----------------|------|---------|---------|
    | `robots`       | int  | 2       | robots in the team, 1 to 4 |
    | `layout`       | str, Path, Layout | `"seed-room-a"` | as Cleaner's; `random`, `random-WxH`: a new generated room at every reset |
    | `starts`       | list of tiles | None | a (row, col) free tile per robot to start on instead of entering |
    | `team_reward`  | bool | False   | every agent receives the team's total reward |
    | `max_steps`    | int  | 1000    | team steps (one tile move each) before truncation |
    | `dynamics`     | str  | `"mujoco"` | `"kinematic"`: the moves without physics |
    | `rewards`      | dict | see Rewards | weights to override: clean, tv, collision, time, complete |
    | `map_size`, `map_scales`, `map_factor` | int | 16, 4, 2 | as ``CleanerTiles-v0`` |
    | `tile_size`, `cells_per_tile`, `coverage_goal`, `push_force`, `sensor_noise`, `rangefinders`, `frame_skip`, `reset_noise_scale` | | as Cleaner | as ``robolab/Cleaner-v0`` |
    | `render_mode`, `width`, `height`, `camera` | | None, 640, 480, `"top"` | as ``TeamCleaner-v0`` |

    ``infos[agent]`` has ``TeamCleaner-v0``'s entries and ``move_tile`` (the tile its
    moves start from), ``blocked`` (its last move did not reach its tile), ``refused`` (by
    the conflict rule this step), ``total_variation`` (the team's, tile edges) and
    ``seconds`` (this step's clock). :attr:`clock` is the simulated time.

    ## Version History
    * v0: initial version.
    """

    metadata = {**TeamCleanerEnv.metadata, "name": "team_cleaner_tiles_v0"}
    _REWARD_TERMS = (*TeamCleanerEnv._REWARD_TERMS, "reward_tv")

    def __init__(
        self,
        robots: int = 2,
        layout: str | Path | Layout = "seed-room-a",
        starts: list[Tile] | None = None,
        team_reward: bool = False,
        max_steps: int = 1000,
        dynamics: str = "mujoco",
        tile_size: float = 0.5,
        cells_per_tile: int = 4,
        coverage_goal: float = 0.95,
        push_force: float = 30.0,
        sensor_noise: float = 1.0,
        rangefinders: int = 8,
        rewards: dict[str, float] | None = None,
        frame_skip: int = FRAME_SKIP,
        reset_noise_scale: float = 0.02,
        map_size: int = 16,
        map_scales: int = 4,
        map_factor: int = 2,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str | int = "top",
    ) -> None:
        arguments = init_kwargs(locals())
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {dynamics!r}")
        weights = check_rewards(rewards, DEFAULT_REWARDS_V1)
        tv = weights.pop("tv")
        # Read by _build_room, which the base's __init__ calls.
        self._tv_weight = float(tv)
        self._map_args = {"size": map_size, "scales": map_scales, "factor": map_factor}
        self._kinematic = dynamics == "kinematic"
        self._tv_ready = False
        super().__init__(
            robots=robots,
            layout=layout,
            starts=starts,
            team_reward=team_reward,
            max_steps=max_steps,
            tile_size=tile_size,
            cells_per_tile=cells_per_tile,
            coverage_goal=coverage_goal,
            push_force=push_force,
            sensor_noise=sensor_noise,
            rangefinders=rangefinders,
            patch_size=7,
            rewards=weights,
            frame_skip=frame_skip,
            reset_noise_scale=reset_noise_scale,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
        )
        self._init_kwargs = {**arguments, "layout": self._init_kwargs["layout"]}
        self._dynamics = dynamics
        n = self._rangefinders
        self._observation_spaces = {
            a: spaces.Dict(
                {
                    "maps": spaces.Box(
                        0, 255, shape=(3 * map_scales, map_size, map_size), dtype=np.uint8
                    ),
                    "vector": spaces.Box(-1.0, 1.0, shape=(n + 5,), dtype=np.float32),
                }
            )
            for a in self.possible_agents
        }
        self._action_spaces = {a: spaces.Discrete(len(TILE_MOVES)) for a in self.possible_agents}
        self._ray_scale = 1.0 / RANGE_MAX
        k = self.k
        self._move_tile: list[Tile | None] = [None] * k
        self._move_heading = [0] * k
        self._blocked = [False] * k
        self._refused = [False] * k
        self._step_seconds = 0.0

    # -- the room ---------------------------------------------------------------------------
    def _build_room(self, layout: Layout) -> None:
        super()._build_room(layout)
        grid = self.coverage
        self._tv = TotalVariation(grid.free)
        self._maps = CoverageMaps(grid.free, grid.cell, obstacles="known", **self._map_args)
        top_speed = self._wheel_radius * self._max_speed
        self._velocity_scale = (1 / top_speed, 1 / top_speed, self._track / (2 * top_speed))

    # -- read-only settings ---------------------------------------------------------------------
    @property
    def dynamics(self) -> str:
        return self._dynamics

    @property
    def clock(self) -> float:
        """Simulated seconds since the reset (a step's clock is its slowest move)."""
        return float(self.data.time)

    @property
    def maps(self) -> CoverageMaps:
        """The team's shared maps (coverage, walls, frontier) before teammates are drawn in."""
        return self._maps

    def move_tile(self, agent: str) -> Tile | None:
        """The tile the agent's tile moves start from (None while it waits outside)."""
        return self._move_tile[self._index[agent]]

    def move_heading(self, agent: str) -> int:
        """The cardinal heading (0 east, 1 north, 2 west, 3 south) the agent's tile moves are
        relative to: the direction of its last move (facing in, on entering)."""
        return self._move_heading[self._index[agent]]

    # -- episode ------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        k = self.k
        self._move_tile = [None] * k
        self._move_heading = [0] * k
        self._blocked = [False] * k
        self._refused = [False] * k
        self._step_seconds = 0.0
        self._tv_ready = False
        # The base's reset observes: the maps must be ready by then (its _observations).
        obs, infos = super().reset(seed=seed, options=options)
        return obs, infos

    def _place_on(self, i: int, tile: Tile) -> None:
        super()._place_on(i, tile)
        self._move_tile[i] = tile
        self._move_heading[i] = round(self._facing_in(tile) / (math.pi / 2)) % 4

    def _sync_maps(self) -> None:
        """After the reset's first sweep: the total variation and maps from the grid."""
        cleaned = self.coverage.cleaned
        self._tv.reset()
        self._tv.add(*np.nonzero(cleaned))
        self._maps.reset()
        self._maps.sync(cleaned)
        self._tv_ready = True

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        live, terms, left_now = self._begin_step(actions)
        for agent in left_now:
            self._move_tile[self._index[agent]] = None
        moves = self._plan(actions, live)
        start_time = self.data.time
        if self._kinematic:
            ticks, warning = self._kinematic_moves(moves, terms), None
        else:
            ticks, warning = self._physics_moves(moves, terms)
        self._step_seconds = float(self.data.time - start_time)
        self._steps += 1
        if warning is None:
            self._enter_next()
        return self._end_step(terms, live, left_now, warning, ticks)

    # -- the moves ------------------------------------------------------------------------------
    def _plan(self, actions: dict[str, Any], live: set[str]) -> dict[int, tuple[int, Tile, bool]]:
        """Every moving robot's (move, target, refused by the conflict rule)."""
        moves: dict[int, tuple[int, Tile]] = {}
        for i, agent in enumerate(self.possible_agents):
            if not self._in_room[i] or agent not in live or agent not in actions:
                continue
            move = MujocoEnv._check_discrete(actions[agent], len(TILE_MOVES))
            tile = self._move_tile[i]
            assert tile is not None
            if not self._kinematic:
                actual = self.robot_tile(i)
                if actual != tile and self.layout.is_free(actual):
                    tile = self._move_tile[i] = actual  # pushed off its tile
            target, heading = tile_target(tile, self._move_heading[i], move)
            self._move_heading[i] = heading
            moves[i] = (move, target)
        # Every robot in the room takes part, a standing one with its own tile.
        room = [i for i in range(self.k) if self._in_room[i]]
        pos = [self._move_tile[i] for i in room]
        dest = []
        for i, p in zip(room, pos, strict=True):
            target = moves[i][1] if i in moves else p
            dest.append(target if self.layout.is_free(target) else p)
        go = resolve_moves(pos, dest, None, follow=False)
        refused = {i: dest[s] != pos[s] and not go[s] for s, i in enumerate(room)}
        self._refused = [refused.get(i, False) for i in range(self.k)]
        return {i: (m, t, refused[i]) for i, (m, t) in moves.items()}

    def _physics_moves(
        self, moves: dict[int, tuple[int, Tile, bool]], terms: list[dict[str, float]]
    ) -> tuple[int, str | None]:
        """The moves in MuJoCo, every robot's controller ticked together; the control steps
        taken and a physics warning (or None)."""
        layout, dt = self.layout, self.dt
        controllers: dict[int, TileMove] = {}
        for i, (_, target, refused) in moves.items():
            on_map = 0 <= target[0] < layout.height and 0 <= target[1] < layout.width
            tile = self._move_tile[i]
            assert tile is not None
            controllers[i] = TileMove(
                self.frame, tile, target, self._move_heading[i], dt, refuse=refused or not on_map
            )
            self._blocked[i] = True
        active = dict(controllers)
        ticks, warning = 0, None
        qpos, qvel = self.data.qpos, self.data.qvel
        while active:
            wheels = [(0.0, 0.0)] * self.k
            for i in list(active):
                r = self._robots[i]
                x, y = float(qpos[r.qpos]), float(qpos[r.qpos + 1])
                command = active[i].command(x, y, self.robot_heading(i), float(qvel[r.qvel + 5]))
                if command is None:
                    del active[i]
                else:
                    wheels[i] = self.wheel_speeds(*command)
            if not active:
                break
            warning = self._tick(wheels, terms)
            ticks += 1
            if warning is not None:
                break
            for i, controller in active.items():
                if controller.driving and self._touching_now[i]:
                    x, y = self.robot_position(i)
                    tx, ty = controller.target_center
                    aim = math.atan2(ty - y, tx - x)
                    if bumper_blocked_towards(self.data, self._robots[i].bumper, x, y, aim):
                        controller.bump()
        for i, controller in controllers.items():
            if controller.reached:
                self._move_tile[i] = controller.target
                self._blocked[i] = False
        return ticks, warning

    def _kinematic_moves(
        self, moves: dict[int, tuple[int, Tile, bool]], terms: list[dict[str, float]]
    ) -> int:
        """The moves without physics (the single cleaner's twin); the control steps the
        slowest takes."""
        dt, outcomes = self.dt, {}
        for i, (move, target, refused) in moves.items():
            tile = self._move_tile[i]
            assert tile is not None
            outcomes[i] = kinematic_move(self.layout, tile, move, target, refused=refused)
        steps = {i: max(1, round(o.seconds / dt)) for i, o in outcomes.items()}
        ticks = max(steps.values(), default=0)
        for i, outcome in outcomes.items():
            tile = self._move_tile[i]
            assert tile is not None
            x0, y0 = self.frame.center(tile)
            x1, y1 = self.frame.center(outcome.tile)
            yaw = CARDINALS[self._move_heading[i]]
            if outcome.collision:
                self._contacts.collisions[i] += 1
                terms[i]["reward_collision"] += self._rewards["collision"]
            self._move_tile[i] = outcome.tile
            self._blocked[i] = not outcome.reached
            self._place(i, x1, y1, yaw)
            # The slowest move leaves its robot moving on; the others have stood still.
            speed = outcome.speed if steps[i] == ticks else 0.0
            r = self._robots[i]
            self.data.qvel[r.qvel : r.qvel + 2] = (speed * math.cos(yaw), speed * math.sin(yaw))
            self._distance[i] += math.hypot(x1 - x0, y1 - y0)
            new = self.coverage.sweep(x0, y0, x1, y1)
            terms[i]["reward_clean"] += self._rewards["clean"] * new / self._cells**2
            if new:
                self._swept(x0, y0, x1, y1, terms[i])
            self.trails[i].append((x1, y1))
        self.data.time += ticks * dt
        return ticks

    def _enter_next(self) -> None:
        """Put the next waiting robot on the entrance if no robot holds it."""
        if self._starts is not None:
            return
        entrance = self.layout.entrance
        if any(self._in_room[j] and self._move_tile[j] == entrance for j in range(self.k)):
            return
        i = self._next_to_enter()  # the clearance rule of TeamCleaner-v0
        if i is None:
            return
        self._enter(i)
        x, y = self.robot_position(i)
        self.trails[i].append((x, y))

    # -- coverage, observations and infos ------------------------------------------------------
    def _swept(self, x0: float, y0: float, x1: float, y1: float, terms: dict[str, float]) -> None:
        if not self._tv_ready:
            return
        change, iy, ix = self._tv.add_swept(self.coverage, x0, y0, x1, y1)
        terms["reward_tv"] -= self._tv_weight * change / self.coverage.k
        self._maps.add_cleaned(iy, ix)

    def _footprint_cells(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        """The coverage cells whose centres lie within the footprint of a robot at (x, y)."""
        grid = self.coverage
        r, c = grid.radius, grid.cell
        ny, nx = grid.free.shape
        ix = np.arange(max(int((x - r) / c), 0), min(int((x + r) / c) + 1, nx))
        iy = np.arange(max(int((y - r) / c), 0), min(int((y + r) / c) + 1, ny))
        gy, gx = np.meshgrid(iy, ix, indexing="ij")
        inside = ((gx + 0.5) * c - x) ** 2 + ((gy + 0.5) * c - y) ** 2 <= r * r
        return gy[inside], gx[inside]

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        if not self._tv_ready:
            self._sync_maps()
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_sensorPos(m, d)
        poses = [(*self.robot_position(i), self.robot_heading(i)) for i in range(self.k)]
        footprints = [
            self._footprint_cells(p[0], p[1]) if self._in_room[i] else None
            for i, p in enumerate(poses)
        ]
        fraction = self.coverage.fraction
        n = self._rangefinders
        out = {}
        for i, agent in enumerate(self.possible_agents):
            x, y, h = poses[i]
            mates = [f for j, f in enumerate(footprints) if j != i and f is not None]
            if mates:
                iy = np.concatenate([f[0] for f in mates])
                ix = np.concatenate([f[1] for f in mates])
                maps = self._maps.observe_with_obstacles(x, y, h, iy, ix)
            else:
                maps = self._maps.observe(x, y, h)
            r = self._robots[i]
            ch, sh = math.cos(h), math.sin(h)
            v = d.qvel[r.qvel : r.qvel + 6]
            vx, vy = float(v[0]), float(v[1])
            velocity = (vx * ch + vy * sh, -vx * sh + vy * ch, float(v[5]))
            vector = np.empty(n + 5, dtype=np.float32)
            vector[:n] = self._readings(i) * self._ray_scale
            vector[n : n + 3] = np.clip(np.multiply(velocity, self._velocity_scale), -1.0, 1.0)
            vector[n + 3] = fraction
            vector[n + 4] = float(self._blocked[i])
            out[agent] = {"maps": maps, "vector": vector}
        return out

    def _infos(self, terms: list[dict[str, float]]) -> dict[str, dict[str, Any]]:
        infos = super()._infos(terms)
        tv = self._tv.value / self.coverage.k
        for i, agent in enumerate(self.possible_agents):
            infos[agent].update(
                move_tile=self._move_tile[i],
                blocked=self._blocked[i],
                refused=self._refused[i],
                total_variation=tv,
                seconds=self._step_seconds,
            )
        return infos

