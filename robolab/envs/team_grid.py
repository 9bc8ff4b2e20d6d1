"""TeamGrid: k cleaning robots on GridRoom's tiles, one shared coverage grid (PettingZoo)."""

from __future__ import annotations

import operator
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from robolab.checks import MAX_EPISODE_STEPS, check_number
from robolab.envs.base import warn_no_render_mode
from robolab.envs.grid_room import (
    OBSERVATIONS,
    TileCodec,
    check_rewards,
    draw_disc,
    draw_room,
    grid_layout,
)
from robolab.layouts import Layout, Tile

__all__ = ["MAX_ROBOTS", "TEAM_COLOURS", "TeamGridEnv", "resolve_moves"]

MAX_ROBOTS = 4
# One colour per robot, apart from the map's own colours (walls black, floor grey, cleaned
# light blue, entrance green border).
TEAM_COLOURS: tuple[tuple[int, int, int], ...] = (
    (30, 80, 200),
    (230, 120, 0),
    (150, 40, 170),
    (200, 30, 60),
)
_INT_TYPES = frozenset((int, np.int64, np.int32, np.intp))


def resolve_moves(
    pos: list[Any], dest: list[Any], shared: Any, *, follow: bool = True
) -> list[bool]:
    """Which robots' moves go ahead when all move at once: the conflict rule.

    ``pos[i]``/``dest[i]`` are robot i's tile now and the tile its action leads to (its own
    tile when it bumps); ``shared`` is the one tile that holds any number of robots (the
    entrance; None: no such tile). Robots are stopped, never moved, until nothing changes, so
    the result does not depend on the order of the checks:

    * two robots that would swap tiles both stay (they would pass through each other);
    * of robots that would end on one tile (not ``shared``), the lowest index goes, the rest stay;
    * a robot whose tile-to-be holds a robot that stays, stays (unless it is ``shared``).

    A robot may follow one that moves on, so chains and cycles of three or more move together.
    ``follow=False`` (robots with bodies, whose moves take different times): a robot whose
    tile-to-be holds any robot now stays, so no robot drives into one still leaving.
    """
    k = len(pos)
    go = [dest[i] != pos[i] for i in range(k)]
    changed = True
    while changed:
        changed = False
        for i in range(k):
            if not go[i]:
                continue
            d = dest[i]
            for j in range(k):
                if j == i:
                    continue
                swap = go[j] and dest[j] == pos[i] and pos[j] == d
                claimed = go[j] and j < i and dest[j] == d and d != shared
                occupied = (not go[j] or not follow) and pos[j] == d and d != shared
                if swap or claimed or occupied:
                    go[i], changed = False, True
                    break
    return go


class TeamGridEnv(ParallelEnv):
    """
    ## Description
    ``robots`` cleaning robots ``robot_0 .. robot_{k-1}`` on the tiles of a room map
    (:mod:`robolab.layouts`, as :class:`robolab.envs.grid_room.GridRoomEnv`), all moving at
    once, one tile per step, with one shared coverage grid: a tile is cleaned where any robot
    ends a move, and counts once however many robots clean it. The team's task is GridRoom's
    coverage task: every free tile cleaned, and every robot back on the entrance. A PettingZoo
    ``ParallelEnv``; ``robolab.team.aec(env)`` gives the AEC form. Push tiles count as floor
    here (no pushes) and there are no sensing errors: the env is deterministic.

    **Conflict rule** (:func:`resolve_moves`, deterministic): robots that would swap tiles
    both stay; of robots that would end on one tile, the lowest index moves and the others
    stay; a robot cannot move onto a tile whose robot stays. A robot may follow a teammate
    that moves on. The entrance is the doorway: it holds any number of robots, so they all
    start there and enter one after another (lowest index first) by the same rule. A robot
    stopped by a teammate has ``info["blocked"]`` True and pays ``reward_bump``.

    ## Action Space
    Per robot ``Discrete(4)``: 0 up (north), 1 down, 2 left (west), 3 right.

    ## Observation Space
    Per robot ``Discrete(m * n**(k-1))`` with ``teammates=True`` (else ``Discrete(m)``):
    ``code * n**(k-1) + sum_j p_j n**j`` where ``code`` is GridRoom's observation of the robot
    on its own tile with the team's cleaned mask (``observation`` as GridRoom's: ``position``,
    ``neighbours``, ``visited`` or ``frontier``, ``m`` values), and ``p_j`` the free-tile index
    of the j-th teammate in agent order (a robot that has finished counts as on the entrance).

    ## Rewards
    Per robot, GridRoom's maze rewards, exactly one term a step, each in ``info``:
    ``reward_move`` for a move onto a tile not cleaned before this step, ``reward_revisit``
    onto a cleaned one, ``reward_bump`` for a bump into a wall or the map edge or a move
    refused by the conflict rule, ``reward_complete`` instead of that for the step at whose
    end the robot stands on the entrance with every tile cleaned. ``team_reward=True`` gives
    every robot the sum over the robots of the step. ``info`` also has ``tile``, ``blocked``,
    ``cleaned`` (team count), ``coverage`` (fraction of free tiles) and ``step``.

    ## Starting State
    Every robot on the entrance (or on ``starts``: one free tile each, the entrance may
    repeat, others not), those tiles cleaned.

    ## Episode End
    Termination per robot: it stands on the entrance once every tile is cleaned; it then
    leaves ``agents``. Truncation: all robots left after ``max_steps`` steps.

    ## Arguments
    | Name              | Type          | Default         | Meaning                                     |
    |-------------------|---------------|-----------------|---------------------------------------------|
    | `robots`          | int           | 2               | robots, 1 to 4                              |
    | `layout`          | str or Layout | `"seed-room-a"` | built-in name, map text, file or `Layout`   |
    | `starts`          | list or None  | None            | one (row, col) per robot; None: the entrance |
    | `team_reward`     | bool          | False           | every robot gets the team's total           |
    | `observation`     | str           | `"position"`    | GridRoom's observation of the own tile      |
    | `teammates`       | bool          | True            | the teammates' tiles are in the observation |
    | `max_steps`       | int           | 1000            | truncation                                  |
    | `reward_move`     | float         | -0.05           | move onto a tile not yet cleaned            |
    | `reward_revisit`  | float         | -0.25           | move onto a cleaned tile                    |
    | `reward_bump`     | float         | -0.5            | bump, or a move refused by the conflict rule |
    | `reward_complete` | float         | 1.0             | on the entrance with every tile cleaned     |
    | `render_mode`     | str or None   | None            | `"rgb_array"`: the map, each robot's trail in its colour |
    | `tile_pixels`     | int           | 32              | pixels per tile side (4 to 4096), reduced to fit 4096 px |

    ## Version History
    * v0: initial version.
    """

    metadata: dict[str, Any] = {
        "name": "team_grid_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        robots: int = 2,
        layout: str | Path | Layout = "seed-room-a",
        starts: list[Tile] | None = None,
        team_reward: bool = False,
        observation: str = "position",
        teammates: bool = True,
        max_steps: int = 1000,
        reward_move: float = -0.05,
        reward_revisit: float = -0.25,
        reward_bump: float = -0.5,
        reward_complete: float = 1.0,
        render_mode: str | None = None,
        tile_pixels: int = 32,
    ) -> None:
        k = check_number("robots", robots, 1, MAX_ROBOTS, integer=True)
        max_steps = check_number("max_steps", max_steps, 1, MAX_EPISODE_STEPS, integer=True)
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        self._rewards = check_rewards(
            reward_move=reward_move,
            reward_revisit=reward_revisit,
            reward_bump=reward_bump,
            reward_complete=reward_complete,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        lay, tile_pixels = grid_layout(layout, render_mode, tile_pixels, "TeamGrid")
        lay = lay.without_push_tiles()
        self._codec = TileCodec(lay, observation, lay.entrance)
        self._layout, self._k, self._n = lay, k, self._codec.n
        self._entrance = lay.index[lay.entrance]
        self._starts = self._check_starts(starts)
        self._team_reward, self._teammates = bool(team_reward), bool(teammates)
        self._max_steps = max_steps
        self.render_mode, self._tile_pixels = render_mode, tile_pixels
        self.possible_agents = [f"robot_{i}" for i in range(k)]
        self.agents: list[str] = []
        size = self._codec.size * (self._n ** (k - 1) if self._teammates else 1)
        self._observation_spaces = {a: spaces.Discrete(size) for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(4) for a in self.possible_agents}
        self._full = (1 << self._n) - 1
        self._pos = list(self._starts)
        self._mask, self._steps = 0, 0
        self._done = [False] * k
        self._trails: list[list[int]] = [[p] for p in self._pos]
        self.np_random, _ = seeding.np_random(None)

    def _check_starts(self, starts: Any) -> list[int]:
        lay, k = self._layout, self._k
        if starts is None:
            return [self._entrance] * k
        try:
            tiles = [tuple(int(v) for v in t) for t in starts]
        except (TypeError, ValueError):
            raise ValueError(f"starts must be a list of (row, col) tiles, got {starts!r}") from None
        if len(tiles) != k or any(len(t) != 2 for t in tiles):
            raise ValueError(
                f"starts must give one (row, col) tile per robot ({k}), got {starts!r}"
            )
        out = []
        for t in tiles:
            if t not in lay.index:
                raise ValueError(f"start {t} (row, col from 0) is not a free tile of {lay.name!r}")
            p = lay.index[t]  # type: ignore[index]
            if p != self._entrance and p in out:
                raise ValueError(
                    f"starts put two robots on {t}; only the entrance {lay.entrance} holds several"
                )
            out.append(p)
        return out

    # -- spaces and state ----------------------------------------------------------------
    # One space object per agent, returned every time (PettingZoo's test checks identity).
    def observation_space(self, agent: str) -> spaces.Discrete:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_spaces[agent]

    @property
    def layout(self) -> Layout:
        return self._layout

    @property
    def robots(self) -> int:
        return self._k

    @property
    def max_steps(self) -> int:
        """Steps of an episode before it is truncated."""
        return self._max_steps

    @property
    def team_reward(self) -> bool:
        return self._team_reward

    @property
    def steps(self) -> int:
        """Steps taken this episode: the team's makespan once every robot has finished."""
        return self._steps

    @property
    def free_tile_count(self) -> int:
        return self._n

    def positions(self) -> dict[str, Tile]:
        """Every robot's tile (finished robots: the entrance)."""
        tiles = self._layout.free_tiles
        return {a: tiles[p] for a, p in zip(self.possible_agents, self._pos, strict=True)}

    def cleaned_mask(self) -> np.ndarray:
        """Bool array over ``layout.free_tiles``: which tiles the team has cleaned."""
        return self._codec.bits(self._mask)

    def trails(self) -> dict[str, tuple[Tile, ...]]:
        """Every robot's tiles this episode, one per step it was in the room (waits repeat)."""
        tiles = self._layout.free_tiles
        return {
            a: tuple(tiles[p] for p in trail)
            for a, trail in zip(self.possible_agents, self._trails, strict=True)
        }

    def _observe(self, i: int) -> np.int64:
        # NumPy integers of the space's dtype, as PettingZoo's AEC api_test wants.
        code = self._codec.encode(self._pos[i], self._mask)
        if not self._teammates:
            return np.int64(code)
        others = [p for j, p in enumerate(self._pos) if j != i]
        n = self._n
        return np.int64(code * n ** (self._k - 1) + sum(p * n**j for j, p in enumerate(others)))

    def _info(self, i: int, terms: tuple[float, float, float, float], blocked: bool) -> dict:
        cleaned = self._mask.bit_count()
        names = ("reward_move", "reward_revisit", "reward_bump", "reward_complete")
        return dict(zip(names, terms, strict=True)) | {
            "tile": self._layout.free_tiles[self._pos[i]],
            "blocked": blocked,
            "cleaned": cleaned,
            "coverage": cleaned / self._n,
            "step": self._steps,
        }

    # -- episode -------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.int64], dict[str, dict]]:
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)  # nothing random yet: kept for wrappers
        self.agents = list(self.possible_agents)
        self._pos = list(self._starts)
        self._mask = 0
        for p in self._pos:
            self._mask |= 1 << p
        self._steps, self._done = 0, [False] * self._k
        self._trails = [[p] for p in self._pos]
        zero = (0.0, 0.0, 0.0, 0.0)
        obs = {a: self._observe(i) for i, a in enumerate(self.possible_agents)}
        return obs, {a: self._info(i, zero, False) for i, a in enumerate(self.possible_agents)}

    def _action(self, agent: str, action: Any) -> int:
        if type(action) in _INT_TYPES and 0 <= action < 4:
            return int(action)
        try:
            a = operator.index(action)
        except TypeError:
            raise ValueError(
                f"{agent}: expected an integer action in [0, 3], got {action!r} "
                f"({type(action).__name__})"
            ) from None
        if not 0 <= a < 4:
            raise ValueError(f"{agent}: expected an integer action in [0, 3], got {a}")
        return a

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError(
                "step() with no robots left: the episode is over (or reset() was never "
                "called); call reset() first"
            )
        live = [self.possible_agents.index(a) for a in self.agents]
        missing = [self.possible_agents[i] for i in live if self.possible_agents[i] not in actions]
        if missing:
            raise ValueError(f"step() needs an action for every robot in agents; missing {missing}")
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise ValueError(f"actions for robots not in agents: {unknown} (agents: {self.agents})")
        acts = {
            i: self._action(self.possible_agents[i], actions[self.possible_agents[i]]) for i in live
        }
        self._steps += 1
        # Finished robots have left the room: they take no part in conflicts.
        pos = [self._pos[i] for i in live]
        dest = []
        for i, p in zip(live, pos, strict=True):
            j = self._codec.next[p][acts[i]]
            dest.append(p if j < 0 else j)
        go = resolve_moves(pos, dest, self._entrance)
        before = self._mask
        terms: dict[int, tuple[float, float, float, float]] = {}
        blocked: dict[int, bool] = {}
        rw = self._rewards
        for slot, i in enumerate(live):
            bumped = dest[slot] == pos[slot]
            blocked[i] = not bumped and not go[slot]
            if go[slot]:
                self._pos[i] = dest[slot]
                self._mask |= 1 << dest[slot]
                revisit = (before >> dest[slot]) & 1
                terms[i] = (
                    (0.0, rw["reward_revisit"], 0.0, 0.0)
                    if revisit
                    else (rw["reward_move"], 0.0, 0.0, 0.0)
                )
            else:
                terms[i] = (0.0, 0.0, rw["reward_bump"], 0.0)
            self._trails[i].append(self._pos[i])
        clean = self._mask == self._full
        for i in live:
            if clean and self._pos[i] == self._entrance:
                terms[i] = (0.0, 0.0, 0.0, rw["reward_complete"])
                self._done[i] = True
        total = sum(sum(t) for t in terms.values())
        truncate = self._steps >= self._max_steps
        obs, rewards, terminated, truncated, infos = {}, {}, {}, {}, {}
        for i in live:
            a = self.possible_agents[i]
            obs[a] = self._observe(i)
            rewards[a] = total if self._team_reward else sum(terms[i])
            terminated[a] = self._done[i]
            truncated[a] = truncate and not self._done[i]
            infos[a] = self._info(i, terms[i], blocked[i])
        self.agents = [a for a in self.agents if not (terminated[a] or truncated[a])]
        return obs, rewards, terminated, truncated, infos

    # -- rendering -----------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode()
            return None
        t, tiles = self._tile_pixels, self._layout.free_tiles
        frame = draw_room(self._layout, self.cleaned_mask(), t)
        w = max(1, t // 8)
        for i, trail in enumerate(self._trails):
            colour = TEAM_COLOURS[i]
            for p, q in zip(trail, trail[1:], strict=False):
                (r0, c0), (r1, c1) = sorted((tiles[p], tiles[q]))
                top, left = r0 * t + t // 2 - w, c0 * t + t // 2 - w
                frame[top : r1 * t + t // 2 + w, left : c1 * t + t // 2 + w] = colour
        for i, p in enumerate(self._pos):
            if not self._done[i]:
                draw_disc(frame, tiles[p], t, (40, 40, 40), 0.35)
                draw_disc(frame, tiles[p], t, TEAM_COLOURS[i], 0.27)
        return frame

    def close(self) -> None:
        pass
