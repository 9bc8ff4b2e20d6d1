"""Classical controllers, usable as policies (``obs -> action``) on robolab's environments."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.linalg

from robolab.envs.tile_moves import TileMove, bumper_blocked_towards, tile_target
from robolab.geometry import wrap_angle
from robolab.linearize import LinearModel, linearize

__all__ = [
    "BUILTIN_POLICIES",
    "POLICY_ENVS",
    "LQRController",
    "RandomBounce",
    "RandomPolicy",
    "TEAM_POLICIES",
    "TeamBounce",
    "TeamRandom",
    "TeamWalkFollower",
    "TileMoveDriver",
    "TileWalkFollower",
    "builtin_policy",
    "builtin_team_policy",
    "team_walks",
]

BUILTIN_POLICIES = ("random", "lqr", "boustrophedon", "exact", "bounce")


class LQRController:
    """Infinite-horizon discrete LQR for the cart-pole, about the upright equilibrium.

    The linear model comes from :func:`robolab.linearize.linearize` (``mjd_transitionFD``) on the
    env's own MJCF and control step; the gain from ``scipy.linalg.solve_discrete_are``:
    ``P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q``, ``K = (R + B'PB)^-1 B'PA``, ``u = -K x``.

    Called with an observation it returns an action for the env it was built for: on the
    continuous envs the control clipped to [-1, 1]; on the discrete env the force level
    nearest to it (with two levels, the sign of the LQR force).

    State order ``[x, theta, x_dot, theta_dot]``. ``Q`` and ``R`` default to
    ``diag(1, 10, 1, 1)`` and ``0.1`` (control in units of the actuator gear).
    """

    def __init__(
        self,
        env: gym.Env,
        Q: np.ndarray | None = None,
        R: np.ndarray | float | None = None,
    ) -> None:
        from robolab.envs.cartpole import CartPoleEnv

        raw = env.unwrapped
        if not isinstance(raw, CartPoleEnv):
            raise ValueError(f"LQRController works on the cart-pole envs, not {type(raw).__name__}")
        self.env = raw
        self.Q = np.diag([1.0, 10.0, 1.0, 1.0]) if Q is None else np.asarray(Q, dtype=float)
        self.R = np.atleast_2d(0.1 if R is None else np.asarray(R, dtype=float))
        lin = linearize(raw.model, frame_skip=raw.frame_skip)
        idx = self.state_indices(raw)
        self.A = lin.A[np.ix_(idx, idx)]
        self.B = lin.B[idx][:, [raw.actuator_id]]
        self.linear_model: LinearModel = lin
        self.P = scipy.linalg.solve_discrete_are(self.A, self.B, self.Q, self.R)
        # K = (R + B'PB)^-1 B'PA
        self.K = np.linalg.solve(self.R + self.B.T @ self.P @ self.B, self.B.T @ self.P @ self.A)
        self._levels = np.asarray(raw.force_levels) if raw.force_levels else None

    @staticmethod
    def state_indices(raw: Any) -> list[int]:
        """Where ``[x, theta, x_dot, theta_dot]`` sit in MuJoCo's state vector (dq, qvel)."""
        nv = raw.model.nv
        _, _, xd, thetad = raw.state_addresses
        return [xd, thetad, nv + xd, nv + thetad]

    def control(self, state: np.ndarray) -> float:
        """The LQR control ``-K x`` for a state ``[x, theta, x_dot, theta_dot]``, clipped to [-1, 1]."""
        x = np.asarray(state, dtype=float).copy()
        x[1] = wrap_angle(float(x[1]))
        return float(np.clip(-(self.K @ x)[0], -1.0, 1.0))

    def __call__(self, obs: np.ndarray) -> Any:
        obs = np.asarray(obs, dtype=float)
        state = (
            obs
            if obs.shape == (4,)
            else np.array((obs[0], math.atan2(obs[2], obs[1]), obs[3], obs[4]))
        )
        u = self.control(state)
        if self._levels is not None:
            return int(np.argmin(np.abs(self._levels - u)))
        return np.array([u], dtype=np.float32)


class RandomPolicy:
    """Uniform random actions from the env's action space, seeded."""

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        import copy

        # A copy, so that seeding it leaves the env's own action_space (and its seed) alone.
        self.space = copy.deepcopy(env.action_space)
        self.space.seed(seed)

    def __call__(self, obs: np.ndarray) -> Any:
        return self.space.sample()

    def action_probabilities(self, obs: Any) -> np.ndarray:
        """``pi(a | obs)``: uniform over a ``Discrete`` action space (exact analyses use it)."""
        if not isinstance(self.space, gym.spaces.Discrete):
            raise ValueError(f"action probabilities need a Discrete action space, got {self.space}")
        return np.full(int(self.space.n), 1.0 / int(self.space.n))


def builtin_policy(name: str, env: gym.Env, seed: int | None = None) -> Callable[[np.ndarray], Any]:
    """A built-in policy by name.

    ``random`` (any env), ``lqr`` (cart-pole), and for the continuous cleaner ``boustrophedon``
    and ``exact`` (:class:`TileWalkFollower` on the lawn-mower walk or the exact minimum
    covering walk of the env's layout) and ``bounce`` (:class:`RandomBounce`).
    """
    if name == "random":
        return RandomPolicy(env, seed)
    _check_fits(name, env)
    if name == "lqr":
        return LQRController(env)
    if name in ("boustrophedon", "exact"):
        from robolab import planning

        layout = env.unwrapped.layout.without_push_tiles()
        plan = (
            planning.boustrophedon(layout)
            if name == "boustrophedon"
            else planning.exact_coverage(layout)
        )
        return TileWalkFollower(env, plan.tiles)
    if name == "bounce":
        return RandomBounce(env, seed)
    raise ValueError(
        f"unknown policy {name!r}: built-in policies are {', '.join(BUILTIN_POLICIES)}"
    )


# The envs each built-in policy other than ``random`` drives, for a refusal that names them.
POLICY_ENVS = {
    "lqr": "the cart-pole envs (robolab/CartPole-v0, robolab/CartPoleContinuous-v0, "
    "robolab/CartPoleSwingup-v0)",
    "boustrophedon": "the continuous cleaner (robolab/Cleaner-v0)",
    "exact": "the continuous cleaner (robolab/Cleaner-v0)",
    "bounce": "the continuous cleaner (robolab/Cleaner-v0)",
}


def _check_fits(name: str, env: gym.Env) -> None:
    """ValueError naming the envs a built-in policy fits when ``env`` is not one of them."""
    from robolab.envs.cartpole import CartPoleEnv
    from robolab.envs.cleaner import CleanerEnv

    raw = env.unwrapped
    if name == "lqr":
        fits = isinstance(raw, CartPoleEnv)
    elif name in POLICY_ENVS:
        fits = isinstance(raw, CleanerEnv) and raw.action_type == "continuous"
    else:
        return
    if not fits:
        env_id = env.spec.id if env.spec is not None else type(raw).__name__
        raise ValueError(
            f"the built-in policy {name!r} drives {POLICY_ENVS[name]}, not {env_id}; "
            f"choose one of those with --env, or use 'random'"
        )


class TileWalkFollower:
    """Drive the continuous cleaner (``robolab/Cleaner-v0``) along a walk of tiles.

    The walk is a sequence of 4-neighbour tiles such as :mod:`robolab.planning` returns
    (boustrophedon or the exact minimum covering walk). The follower reads the robot's pose
    from the observation (x, y, cos, sin of the heading), turns in place towards the next
    tile centre when it is more than ``turn_in_place`` radians off, and otherwise drives at
    full speed with proportional steering, slowing before a turn. It stops at the end of
    the walk. Call :meth:`reset` at the start of an episode.
    """

    def __init__(self, env: gym.Env, tiles: Any, *, turn_in_place: float = 0.6) -> None:
        from robolab.envs.cleaner import CleanerEnv
        from robolab.envs.team_cleaner import TeamCleanerEnv

        raw = env.unwrapped
        # A team robot's observation starts as Cleaner-v0's: one follower drives one robot.
        if not (isinstance(raw, CleanerEnv) and raw.action_type == "continuous") and not isinstance(
            raw, TeamCleanerEnv
        ):
            raise ValueError("TileWalkFollower drives the continuous cleaner (robolab/Cleaner-v0)")
        tiles = [tuple(t) for t in tiles]
        if not tiles:
            raise ValueError("the walk has no tiles")
        for a, b in zip(tiles, tiles[1:], strict=False):
            if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1:
                raise ValueError(f"tiles {a} and {b} of the walk are not neighbours")
        self.env = raw
        self.tiles = tiles
        self.points = [raw.frame.center(t) for t in tiles]
        self.turn_in_place = turn_in_place
        self.reset()

    def reset(self) -> None:
        self.index = 1 if len(self.points) > 1 else 0

    @property
    def finished(self) -> bool:
        return self.index >= len(self.points)

    def advance(self, x: float, y: float) -> None:
        """Move on past every walk point within 6 cm of (x, y)."""
        while not self.finished:
            tx, ty = self.points[self.index]
            if math.hypot(tx - x, ty - y) > 0.06:
                break
            self.index += 1

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x, y = float(obs[0]), float(obs[1])
        heading = math.atan2(obs[3], obs[2])
        self.advance(x, y)
        if self.finished:
            return np.zeros(2, dtype=np.float32)
        tx, ty = self.points[self.index]
        distance = math.hypot(tx - x, ty - y)
        error = wrap_angle(math.atan2(ty - y, tx - x) - heading)
        if abs(error) > self.turn_in_place:
            v, w = 0.0, float(np.clip(4.0 * error, -3.0, 3.0))
        else:
            turning_next = self._turn_after(self.index)
            speed = 0.4 if not turning_next else float(np.clip(1.2 * distance + 0.08, 0.08, 0.4))
            v, w = speed * math.cos(error), float(np.clip(5.0 * error, -3.0, 3.0))
        return np.array(self.env.wheel_speeds(v, w), dtype=np.float32)

    def _turn_after(self, i: int) -> bool:
        """Whether the walk changes direction (or ends) at point i."""
        if i + 1 >= len(self.points) or i == 0:
            return True
        (r0, c0), (r1, c1), (r2, c2) = self.tiles[i - 1], self.tiles[i], self.tiles[i + 1]
        return (r1 - r0, c1 - c0) != (r2 - r1, c2 - c1)


class TileMoveDriver:
    """A tile-move policy driving the continuous cleaner's wheels through the tile-move
    controller (:class:`robolab.envs.tile_moves.TileMove`): ``obs -> wheel commands`` in
    [-1, 1] for a :class:`robolab.envs.cleaner_maps.CleanerMapsEnv` with
    ``action_type="continuous"`` and the maps observation (``robolab/CleanerMaps-v0``).

    ``tile_policy`` is a policy of the tile-move env (``robolab/CleanerTiles-v0``): it takes
    that env's observation (the same maps; the vector's first ``n + 4`` entries and whether
    the last move was blocked) and returns a move. At a tile centre the driver asks it for a
    move, then commands the wheel speeds the controller would, one 50 ms control step at a
    time, until the move ends: the tile cleaner as it runs in MuJoCo, with one decision per
    move. Its state (the tile it moves from, the heading its moves are relative to, the move
    under way) follows the robot whoever drives it: when the robot strays onto another tile
    the move is dropped and the driver decides again from where the robot is.

    Call :meth:`reset` after every ``env.reset`` (an evaluation does: ``policy.reset``), then
    once per step with the step's observation. ``decisions`` counts the moves since the reset.
    The maps the tile policy sees are the wheel env's: a policy trained with
    ``obstacles="known"`` wants an env with the same setting.
    """

    def __init__(self, env: gym.Env, tile_policy: Callable[[dict[str, np.ndarray]], Any]) -> None:
        from robolab.envs.cleaner_maps import CleanerMapsEnv

        raw = env.unwrapped
        if not isinstance(raw, CleanerMapsEnv) or raw.action_type != "continuous":
            raise ValueError(
                "TileMoveDriver drives the continuous maps cleaner (robolab/CleanerMaps-v0)"
            )
        if raw.observation_kind != "maps":
            raise ValueError("TileMoveDriver needs the maps observation (observation='maps')")
        self.env = raw
        self.tile_policy = tile_policy
        self._vector = len(raw.range_sensor_names) + 4
        self.reset()

    def reset(self) -> None:
        raw = self.env
        self._bumper = raw.model.geom("body").id  # the model is rebuilt with each room
        self._tile = raw.layout.entrance
        self._heading = raw.heading_index()
        self._move: TileMove | None = None
        self._blocked = False
        self.decisions = 0

    def _decide(self, obs: dict[str, np.ndarray], x: float, y: float) -> None:
        raw = self.env
        here = raw.frame.tile_at(x, y)
        if here != self._tile and raw.layout.is_free(here):
            self._tile = here  # pushed or driven off its tile: move on from where it is
        # The tile env's vector: the wheel env's first n + 4 entries (not tile_pose's) and
        # whether the last move was blocked.
        vector = np.append(obs["vector"][: self._vector], np.float32(self._blocked))
        move = int(np.asarray(self.tile_policy({"maps": obs["maps"], "vector": vector})))
        target, self._heading = tile_target(self._tile, self._heading, move)
        on_map = 0 <= target[0] < raw.layout.height and 0 <= target[1] < raw.layout.width
        self._move = TileMove(
            raw.frame, self._tile, target, self._heading, raw.dt, refuse=not on_map
        )
        self._blocked = True  # until the move reaches its tile
        self.decisions += 1

    def _finish(self) -> None:
        assert self._move is not None
        if self._move.reached:
            self._tile, self._blocked = self._move.target, False
        self._move = None

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        raw = self.env
        x, y = raw.robot_position()
        h = raw.robot_heading()
        yaw_rate = raw.body_velocity()[2]
        move = self._move
        if move is not None and raw.frame.tile_at(x, y) not in (move.tile, move.target):
            self._move = None  # the robot strayed: decide again from its tile
            self._heading = raw.heading_index()
        # A move can end at once (already on its target): at most a few in one step.
        for _ in range(4):
            if self._move is None:
                self._decide(obs, x, y)
            move = self._move
            assert move is not None
            if move.driving:
                tx, ty = move.target_center
                if bumper_blocked_towards(raw.data, self._bumper, x, y, math.atan2(ty - y, tx - x)):
                    move.bump()
            command = move.command(x, y, h, yaw_rate)
            if command is not None:
                return np.array(raw.wheel_speeds(*command), dtype=np.float32)
            self._finish()
        return np.zeros(2, dtype=np.float32)


class RandomBounce:
    """The naive household robot vacuum: drive straight until something is close ahead,
    then spin in place by a random angle and drive on (seeded).

    Works from the observation alone: it watches the rangefinders ahead (``range_0`` and its
    two neighbours in the ring) of ``robolab/Cleaner-v0``.
    """

    def __init__(self, env: gym.Env, seed: int | None = None, clearance: float = 0.08) -> None:
        from robolab.envs.cleaner import CleanerEnv
        from robolab.envs.team_cleaner import TeamCleanerEnv

        raw = env.unwrapped
        # A team robot's observation starts as Cleaner-v0's: one bouncer drives one robot.
        if not (isinstance(raw, CleanerEnv) and raw.action_type == "continuous") and not isinstance(
            raw, TeamCleanerEnv
        ):
            raise ValueError("RandomBounce drives the continuous cleaner (robolab/Cleaner-v0)")
        self.rng = np.random.default_rng(seed)
        self.clearance = clearance
        n = len(raw.range_sensor_names)
        self._ahead = [7, 7 + 1, 7 + n - 1]  # range_0, range_1, range_{n-1} in the observation
        self._spin_steps = 0
        self._direction = 1.0

    def reset(self) -> None:
        self._spin_steps = 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self._spin_steps > 0:
            self._spin_steps -= 1
            return np.array([-self._direction, self._direction], dtype=np.float32) * 0.6
        if min(float(obs[i]) for i in self._ahead) < self.clearance:
            self._direction = float(self.rng.choice([-1.0, 1.0]))
            # At 0.6 of full wheel speed the robot spins at about 2.1 rad/s: 0.05 s steps.
            angle = self.rng.uniform(math.pi / 2, 3 * math.pi / 2)
            self._spin_steps = int(angle / (2.1 * 0.05))
            return self(obs)
        return np.ones(2, dtype=np.float32)


# -- teams (robolab.envs.team_cleaner) ---------------------------------------------------------
def team_walks(layout: Any, robots: int) -> tuple[tuple[Tile, ...], ...]:
    """``robots`` walks from the entrance back to it that together pass over every free tile.

    The exact team plan (``robolab.planning.team_coverage``) where it exists; otherwise the
    single-robot exact walk cut into ``robots`` pieces of about equal length, each joined to
    the entrance at both ends by a shortest path.
    """
    return _team_walks(layout.without_push_tiles(), robots)


@functools.lru_cache(maxsize=32)  # a layout's plan is solved once per process
def _team_walks(layout: Any, robots: int) -> tuple[tuple[Tile, ...], ...]:
    from robolab import planning

    team_coverage = getattr(planning, "team_coverage", None)
    if team_coverage is not None:
        return tuple(tuple(map(tuple, w)) for w in team_coverage(layout, robots).walks)
    # A generous limit: on a loaded machine seed-office's proof took over 60 s; past the
    # limit, the best covering walk found (best_effort) still covers every tile.
    tiles = list(planning.exact_coverage(layout, 300.0, best_effort=True).tiles)
    entrance = layout.entrance
    cuts = [round(len(tiles) * i / robots) for i in range(robots + 1)]
    walks = []
    for a, b in zip(cuts, cuts[1:], strict=False):
        piece = tiles[a : max(b, a + 1)]
        there = planning.shortest_path(layout, entrance, piece[0])
        back = planning.shortest_path(layout, piece[-1], entrance)
        walks.append(tuple(there[:-1] + piece + back[1:]))
    return tuple(walks)


Tile = tuple[int, int]


class TeamWalkFollower:
    """Drive the k robots of a :class:`robolab.envs.team_cleaner.TeamCleanerEnv` along k
    tile walks, one :class:`TileWalkFollower` a robot, without robot-robot collisions.

    The rule: a robot holds the tile it last reached and, once granted, the next tile of its
    walk; it drives only between tiles it holds. It asks for its next tile when it reaches
    the current one, and gets it if no teammate holds it (and, for the entrance, while no
    robot still waits to enter); otherwise it stops and asks again every step. Asking goes
    in agent order (robot 0 first), so the priority is deterministic. Two robots held in a
    cycle (head-on in a corridor: each wants the tile the other holds) would wait forever:
    the robot of lower priority (higher index) in the cycle steps aside to a free
    neighbour tile that no one holds and that is not among the next tiles of the robot it
    yields to, and comes back after. A robot whose walk ends on the entrance leaves the
    room there (:meth:`TeamCleanerEnv.leave`), so the entrance never stays blocked.

    Robot centres are then always on the segment between the centres of two tiles they
    hold, and segments of disjoint tile pairs are at least one tile (0.5 m) apart, more than
    the two bodies' 0.34 m.

    Call with the env's observations dict; returns the actions dict.
    """

    def __init__(self, env: Any, walks: Any) -> None:
        from robolab.envs.team_cleaner import TeamCleanerEnv

        raw = getattr(env, "unwrapped", env)
        if not isinstance(raw, TeamCleanerEnv):
            raise ValueError("TeamWalkFollower drives robolab/TeamCleaner-v0's robots")
        walks = [list(map(tuple, w)) for w in walks]
        if len(walks) != raw.robots:
            raise ValueError(f"need one walk per robot ({raw.robots}), got {len(walks)}")
        self.env = raw
        self.walks = walks
        self.reset()

    def reset(self) -> None:
        self.followers = [TileWalkFollower(self.env, w) for w in self.walks]
        self.held: list[set[Tile]] = [set() for _ in self.walks]
        self.started = [False] * len(self.walks)
        self.detours = 0

    def _reached(self, i: int) -> Tile:
        f = self.followers[i]
        return f.tiles[max(f.index - 1, 0)]

    def _wanted(self, i: int) -> Tile | None:
        f = self.followers[i]
        return None if f.finished else f.tiles[f.index]

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        env = self.env
        agents = env.possible_agents
        stop = np.zeros(2, dtype=np.float32)
        actions: dict[str, np.ndarray] = {}
        waiting_to_enter = any(
            not env.in_room(a) and a in env.agents and not self.started[i]
            for i, a in enumerate(agents)
        )
        for i, agent in enumerate(agents):
            if agent not in observations or not env.in_room(agent):
                self.held[i] = set()
                continue
            f = self.followers[i]
            obs = observations[agent]
            if not self.started[i]:
                self.started[i] = True
                f.reset()
                if env.starts is not None:
                    f.index = 0  # starting on its first tile: nothing to reach first
            before = f.index
            f.advance(float(obs[0]), float(obs[1]))
            if f.index != before or not self.held[i]:
                self.held[i] = {self._reached(i)}
        entrance = env.layout.entrance
        moving = set()
        for i, agent in enumerate(agents):
            if agent not in observations or not env.in_room(agent):
                continue
            f = self.followers[i]
            if f.finished:
                if self._reached(i) == entrance and env.robot_tile(i) == entrance:
                    env.leave(agent)
                    self.held[i] = set()
                continue
            want = self._wanted(i)
            if want in self.held[i]:
                moving.add(i)
                continue
            taken = any(want in self.held[j] for j in range(len(agents)) if j != i)
            if not taken and not (want == entrance and waiting_to_enter):
                self.held[i].add(want)
                moving.add(i)
        self._break_cycles(moving)
        for i, agent in enumerate(agents):
            if agent not in observations:
                continue
            if i in moving:
                actions[agent] = self.followers[i](observations[agent])
            else:
                actions[agent] = stop.copy()
        return actions

    def _holder(self, tile: Tile, but: int) -> int | None:
        for j, held in enumerate(self.held):
            if j != but and tile in held:
                return j
        return None

    def _break_cycles(self, moving: set[int]) -> None:
        """Find robots waiting on each other in a cycle; the lowest-priority one steps aside."""
        waits = {}
        for i in range(len(self.walks)):
            want = self._wanted(i)
            if i in moving or want is None or not self.held[i]:
                continue
            j = self._holder(want, i)
            if j is not None:
                waits[i] = j
        for start in sorted(waits):
            seen, i = [], start
            while i in waits and i not in seen:
                seen.append(i)
                i = waits[i]
            if i != start:
                continue
            for loser in sorted(seen, reverse=True):
                if self._step_aside(loser, waits[loser]):
                    moving.add(loser)
                    return

    def _step_aside(self, i: int, winner: int) -> bool:
        """Robot ``i`` backs out of ``winner``'s way: along a shortest path over tiles no
        teammate holds to the nearest free tile off the winner's next tiles, then back."""
        from collections import deque

        f = self.followers[i]
        here = self._reached(i)
        g = self.followers[winner]
        ahead = set(g.tiles[max(g.index - 1, 0) : g.index + 6])
        layout = self.env.layout
        parent: dict[Tile, Tile | None] = {here: None}
        queue = deque([here])
        while queue:
            tile = queue.popleft()
            if tile != here and tile not in ahead and tile != layout.entrance:
                path = [tile]
                while parent[path[-1]] is not None:
                    path.append(parent[path[-1]])  # type: ignore[arg-type]
                path.reverse()  # here ... tile
                # here -> ... -> tile -> ... -> here, then on along the walk.
                detour = path[1:] + path[-2::-1]
                f.tiles[f.index : f.index] = detour
                f.points[f.index : f.index] = [self.env.frame.center(t) for t in detour]
                self.held[i].add(path[1])
                self.detours += 1
                return True
            for nxt in layout.neighbours(tile):
                if nxt not in parent and self._holder(nxt, i) is None:
                    parent[nxt] = tile
                    queue.append(nxt)
        return False


class TeamBounce:
    """One :class:`RandomBounce` a robot of a team env (the naive baseline), seeded per robot."""

    def __init__(self, env: Any, seed: int | None = None) -> None:
        raw = getattr(env, "unwrapped", env)
        base = 0 if seed is None else seed
        self.bouncers = {a: RandomBounce(raw, base + i) for i, a in enumerate(raw.possible_agents)}

    def reset(self) -> None:
        for b in self.bouncers.values():
            b.reset()

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {a: self.bouncers[a](o) for a, o in observations.items()}


class TeamRandom:
    """Every robot of a team acts at random, each from its own seeded action space."""

    def __init__(self, env: Any, seed: int | None = None) -> None:
        self.spaces = {a: env.action_space(a) for a in env.possible_agents}
        for i, space in enumerate(self.spaces.values()):
            space.seed(None if seed is None else seed + i)

    def __call__(self, observations: dict[str, Any]) -> dict[str, Any]:
        return {a: self.spaces[a].sample() for a in observations}


# The built-in policies of a team env: the team follower on the team walks, one random bounce a
# robot, every robot at random.
TEAM_POLICIES = ("exact", "bounce", "random")


def builtin_team_policy(name: str, env: Any, seed: int | None = None) -> Any:
    """A team env's built-in policy by name (observations dict -> actions dict): ``exact``
    (:class:`TeamWalkFollower` on :func:`team_walks` of the env's room), ``bounce``
    (:class:`TeamBounce`) or ``random`` (:class:`TeamRandom`)."""
    from robolab.envs.team_grid import TeamGridEnv

    if name in ("exact", "bounce") and isinstance(getattr(env, "unwrapped", env), TeamGridEnv):
        raise ValueError(
            f"the built-in policy {name!r} drives the cleaner teams (robolab/TeamCleaner-v0, "
            "robolab/TeamCleanerTiles-v0); robolab/TeamGrid-v0 takes 'random' or a team run"
        )
    if name == "exact":
        return TeamWalkFollower(env, team_walks(env.layout, env.robots))
    if name == "bounce":
        return TeamBounce(env, seed)
    if name == "random":
        return TeamRandom(env, seed)
    raise ValueError(
        f"the built-in policies of a team env are {', '.join(TEAM_POLICIES)}, not {name!r}"
    )
