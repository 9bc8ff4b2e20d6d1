"""Seeded generator of valid rooms: the rooms to train on (the built-ins are the test rooms).

:func:`generate_layout` draws a room as a text map (:mod:`robolab.layouts`): an outer wall
with one entrance ``E`` on the border, optionally rooms off a corridor (1-tile doors, like
``seed-office``), inner wall segments and pillars, no-entry tiles ``X`` and, rarely, push
tiles ``Y B R G``. Every free tile is reachable from the entrance. Same seed, same room, in
any process (NumPy's PCG64 stream; no hashing of strings).

What a room may hold, from the cleaner's geometry (``models/cleaner.xml``): the robot is a
disc of radius 0.17 m on 0.5 m tiles, so it passes through a 1-tile gap and turns in place on
any single tile; 1-tile corridors, doors and dead-end tiles are drivable, and the test rooms
have them (``seed-room-b`` has two dead-end tiles, the office 1-tile doors). The generator
allows them but caps dead-end tiles (a free tile other than ``E`` with at most one free
neighbour) at ``max_dead_ends`` (default 2) so rooms stay room-like, not maze-like. The two
tiles straight in from the entrance stay floor so the robot starts with room to drive.

Held out: a drawn room whose walls (``#``, ``E`` and ``O``; ``X`` and push tiles read as
floor) equal a built-in layout's under any rotation or mirror image is redrawn, so a
generated room is never a test room by accident.

Names (parsed in :func:`robolab.layouts.random_spec`): ``random`` draws the size too,
``random-WxH`` fixes W x H interior tiles, and ``@SEED`` fixes the room. An env that wants a
fresh room per episode holds a :class:`LayoutSource` and calls ``sample(self.np_random)`` at
reset; the room's name (``random-8x6@123``) regenerates it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from robolab.checks import check_number, check_seed
from robolab.layouts import (
    BUILTIN,
    ENTRANCE,
    EXIT,
    FLOOR,
    MAX_RANDOM_SIZE,
    MIN_RANDOM_SIZE,
    NO_ENTRY,
    PUSH,
    WALL,
    Layout,
    LayoutError,
    check_random_size,
    get_layout,
    random_name,
    random_spec,
)

__all__ = [
    "DEFAULT_PARAMS",
    "GenerationStats",
    "LayoutSource",
    "RoomParams",
    "TEST_LAYOUTS",
    "generate_layout",
    "is_like_builtin",
    "load_layout",
    "room_params",
]

Grid = list[list[str]]
SeedLike = int | np.integer | np.random.Generator
TEST_LAYOUTS: tuple[str, ...] = tuple(BUILTIN)  # held out: never train on these for generalisation
MAX_DRAWS = 1000  # whole-room redraws before giving up (only held-out collisions redraw)
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass(frozen=True)
class RoomParams:
    """What the generator draws; each density is the top of a per-room uniform draw.

    ``min_size``/``max_size``: interior tiles per side when the size is drawn (each side
    independently). ``max_obstacle_density``: a room turns U(0, this) of its interior into inner
    wall segments and pillars. ``rooms_prob``: chance of rooms off a corridor when both sides
    are at least ``rooms_min_size``. ``no_entry_prob``: chance a room has no-entry tiles, then
    U(0, ``max_no_entry_density``) of its floor (at least one). ``push_prob``: chance a room
    has 1 to ``max_push_tiles`` push tiles. ``max_dead_ends``: dead-end tiles allowed.
    """

    min_size: int = 6
    max_size: int = 12
    max_obstacle_density: float = 0.2
    rooms_prob: float = 0.5
    rooms_min_size: int = 8
    no_entry_prob: float = 0.5
    max_no_entry_density: float = 0.08
    push_prob: float = 0.1
    max_push_tiles: int = 4
    max_dead_ends: int = 2

    def __post_init__(self) -> None:
        for name in ("min_size", "max_size"):
            check_number(name, getattr(self, name), MIN_RANDOM_SIZE, MAX_RANDOM_SIZE, integer=True)
        if self.min_size > self.max_size:
            raise ValueError(
                f"min_size ({self.min_size}) must not exceed max_size ({self.max_size})"
            )
        check_number("rooms_min_size", self.rooms_min_size, MIN_RANDOM_SIZE, integer=True)
        for name in ("max_obstacle_density", "rooms_prob", "no_entry_prob", "push_prob"):
            check_number(name, getattr(self, name), 0, 1)
        check_number("max_no_entry_density", self.max_no_entry_density, 0, 0.5)
        check_number("max_push_tiles", self.max_push_tiles, 1, integer=True)
        check_number("max_dead_ends", self.max_dead_ends, 0, integer=True)


DEFAULT_PARAMS = RoomParams()


@dataclass
class GenerationStats:
    """Counts from one :func:`generate_layout` call (for benchmarks/generate.py)."""

    draws: int = 0  # whole rooms drawn; all but the last were rejected
    held_out: int = 0  # draws rejected for matching a built-in test room
    placements: int = 0  # obstacle, no-entry and push placements tried
    undone: int = 0  # placements undone because they broke reachability or the dead-end cap
    corridor: bool = False  # whether the room returned has rooms off a corridor


# -- the held-out test rooms --------------------------------------------------------------------
def _skeleton(rows: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Walls, entrance and exit only: no-entry and push tiles read as floor."""
    keep = {WALL, ENTRANCE, EXIT}
    return tuple("".join(ch if ch in keep else FLOOR for ch in row) for row in rows)


def _symmetries(rows: tuple[str, ...]) -> set[tuple[str, ...]]:
    """The 8 rotations and mirror images of a map."""
    out, grid = set(), [list(row) for row in rows]
    for _ in range(4):
        grid = [list(col) for col in zip(*grid[::-1], strict=True)]  # rotate 90 degrees
        for g in (grid, [row[::-1] for row in grid]):
            out.add(tuple("".join(row) for row in g))
    return out


@cache
def _held_out() -> frozenset[tuple[str, ...]]:
    return frozenset(
        sym for name in BUILTIN for sym in _symmetries(_skeleton(get_layout(name).rows))
    )


def is_like_builtin(layout: Layout | tuple[str, ...]) -> bool:
    """Whether a map has a built-in layout's walls, entrance and exit, up to rotation and
    mirroring (no-entry and push tiles ignored): such a room is a test room, not a training one."""
    rows = layout.rows if isinstance(layout, Layout) else tuple(layout)
    return _skeleton(rows) in _held_out()


# -- one draw ---------------------------------------------------------------------------------
class _Room:
    """A map being drawn, with the checks that every placement must keep."""

    def __init__(self, width: int, height: int, max_dead_ends: int, stats: GenerationStats):
        self.w, self.h = width, height
        self.grid: Grid = [
            [
                WALL if r in (0, height + 1) or c in (0, width + 1) else FLOOR
                for c in range(width + 2)
            ]
            for r in range(height + 2)
        ]
        self.protected: set[tuple[int, int]] = set()
        self.entrance: tuple[int, int] | None = None
        self.max_dead_ends, self.stats = max_dead_ends, stats

    def free(self, r: int, c: int) -> bool:
        return (
            0 <= r < self.h + 2 and 0 <= c < self.w + 2 and self.grid[r][c] not in (WALL, NO_ENTRY)
        )

    def valid(self) -> bool:
        """Every free tile reachable from the entrance and at most max_dead_ends dead ends."""
        grid = np.array(self.grid)
        f = (grid != WALL) & (grid != NO_ENTRY)  # the border is wall but for the entrance
        inner = f[1:-1, 1:-1]
        around = (
            f[:-2, 1:-1].astype(np.int8) + f[2:, 1:-1] + f[1:-1, :-2] + f[1:-1, 2:]
        )  # free neighbours of each interior tile
        if np.count_nonzero(inner & (around <= 1)) > self.max_dead_ends:
            return False
        _, parts = ndimage.label(f)  # 4-connected components; the entrance joins its inside
        return parts == 1

    def can_place(self, tiles: list[tuple[int, int]]) -> bool:
        return all(
            1 <= r <= self.h
            and 1 <= c <= self.w
            and self.grid[r][c] == FLOOR
            and (r, c) not in self.protected
            for r, c in tiles
        )

    def place(self, tiles: list[tuple[int, int]], ch: str, check: bool = True) -> bool:
        """Put ``ch`` on ``tiles`` if they are unprotected floor and the room stays valid."""
        if not tiles or not self.can_place(tiles):
            return False
        self.stats.placements += 1
        for r, c in tiles:
            self.grid[r][c] = ch
        if check and not self.valid():
            for r, c in tiles:
                self.grid[r][c] = FLOOR
            self.stats.undone += 1
            return False
        return True

    def floor_tiles(self) -> list[tuple[int, int]]:
        return [
            (r, c)
            for r in range(1, self.h + 1)
            for c in range(1, self.w + 1)
            if self.grid[r][c] == FLOOR and (r, c) not in self.protected
        ]

    def rows(self) -> tuple[str, ...]:
        return tuple("".join(row) for row in self.grid)


def _composition(rng: np.random.Generator, total: int, parts: int, least: int) -> list[int]:
    """``parts`` random integers >= ``least`` that sum to ``total``."""
    extra = total - parts * least
    cuts = np.sort(rng.integers(0, extra + 1, size=parts - 1))
    bounds = np.concatenate(([0], cuts, [extra]))
    return [least + int(d) for d in np.diff(bounds)]


def _corridor(room: _Room, rng: np.random.Generator) -> None:
    """Rooms off a corridor: a corridor along the longer side, bands of rooms beside it,
    each room with a door onto the corridor (and sometimes one to its neighbour)."""
    along_cols = room.w > room.h or (room.w == room.h and rng.random() < 0.5)
    length, depth = (room.w, room.h) if along_cols else (room.h, room.w)

    def tile(a: int, k: int) -> tuple[int, int]:  # along index a, across index k (0-based)
        return (k + 1, a + 1) if along_cols else (a + 1, k + 1)

    wide = depth >= 10 and rng.random() < 0.6  # a 2-tile corridor, as in the office

    def options(width: int, deepest: int) -> list[tuple[int, int]]:
        # (corridor width, band 1 depth): a band is absent or a wall line plus rooms 2 to
        # deepest - 1 tiles deep.
        def ok(d: int) -> bool:
            return d == 0 or 3 <= d <= deepest

        return [
            (width, d1)
            for d1 in range(depth - width + 1)
            if ok(d1) and ok(depth - width - d1) and max(d1, depth - width - d1) >= 3
        ]

    # Rooms at most 5 deep like the office's 4, unless the room is too deep for that.
    widths = (2, 1) if wide else (1, 2)
    choices = next((o for deepest in (6, depth) for w in widths if (o := options(w, deepest))), [])
    width, d1 = choices[int(rng.integers(0, len(choices)))]
    bands = []  # (wall line across index, room across indices)
    if d1 >= 3:
        bands.append((d1 - 1, range(0, d1 - 1)))
    if depth - width - d1 >= 3:
        bands.append((d1 + width, range(d1 + width + 1, depth)))
    doors: list[tuple[int, int]] = []
    for line, inside in bands:
        for a in range(length):
            room.grid[tile(a, line)[0]][tile(a, line)[1]] = WALL
        n_max = max(1, (length + 1) // 4)
        n = int(rng.integers(1, n_max + 1))
        widths = _composition(rng, length - (n - 1), n, 3)
        start = 0
        for i, span in enumerate(widths):
            # A door onto the corridor, sometimes 2 tiles wide.
            door_w = 2 if span >= 4 and rng.random() < 0.25 else 1
            a = start + int(rng.integers(0, span - door_w + 1))
            doors.extend(tile(a + j, line) for j in range(door_w))
            if i < n - 1:
                divider = start + span
                for k in inside:
                    r, c = tile(divider, k)
                    room.grid[r][c] = WALL
                if len(inside) >= 1 and rng.random() < 0.3:  # a door to the next room
                    doors.append(tile(divider, inside[int(rng.integers(0, len(inside)))]))
            start += span + 1
    for r, c in doors:
        room.grid[r][c] = FLOOR
    # Keep doors and the tiles on either side of them open.
    for r, c in doors:
        room.protected.add((r, c))
        for dr, dc in _STEPS:
            if (
                1 <= r + dr <= room.h
                and 1 <= c + dc <= room.w
                and room.grid[r + dr][c + dc] == FLOOR
            ):
                room.protected.add((r + dr, c + dc))


def _entrance(room: _Room, rng: np.random.Generator) -> bool:
    """Open one border tile whose two tiles straight inside are floor; False if none is."""
    h, w, g = room.h, room.w, room.grid
    candidates = []
    for c in range(1, w + 1):
        candidates += [((0, c), (1, 0)), ((h + 1, c), (-1, 0))]
    for r in range(1, h + 1):
        candidates += [((r, 0), (0, 1)), ((r, w + 1), (0, -1))]
    ok = [
        (t, d)
        for t, d in candidates
        if g[t[0] + d[0]][t[1] + d[1]] == FLOOR and g[t[0] + 2 * d[0]][t[1] + 2 * d[1]] == FLOOR
    ]
    if not ok:
        return False
    (r, c), (dr, dc) = ok[int(rng.integers(0, len(ok)))]
    g[r][c] = ENTRANCE
    room.entrance = (r, c)
    room.protected.update({(r + dr, c + dc), (r + 2 * dr, c + 2 * dc)})
    return True


def _obstacles(room: _Room, rng: np.random.Generator, density: float) -> None:
    """Inner wall segments (straight or L-shaped) and pillars (1 x 1 or 2 x 2)."""
    target = int(round(density * len(room.floor_tiles())))
    placed, longest = 0, max(2, min(room.w, room.h) // 2)
    for _ in range(4 * target + 4):
        if placed >= target:
            break
        r, c = int(rng.integers(1, room.h + 1)), int(rng.integers(1, room.w + 1))
        kind = rng.random()
        if kind < 0.6:  # straight segment
            n = int(rng.integers(2, longest + 1))
            dr, dc = _STEPS[int(rng.integers(0, 4))]
            tiles = [(r + i * dr, c + i * dc) for i in range(n)]
        elif kind < 0.75:  # L: two arms from a corner
            n, m = int(rng.integers(2, longest + 1)), int(rng.integers(2, longest + 1))
            (dr, dc), (er, ec) = _STEPS[int(rng.integers(0, 2))], _STEPS[int(rng.integers(2, 4))]
            tiles = [(r + i * dr, c + i * dc) for i in range(n)]
            tiles += [(r + j * er, c + j * ec) for j in range(1, m)]
        elif kind < 0.9:
            tiles = [(r, c)]
        else:
            tiles = [(r, c), (r + 1, c), (r, c + 1), (r + 1, c + 1)]
        if room.place(tiles, WALL):
            placed += len(tiles)


def _no_entry(room: _Room, rng: np.random.Generator, density: float) -> None:
    floor = room.floor_tiles()
    target = max(1, int(round(density * len(floor))))
    placed = 0
    for _ in range(4 * target + 4):
        if placed >= target or not floor:
            break
        r, c = floor[int(rng.integers(0, len(floor)))]
        tiles = [(r, c)]
        if target - placed >= 2 and rng.random() < 0.3:  # a pair, like the office's XX
            dr, dc = _STEPS[int(rng.integers(0, 4))]
            tiles.append((r + dr, c + dc))
        if room.place(tiles, NO_ENTRY):
            placed += len(tiles)


def _push(room: _Room, rng: np.random.Generator, count: int) -> None:
    """Push tiles onto plain floor; no push lands on another push tile (no ping-pong)."""
    targets: set[tuple[int, int]] = set()
    chars = sorted(PUSH)
    for _ in range(4 * count):
        if count == 0:
            break
        floor = [t for t in room.floor_tiles() if t not in targets]
        if not floor:
            break
        r, c = floor[int(rng.integers(0, len(floor)))]
        ch = chars[int(rng.integers(0, len(chars)))]
        dr, dc = PUSH[ch]
        to = (r + dr, c + dc)
        if room.grid[to[0]][to[1]] != FLOOR:
            continue
        # Push tiles are free, so reachability cannot change: no check needed.
        if room.place([(r, c)], ch, check=False):
            targets.add(to)
            room.protected.add(to)
            count -= 1


def _draw(
    rng: np.random.Generator, width: int, height: int, p: RoomParams, stats: GenerationStats
) -> tuple[str, ...]:
    """One room, before the held-out check."""
    for attempt in range(MAX_DRAWS):
        stats.draws += 1
        room = _Room(width, height, p.max_dead_ends, stats)
        # After a few failed corridor plans, an open room (which always has an entrance).
        corridor = attempt < 20 and min(width, height) >= p.rooms_min_size
        stats.corridor = corridor and rng.random() < p.rooms_prob
        if stats.corridor:
            _corridor(room, rng)
        if _entrance(room, rng) and room.valid():
            break
    density = float(rng.uniform(0, p.max_obstacle_density))
    _obstacles(room, rng, density)
    if rng.random() < p.no_entry_prob:
        _no_entry(room, rng, float(rng.uniform(0, p.max_no_entry_density)))
    if rng.random() < p.push_prob:
        _push(room, rng, int(rng.integers(1, p.max_push_tiles + 1)))
    return room.rows()


def _rng(rng_or_seed: SeedLike) -> tuple[np.random.Generator, int | None]:
    if isinstance(rng_or_seed, np.random.Generator):
        return rng_or_seed, None
    seed = check_seed(rng_or_seed)
    return np.random.default_rng(int(seed)), int(seed)


def room_params(overrides: dict[str, Any] | None = None) -> RoomParams:
    """:data:`DEFAULT_PARAMS` with ``overrides`` of its fields (e.g. ``{"max_size": 16}``),
    checked: an unknown name or a value out of range is a ValueError that names it."""
    if overrides is not None and not isinstance(overrides, dict):
        raise ValueError(f"room parameters are a mapping of RoomParams fields, got {overrides!r}")
    return _params(None, dict(overrides or {}))


def _params(params: RoomParams | None, overrides: dict[str, Any]) -> RoomParams:
    p = params or DEFAULT_PARAMS
    if not overrides:
        return p
    names = {f.name for f in dataclasses.fields(RoomParams)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown room parameter(s) {unknown}; the parameters are {sorted(names)}")
    return dataclasses.replace(p, **overrides)


def generate_layout(
    rng_or_seed: SeedLike,
    width: int | None = None,
    height: int | None = None,
    *,
    params: RoomParams | None = None,
    stats: GenerationStats | None = None,
    **overrides: Any,
) -> Layout:
    """A valid room drawn from a seed (an int >= 0) or a NumPy Generator.

    ``width``/``height`` are interior tiles (inside the outer wall; the map is 2 larger),
    both given or both None (then each is drawn from ``[min_size, max_size]``). ``params`` (a
    :class:`RoomParams`) and keyword ``overrides`` of its fields set the densities, e.g.
    ``generate_layout(3, 8, 8, push_prob=0.0)``. The room is named ``random-WxH@SEED`` (or
    ``random@SEED`` when the size was drawn), a name :func:`load_layout` reads back into the
    same room (with the same ``params``); a Generator's room is named ``random-WxH-unseeded``. ``stats``, if given, collects counts of draws and
    placements. Raises :class:`robolab.layouts.LayoutError` (a ValueError) for a size out of
    range and ValueError for a bad seed or parameter.
    """
    p = _params(params, overrides)
    rng, seed = _rng(rng_or_seed)
    if (width is None) != (height is None):
        raise ValueError(
            f"give both width and height (interior tiles) or neither, got width={width!r}, "
            f"height={height!r}"
        )
    if width is not None and height is not None:
        w = int(check_number("width", width, integer=True))
        h = int(check_number("height", height, integer=True))
        check_random_size(w, h)
        name = random_name(w, h, seed)
    else:
        w = int(rng.integers(p.min_size, p.max_size + 1))
        h = int(rng.integers(p.min_size, p.max_size + 1))
        name = random_name(seed=seed)
    if seed is None:  # a Generator's room: no name can regenerate it, so say so
        name = random_name(w, h) + "-unseeded"
    stats = stats if stats is not None else GenerationStats()
    for _ in range(MAX_DRAWS):
        rows = _draw(rng, w, h, p, stats)
        if not is_like_builtin(rows):
            return Layout(rows, name)
        stats.held_out += 1
    raise LayoutError(
        f"{name}: {MAX_DRAWS} draws all matched built-in test rooms; "
        "raise the obstacle or no-entry densities"
    )


# -- resolving names ----------------------------------------------------------------------------
def load_layout(
    spec: str | Path | Layout, seed: int | None = None, params: RoomParams | None = None
) -> Layout:
    """Any layout spec as one Layout: what the CLI calls for ``--layout`` with ``--seed``.

    ``random``/``random-WxH`` are generated from ``seed`` (0 if None); a name with ``@SEED``
    uses its own seed (so a room's name regenerates it). Everything else goes to
    :func:`robolab.layouts.get_layout` (built-in names, map text, files, Layouts).
    """
    rs = random_spec(spec)
    if rs is None:
        return get_layout(spec)
    chosen = rs.seed if rs.seed is not None else (0 if seed is None else seed)
    return generate_layout(chosen, rs.width, rs.height, params=params)


@dataclass(frozen=True)
class LayoutSource:
    """Where an env's rooms come from: one fixed layout, or a fresh generated room per episode.

    Build with :meth:`from_spec`. An env calls ``sample(self.np_random)`` at each reset: a
    fixed source returns its layout every time; a random one (``random``, ``random-WxH``)
    draws a seed from ``np_random`` and generates that room, so the env's seed fixes the
    sequence of rooms and each room's name regenerates it. :attr:`default` is the room to
    build with before the first reset.
    """

    fixed: Layout | None = None
    width: int | None = None
    height: int | None = None
    params: RoomParams = DEFAULT_PARAMS

    @classmethod
    def from_spec(
        cls, spec: str | Path | Layout | LayoutSource, params: RoomParams | None = None
    ) -> LayoutSource:
        """A source for any layout spec; only ``random`` and ``random-WxH`` without
        ``@SEED`` are random."""
        if isinstance(spec, LayoutSource):
            return spec
        p = params or DEFAULT_PARAMS
        rs = random_spec(spec)
        if rs is None:
            return cls(fixed=get_layout(spec), params=p)
        if rs.seed is not None:
            return cls(fixed=generate_layout(rs.seed, rs.width, rs.height, params=p), params=p)
        return cls(None, rs.width, rs.height, p)

    @property
    def is_random(self) -> bool:
        return self.fixed is None

    @property
    def name(self) -> str:
        return self.fixed.name if self.fixed is not None else random_name(self.width, self.height)

    @property
    def default(self) -> Layout:
        """The fixed layout, or for a random source the room of seed 0."""
        if self.fixed is not None:
            return self.fixed
        return generate_layout(0, self.width, self.height, params=self.params)

    def sample(self, np_random: np.random.Generator) -> Layout:
        """The fixed layout, or a new room seeded from ``np_random`` (one draw from it)."""
        if self.fixed is not None:
            return self.fixed
        seed = int(np_random.integers(0, 2**32))
        return generate_layout(seed, self.width, self.height, params=self.params)
