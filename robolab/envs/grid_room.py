"""GridRoom: a cleaning robot's room as a tile grid, for tabular learning and exact questions."""

from __future__ import annotations

import operator
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from robolab.checks import check_number
from robolab.envs.base import STEP_BEFORE_RESET, ResetNeeded, episode_over, warn_no_render_mode
from robolab.generate import LayoutSource
from robolab.layouts import ENTRANCE, EXIT, MOVES, PUSH, Layout, Tile
from robolab.render import MAX_FRAME_SIDE

__all__ = [
    "BLOCKED_CODE",
    "CLEANED_CODE",
    "FREE_CODE",
    "MAX_MODEL_STATES",
    "MAX_VISITED_TILES",
    "MIN_TILE_PIXELS",
    "OBSERVATIONS",
    "TASKS",
    "DecodedState",
    "GridRoomEnv",
    "Outcome",
    "TileCodec",
    "check_rewards",
    "draw_disc",
    "draw_room",
    "grid_layout",
]

TASKS = ("coverage", "goal")
OBSERVATIONS = ("position", "neighbours", "visited", "frontier")
BLOCKED_CODE, FREE_CODE, CLEANED_CODE = 0, 1, 2  # a neighbour's status in "neighbours"
MAX_VISITED_TILES = 40
MAX_MODEL_STATES = 2048
_INT_TYPES = frozenset((int, np.int64, np.int32, np.intp))
# Walls, floor, no-entry, then the push tiles Y B R G in their colours.
_COLOURS = {"#": (0, 0, 0), ".": (200, 200, 200), "X": (255, 140, 0), "Y": (235, 205, 0)}
_COLOURS |= {"B": (40, 90, 220), "R": (210, 40, 40), "G": (40, 170, 60)}
_CLEANED, _ENTRANCE, _EXIT, _ROBOT = (170, 215, 240), (0, 150, 0), (220, 50, 50), (40, 40, 40)
MIN_TILE_PIXELS = 4  # fewer cannot show the robot's disc and the entrance's border


class DecodedState(NamedTuple):
    """An observation taken apart: the tile, and what the observation mode tells beyond it."""

    tile: Tile
    cleaned: np.ndarray | None  # "visited": the bool mask over free tiles, else None
    neighbours: tuple[int, int, int, int] | None  # codes up, down, left, right; not "position"


class Outcome(NamedTuple):
    """One outcome of an action in :meth:`GridRoomEnv.model_outcomes`."""

    prob: float
    p: int  # the robot's free-tile index after the step
    mask: int  # the cleaned mask after the step
    reward: float
    terminated: bool


def check_rewards(**rewards: float) -> dict[str, float]:
    """Each reward weight as a float, or a ValueError naming the one that is not a number."""
    return {name: float(check_number(name, value)) for name, value in rewards.items()}


def grid_layout(
    layout: str | Path | Layout, render_mode: str | None, tile_pixels: int, what: str
) -> tuple[Layout, int]:
    """The fixed room of a tile env and the pixels per tile its frames use.

    ``what`` names the env in messages. Refuses rooms drawn anew per episode (the observation
    size depends on the room), rooms with fewer than two free tiles, and, when rendering,
    rooms too large for frames of at most :data:`MAX_FRAME_SIDE` px.
    """
    tile_pixels = check_number(
        "tile_pixels", tile_pixels, MIN_TILE_PIXELS, MAX_FRAME_SIDE, integer=True
    )
    source = LayoutSource.from_spec(layout)  # LayoutError (a ValueError) names the fault
    if source.is_random:
        raise ValueError(
            f"{what} cannot draw a new room per episode (layout={layout!r}): its "
            "observation size depends on the room. Fix the room with a seed, e.g. "
            f"layout='{source.name}@3', or use robolab/Cleaner-v0 or -v1 for a new room "
            "at every reset"
        )
    lay = source.default
    # Frames are at most MAX_FRAME_SIDE a side: a large map gets smaller tiles, and one
    # too large for even MIN_TILE_PIXELS is refused here, before any frame is allocated.
    fit = MAX_FRAME_SIDE // max(lay.width, lay.height)
    if render_mode is not None and fit < MIN_TILE_PIXELS:
        raise ValueError(
            f"layout {lay.name!r} is {lay.width} x {lay.height} tiles: too large to draw in "
            f"frames of at most {MAX_FRAME_SIDE} px at {MIN_TILE_PIXELS} px a tile (at most "
            f"{MAX_FRAME_SIDE // MIN_TILE_PIXELS} tiles a side); use render_mode=None"
        )
    n = len(lay.free_tiles)
    if n < 2:
        raise ValueError(f"layout {lay.name!r} has {n} free tile; give the room some floor")
    return lay, min(tile_pixels, fit)


class TileCodec:
    """A robot's tile and the cleaned mask as one integer, in one of :data:`OBSERVATIONS`.

    Free tiles are indices into ``layout.free_tiles``; a mask is an int with bit i set when
    free tile i is cleaned. ``next[p][a]`` is the tile action ``a`` leads to from ``p`` (-1:
    blocked); ``goal`` is where the frontier points once every tile is cleaned (None: nowhere).
    GridRoomEnv's and TeamGridEnv's observations are this code.
    """

    def __init__(self, layout: Layout, observation: str, goal: Tile | None) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        n = len(layout.free_tiles)
        if observation == "visited" and n > MAX_VISITED_TILES:
            raise ValueError(
                f"observation='visited' has n * 2**n states and takes rooms of at most "
                f"{MAX_VISITED_TILES} free tiles; layout {layout.name!r} has {n}: use "
                "observation='position' or 'neighbours', or a smaller layout"
            )
        index = layout.index
        self.layout, self.observation, self.n = layout, observation, n
        self.k = {"position": 1, "neighbours": 81, "visited": 1 << n, "frontier": 405}[observation]
        self.size = n * self.k  # observations 0 .. size - 1
        self.next = [
            [index.get((r + dr, c + dc), -1) for dr, dc in MOVES] for r, c in layout.free_tiles
        ]
        self.goal = None if goal is None else index[goal]

    def bits(self, mask: int) -> np.ndarray:
        return np.array([(mask >> i) & 1 for i in range(self.n)], dtype=bool)

    def codes(self, p: int, mask: int) -> tuple[int, int, int, int]:
        return tuple(  # type: ignore[return-value]
            BLOCKED_CODE if j < 0 else CLEANED_CODE if (mask >> j) & 1 else FREE_CODE
            for j in self.next[p]
        )

    def encode(self, p: int, mask: int) -> int:
        if self.observation == "position":
            return p
        if self.observation == "visited":
            return p * self.k + mask
        u, d, left, right = self.codes(p, mask)
        code = 27 * u + 9 * d + 3 * left + right
        if self.observation == "neighbours":
            return p * 81 + code
        return p * 405 + code * 5 + self.frontier_move(p, mask)

    def frontier_move(self, p: int, mask: int) -> int:
        """1 + the first move of a shortest path to the nearest uncleaned tile (0 if none left
        and already at the goal). The search runs over cleaned tiles, which the robot has seen."""
        first: dict[int, int] = {p: -1}
        queue = [p]
        for q in queue:  # breadth-first: queue grows while we walk it
            for move, j in enumerate(self.next[q]):
                if j < 0 or j in first:
                    continue
                first[j] = move if q == p else first[q]
                if not (mask >> j) & 1:
                    return first[j] + 1
                queue.append(j)
        if self.goal is None or self.goal == p or self.goal not in first:
            return 0
        return first[self.goal] + 1


def draw_room(layout: Layout, cleaned: np.ndarray, t: int) -> np.ndarray:
    """An RGB frame of the map at ``t`` px a tile, cleaned tiles (bool over free tiles) shaded."""
    frame = np.empty((layout.height * t, layout.width * t, 3), dtype=np.uint8)
    for r, row in enumerate(layout.rows):
        for c, ch in enumerate(row):
            cell = frame[r * t : (r + 1) * t, c * t : (c + 1) * t]
            i = layout.index.get((r, c))
            done = i is not None and cleaned[i]
            cell[:] = _CLEANED if done and ch not in PUSH else _COLOURS.get(ch, _COLOURS["."])
            if ch in PUSH and done:
                cell[t // 4 : t - t // 4, t // 4 : t - t // 4] = _CLEANED
            if ch == EXIT:
                cell[:] = (cell * 0.5 + np.array(_EXIT) * 0.5).astype(np.uint8)
            if ch == ENTRANCE:
                b = max(1, t // 10)
                cell[:b], cell[-b:], cell[:, :b], cell[:, -b:] = (_ENTRANCE,) * 4
    return frame


def draw_disc(
    frame: np.ndarray,
    tile: Tile,
    t: int,
    colour: tuple[int, int, int] = _ROBOT,
    radius: float = 0.35,
) -> None:
    """Paint a disc of ``radius`` tiles on ``tile``'s centre, in place."""
    r, c = tile
    yy, xx = np.mgrid[0:t, 0:t] + 0.5
    disc = (yy - t / 2) ** 2 + (xx - t / 2) ** 2 <= (radius * t) ** 2
    frame[r * t : (r + 1) * t, c * t : (c + 1) * t][disc] = colour


class GridRoomEnv(gym.Env):
    """
    ## Description
    A tile map of a room (:mod:`robolab.layouts`): walls ``#``, floor ``.``, an entrance ``E``
    in the outer wall, optionally an exit ``O``, no-entry tiles ``X`` and push tiles
    ``Y B R G`` (down, up, right, left). The robot moves one tile per step. ``coverage``: clean
    every free tile (a tile is cleaned where the robot ends a move) and leave by the entrance,
    i.e. finish a move on the entrance once all are cleaned (room cleaning). ``goal``: reach the
    exit ``O`` (maze walking, rat and food). Ending a move on a push tile pushes the robot one
    tile on with probability ``push_prob`` (if that tile is free; pushes do not chain, and a
    bump never pushes); the tile pushed from stays uncleaned. With ``sensing_error`` e, on a tile with at least one blocked
    neighbour the robot misreads, with probability e, a blocked neighbour as free and wastes
    the step (it stays, costs ``reward_bump``, ``info["wasted"]``). Not a MuJoCo model.

    ## Action Space
    ``Discrete(4)``: 0 up (north), 1 down, 2 left (west), 3 right, in the order of
    :data:`robolab.layouts.MOVES`.

    ## Observation Space
    ``n`` is the number of free tiles, ``p`` the robot's index in ``Layout.free_tiles``
    (reading order); every observation is ``p * K + extra``:

    | `observation`  | Space                   | K        | extra                                  |
    |----------------|-------------------------|----------|----------------------------------------|
    | `"position"`   | `Discrete(n)`           | 1        | 0                                      |
    | `"neighbours"` | `Discrete(n * 81)`      | 81       | `27 up + 9 down + 3 left + right`, each 0 blocked, 1 free not yet cleaned, 2 cleaned |
    | `"visited"`    | `Discrete(n * 2**n)`    | `2**n`   | cleaned mask, bit i = free tile i (n <= 40) |
    | `"frontier"`   | `Discrete(n * 405)`     | 405      | `5 * neighbours + d`: d is the first move towards the nearest tile not yet cleaned (0 none, 1 up, 2 down, 3 left, 4 right), found by breadth-first search over cleaned tiles (what the robot has seen, as in the office exercise); when all are clean, towards the entrance (coverage) or exit (goal) |

    Only ``"visited"`` is Markov for the coverage task (the others hide which tiles are left).
    ``"position"`` is Markov in the motion for the goal task, but the revisit penalty still
    depends on the history. Push tiles are never shown: the robot does not know them.

    ## Rewards
    Exactly one term a step, each in ``info`` (0 when not applied): ``reward_move`` for a move
    ending on a tile not yet cleaned, ``reward_revisit`` for one ending on a cleaned tile (after
    any push), ``reward_bump`` for bumping into a wall, a no-entry tile or the map edge (the
    robot stays) or a wasted step, and ``reward_complete`` instead of the move's cost for the
    move that completes the task. ``info`` also has ``tile``, ``cleaned`` (count),
    ``coverage`` (fraction of free tiles), ``moves`` (actions this episode, bumps included),
    ``pushed`` and ``wasted``.

    ## Starting State
    The robot on the entrance, which counts as cleaned; nothing else cleaned. The start is the
    same every episode; pushes and sensing errors draw on ``self.np_random``.

    ## Episode End
    Termination: the task completes. Truncation: 1000 steps, set at registration. A ``step``
    before ``reset`` or after termination raises :class:`robolab.envs.base.ResetNeeded`
    (also without Gymnasium's wrappers), as the order-enforcing wrapper does for the first.

    ## Arguments
    | Name              | Type          | Default         | Meaning                                     |
    |-------------------|---------------|-----------------|---------------------------------------------|
    | `layout`          | str or Layout | `"seed-room-a"` | built-in name, map text, file or `Layout`   |
    | `task`            | str           | `"coverage"`    | `"coverage"` or `"goal"` (needs an `O`)     |
    | `observation`     | str           | `"position"`    | `"position"`, `"neighbours"`, `"visited"` or `"frontier"` |
    | `push_prob`       | float         | 0.5             | chance a push tile pushes, in [0, 1]        |
    | `sensing_error`   | float         | 0.0             | chance of a wasted step by a wall, in [0, 1] |
    | `reward_move`     | float         | -0.05           | move onto a tile not yet cleaned            |
    | `reward_revisit`  | float         | -0.25           | move onto a cleaned tile                    |
    | `reward_bump`     | float         | -0.5            | bump or wasted step                         |
    | `reward_complete` | float         | 1.0             | the move that completes the task            |
    | `render_mode`     | str or None   | None            | `"rgb_array"` (drawn with NumPy)            |
    | `tile_pixels`     | int           | 32              | pixels per tile side in frames (4 to 4096), reduced to fit frames of at most 4096 px a side |

    ## Version History
    * v0: initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        layout: str | Path | Layout = "seed-room-a",
        task: str = "coverage",
        observation: str = "position",
        push_prob: float = 0.5,
        sensing_error: float = 0.0,
        reward_move: float = -0.05,
        reward_revisit: float = -0.25,
        reward_bump: float = -0.5,
        reward_complete: float = 1.0,
        render_mode: str | None = None,
        tile_pixels: int = 32,
    ) -> None:
        if task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {task!r}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        push_prob = check_number("push_prob", push_prob, 0.0, 1.0)
        sensing_error = check_number("sensing_error", sensing_error, 0.0, 1.0)
        rewards = check_rewards(
            reward_move=reward_move,
            reward_revisit=reward_revisit,
            reward_bump=reward_bump,
            reward_complete=reward_complete,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        lay, tile_pixels = grid_layout(layout, render_mode, tile_pixels, "GridRoom")
        if task == "goal" and lay.exit is None:
            raise ValueError(
                f"task='goal' needs an exit tile 'O' and layout {lay.name!r} has none; "
                "add one 'O' to the map (e.g. layout='seed-maze') or use task='coverage'"
            )
        self._codec = TileCodec(lay, observation, lay.entrance if task == "coverage" else lay.exit)
        self._layout, self._task, self._observation = lay, task, observation
        self._push_prob, self._sensing_error = float(push_prob), float(sensing_error)
        self._reward_move, self._reward_revisit = rewards["reward_move"], rewards["reward_revisit"]
        self._reward_bump, self._reward_complete = (
            rewards["reward_bump"],
            rewards["reward_complete"],
        )
        self.render_mode, self._tile_pixels = render_mode, tile_pixels
        n = self._n = self._codec.n
        self._k = self._codec.k
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Discrete(self._codec.size)
        # Per free tile: the tile index each action leads to (-1: blocked), where a push sends
        # the robot (-1: none), and whether any neighbour is blocked (sensing errors).
        index, tiles = lay.index, lay.free_tiles
        self._next = self._codec.next
        self._push_to = []
        for r, c in tiles:
            d = PUSH.get(lay.char((r, c)))
            self._push_to.append(-1 if d is None else index.get((r + d[0], c + d[1]), -1))
        self._by_wall = [min(row) < 0 for row in self._next]
        self._start = index[lay.entrance]
        self._goal = index[lay.exit] if task == "goal" else self._start
        self._full = (1 << n) - 1
        self._pos, self._mask, self._moves = self._start, 1 << self._start, 0
        # False while an episode runs; otherwise why step() must wait for reset().
        self._needs_reset: str | bool = "before reset"

    # -- state ---------------------------------------------------------------------------
    @property
    def layout(self) -> Layout:
        return self._layout

    @property
    def observation_mode(self) -> str:
        """The ``observation`` argument: ``"position"``, ``"neighbours"``, ``"visited"``, ..."""
        return self._observation

    @property
    def dt(self) -> float:
        """Seconds a step takes in frames and tools (``1 / render_fps``); no physics here."""
        return 1.0 / self.metadata["render_fps"]

    def position(self) -> Tile:
        """The robot's tile (row, column)."""
        return self._layout.free_tiles[self._pos]

    def cleaned_mask(self) -> np.ndarray:
        """Bool array over ``layout.free_tiles``: which tiles are cleaned."""
        return self._bits(self._mask)

    def tile_of(self, obs: int) -> Tile:
        """The robot's tile in an observation of this env's mode."""
        return self.decode_state(obs).tile

    def encode_state(self, tile: Tile, cleaned_mask: Any = None) -> int:
        """The observation of the robot on ``tile`` with ``cleaned_mask`` (over free tiles)."""
        p = self._layout.index.get(tuple(tile))  # type: ignore[arg-type]
        if p is None:
            raise ValueError(f"tile {tile!r} is not a free tile of layout {self._layout.name!r}")
        if self._observation == "position":
            return p
        mask = np.asarray(cleaned_mask, dtype=bool) if cleaned_mask is not None else None
        if mask is None or mask.shape != (self._n,):
            raise ValueError(
                f"cleaned_mask must be a bool array of shape ({self._n},), got {cleaned_mask!r}"
            )
        return self._encode(p, sum(1 << i for i in np.flatnonzero(mask).tolist()))

    def decode_state(self, obs: int) -> DecodedState:
        """An observation taken apart; raises ValueError for one that cannot occur."""
        try:
            s = operator.index(obs)
        except TypeError:
            raise ValueError(f"expected an integer observation, got {obs!r}") from None
        if not 0 <= s < self.observation_space.n:
            raise ValueError(f"observation {s} is outside [0, {self.observation_space.n - 1}]")
        p, extra = divmod(s, self._k)
        tile = self._layout.free_tiles[p]
        if self._observation == "position":
            return DecodedState(tile, None, None)
        if self._observation == "visited":
            return DecodedState(tile, self._bits(extra), self._codes(p, extra))
        if self._observation == "frontier":
            extra //= 5
        codes = (extra // 27, extra // 9 % 3, extra // 3 % 3, extra % 3)
        if any((c == BLOCKED_CODE) != (j < 0) for c, j in zip(codes, self._next[p], strict=True)):
            raise ValueError(f"observation {s}: the neighbour codes {codes} do not fit {tile}")
        return DecodedState(tile, None, codes)  # type: ignore[arg-type]

    def _bits(self, mask: int) -> np.ndarray:
        return self._codec.bits(mask)

    def _codes(self, p: int, mask: int) -> tuple[int, int, int, int]:
        return self._codec.codes(p, mask)

    def _encode(self, p: int, mask: int) -> int:
        return self._codec.encode(p, mask)

    def _info(self, terms: tuple[float, float, float, float], pushed: bool, wasted: bool) -> dict:
        cleaned = self._mask.bit_count()
        return {
            "reward_move": terms[0],
            "reward_revisit": terms[1],
            "reward_bump": terms[2],
            "reward_complete": terms[3],
            "tile": self.position(),
            "cleaned": cleaned,
            "coverage": cleaned / self._n,
            "moves": self._moves,
            "pushed": pushed,
            "wasted": wasted,
        }

    # -- episode -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._pos, self._mask, self._moves = self._start, 1 << self._start, 0
        self._needs_reset = False
        return self._encode(self._pos, self._mask), self._info((0.0, 0.0, 0.0, 0.0), False, False)

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise (
                ResetNeeded(STEP_BEFORE_RESET)
                if self._needs_reset == "before reset"
                else episode_over(str(self._needs_reset))
            )
        a = action if type(action) in _INT_TYPES and 0 <= action < 4 else None
        if a is None:
            try:
                a = operator.index(action)
            except TypeError:
                raise ValueError(
                    f"expected an integer action in [0, 3], got {action!r} ({type(action).__name__})"
                ) from None
            if not 0 <= a < 4:
                raise ValueError(f"expected an integer action in [0, 3], got {a}")
        self._moves += 1
        p = self._pos
        wasted = (
            self._sensing_error > 0.0
            and self._by_wall[p]
            and self.np_random.random() < self._sensing_error
        )
        dest = -1 if wasted else self._next[p][a]
        pushed = terminated = False
        if dest < 0:
            terms = (0.0, 0.0, self._reward_bump, 0.0)
        else:
            to = self._push_to[dest]
            if to >= 0 and self._push_prob > 0.0 and self.np_random.random() < self._push_prob:
                dest, pushed = to, True
            revisit = (self._mask >> dest) & 1
            self._pos, self._mask = dest, self._mask | (1 << dest)
            terminated = dest == self._goal and (self._task == "goal" or self._mask == self._full)
            if terminated:
                terms = (0.0, 0.0, 0.0, self._reward_complete)
                self._needs_reset = "terminated"
            elif revisit:
                terms = (0.0, self._reward_revisit, 0.0, 0.0)
            else:
                terms = (self._reward_move, 0.0, 0.0, 0.0)
        info = self._info(terms, pushed, wasted)
        return self._encode(self._pos, self._mask), sum(terms), terminated, False, info

    # -- exact model ---------------------------------------------------------------------
    # The state behind every observation is (p, mask): the robot's free-tile index and the
    # cleaned mask (bit i: free tile i). The methods below expose the dynamics on it exactly;
    # transition_model() tabulates them over the observations where those are the state.
    @property
    def task(self) -> str:
        """The ``task`` argument: ``"coverage"`` or ``"goal"``."""
        return self._task

    def model_start(self) -> tuple[int, int]:
        """The state ``(p, mask)`` every episode starts from (the entrance, cleaned)."""
        return self._start, 1 << self._start

    def model_observation(self, p: int, mask: int) -> int:
        """The observation of state ``(p, mask)`` in this env's observation mode."""
        return self._encode(p, mask)

    def model_terminal(self, p: int, mask: int) -> bool:
        """Whether state ``(p, mask)`` ends the episode (the task is complete)."""
        return p == self._goal and (self._task == "goal" or mask == self._full)

    def model_outcomes(self, p: int, mask: int, action: int) -> list[Outcome]:
        """Every outcome of ``action`` in the non-terminal state ``(p, mask)``, as ``step``
        draws them: a sensing error (with probability e by a wall) or a bump stays, a move onto
        a push tile is pushed on with ``push_prob``. Outcomes ending in the same state are
        listed apart. The probabilities, next tile and termination depend on ``mask`` only
        in the coverage task; the reward also through the revisit penalty."""
        waste = self._sensing_error if self._by_wall[p] else 0.0
        dest = self._next[p][action]
        if dest < 0:
            return [Outcome(1.0, p, mask, self._reward_bump, False)]
        moves = [(1.0 - waste, dest)]
        to = self._push_to[dest]
        if to >= 0:
            q = self._push_prob
            moves = [((1.0 - waste) * q, to), ((1.0 - waste) * (1.0 - q), dest)]
        out = [Outcome(waste, p, mask, self._reward_bump, False)] if waste > 0.0 else []
        for prob, d in moves:
            if prob == 0.0:
                continue
            new = mask | (1 << d)
            done = self.model_terminal(d, new)
            cost = self._reward_revisit if (mask >> d) & 1 else self._reward_move
            out.append(Outcome(prob, d, new, self._reward_complete if done else cost, done))
        return out

    def transition_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(P, R, terminal)``: ``P[s, a, s']``, expected ``R[s, a]`` and a bool mask of
        terminal states, over this env's observations; terminal states are absorbing with
        reward 0. Exact for ``"visited"`` (rooms of <= 2048 states, i.e. <= 8 free tiles);
        for ``"position"`` only with the goal task, where a move costs ``reward_move`` whether
        or not the tile was visited before (the revisit penalty needs the visited mask).
        :mod:`robolab.training.markov` builds the chain of a policy on :meth:`model_outcomes` instead,
        over the states it reaches, for any observation and room size."""
        if self._observation in ("neighbours", "frontier") or (
            self._observation == "position" and self._task != "goal"
        ):
            raise ValueError(
                "transition_model needs observation='visited', or observation='position' with "
                f"task='goal' (got observation={self._observation!r}, task={self._task!r})"
            )
        n_s = self.observation_space.n
        if n_s > MAX_MODEL_STATES:
            raise ValueError(f"{n_s} states is too many for dense P (at most {MAX_MODEL_STATES})")
        P, R = np.zeros((n_s, 4, n_s)), np.zeros((n_s, 4))
        terminal = np.zeros(n_s, dtype=bool)
        visited = self._observation == "visited"
        for s in range(n_s):
            # "position" (goal task): the mask is kept empty, so every move costs reward_move.
            p, mask = divmod(s, self._k) if visited else (s, 0)
            if visited and not (mask >> p) & 1:
                P[s, :, s] = 1.0  # the robot's tile is always cleaned: unreachable, absorbing
                continue
            if self.model_terminal(p, mask):
                terminal[s], P[s, :, s] = True, 1.0
                continue
            for a in range(4):
                for prob, d, new, reward, _ in self.model_outcomes(p, mask, a):
                    P[s, a, d * self._k + new if visited else d] += prob
                    R[s, a] += prob * reward
        return P, R, terminal

    # -- rendering -----------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode()
            return None
        t = self._tile_pixels
        frame = draw_room(self._layout, self.cleaned_mask(), t)
        draw_disc(frame, self.position(), t)
        return frame
