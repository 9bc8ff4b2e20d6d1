"""Room layouts as text maps, parsed and validated; shared by Cleaner (physics) and GridRoom.

One character a tile; row 0 is the top (north) row, column 0 the left (west) column:

=====  =============================================================================
``#``  wall (the source text's black tiles)
``.``  floor
``E``  the entrance: a gap in the outer wall where the robot starts and must finish
``O``  an exit (goal tile) for the goal-reaching task of mazes; optional, at most one
``X``  a coloured tile that may not be entered (a no-entry obstacle)
``Y``  push tile, pushes the robot one tile down (south)
``B``  push tile, pushes up (north)
``R``  push tile, pushes right (east)
``G``  push tile, pushes left (west)
=====  =============================================================================

Everything outside the map counts as wall. Free tiles are every tile but ``#`` and ``X``.

The built-in layouts are designed from the source text's descriptions (its figures are not
available): ``seed-room-a`` is its room of 36 tiles (6 x 6 inside an outer wall, of which
6 are black wall tiles, and one entrance in the outer wall); ``seed-room-b`` the same room with coloured no-entry tiles;
``seed-room-wind`` the same room with push tiles of all four colours; ``seed-office`` an
office of several rooms off a corridor; ``seed-maze`` a small maze with an entry (``E``) and
an exit (``O``) on the outer wall, after its maze-walking and rat-and-food examples.
The built-ins are the held-out test rooms; the rooms to train on are generated
(:mod:`robolab.generate`) and named ``random``, ``random-WxH`` or either with ``@SEED``
(:func:`random_spec` reads the names).
"""

from __future__ import annotations

import re
from collections import deque
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

__all__ = [
    "BLOCKED",
    "BUILTIN",
    "CHARS",
    "ENTRANCE",
    "EXIT",
    "FLOOR",
    "MAX_LAYOUT_SIDE",
    "MAX_RANDOM_SIZE",
    "MIN_RANDOM_SIZE",
    "MOVES",
    "NO_ENTRY",
    "PUSH",
    "PUSH_NAMES",
    "RANDOM",
    "WALL",
    "Layout",
    "LayoutError",
    "RandomSpec",
    "Tile",
    "check_random_size",
    "get_layout",
    "parse",
    "random_name",
    "random_spec",
]

Tile = tuple[int, int]  # (row, column)

WALL, FLOOR, ENTRANCE, EXIT, NO_ENTRY = "#", ".", "E", "O", "X"
PUSH = {"Y": (1, 0), "B": (-1, 0), "R": (0, 1), "G": (0, -1)}  # (d_row, d_col)
PUSH_NAMES = {"Y": "yellow (down)", "B": "blue (up)", "R": "red (right)", "G": "green (left)"}
CHARS = {WALL, FLOOR, ENTRANCE, EXIT, NO_ENTRY, *PUSH}
BLOCKED = {WALL, NO_ENTRY}
# Moves in the order of GridRoom's actions: up, down, left, right.
MOVES: tuple[Tile, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))

# Generated rooms (robolab.generate) are named "random", "random-WxH" (W x H interior tiles)
# and either with "@SEED"; see random_spec.
RANDOM = "random"
MIN_RANDOM_SIZE, MAX_RANDOM_SIZE = 4, 32  # interior tiles per side
# A map's rows and columns: four million tiles are read and checked in seconds; a room that
# big is already far past what the envs draw (GridRoom: 1024 a side) and build in MuJoCo.
MAX_LAYOUT_SIDE = 2000

BUILTIN: dict[str, str] = {
    "seed-room-a": """
########
#......#
#.#....#
#.#..#.#
#....#.#
#.##...#
#......#
###E####
""",
    "seed-room-b": """
########
#......#
#.#.X..#
#.#..#.#
#.X..#.#
#.##..X#
#......#
###E####
""",
    "seed-room-wind": """
########
#...Y..#
#.#....#
#.#R.#.#
#....#B#
#.##...#
#.G....#
###E####
""",
    "seed-office": """
################
#......#.......#
#......#.......#
#..##..#..XX...#
#......#.......#
###.####.#######
#..............#
#..............#
####.#####.#####
#......#.......#
#..X...#...##..#
#......#.......#
#......#.......#
###E############
""",
    "seed-maze": """
#####O###
#...#...#
#.#.#.#.#
#.#...#.#
#.#####.#
#...#...#
###.#.###
#.....#.#
#.###...#
#...#.#.#
#E#######
""",
    "empty-6x6": """
########
#......#
#......#
#......#
#......#
#......#
#......#
###E####
""",
    "empty-10x10": """
############
#..........#
#..........#
#..........#
#..........#
#..........#
#..........#
#..........#
#..........#
#..........#
#..........#
#####E######
""",
}


class LayoutError(ValueError):
    """A room map that cannot be used, with the row and column at fault (1-based)."""


@dataclass(frozen=True)
class Layout:
    """A parsed, validated room map. Build one with :func:`parse` or :func:`get_layout`."""

    rows: tuple[str, ...]
    name: str = "custom"
    entrance: Tile = field(init=False)
    exit: Tile | None = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", tuple(self.rows))
        entrance, exit_ = _validate(self.rows, self.name)
        object.__setattr__(self, "entrance", entrance)
        object.__setattr__(self, "exit", exit_)

    # -- shape ---------------------------------------------------------------------------
    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def width(self) -> int:
        return len(self.rows[0])

    def __str__(self) -> str:
        return "\n".join(self.rows)

    def char(self, tile: Tile) -> str:
        """The map character at ``tile``; ``#`` outside the map."""
        r, c = tile
        if 0 <= r < self.height and 0 <= c < self.width:
            return self.rows[r][c]
        return WALL

    # -- tiles ---------------------------------------------------------------------------
    def is_free(self, tile: Tile) -> bool:
        """Whether the robot may stand on ``tile`` (not a wall, not a no-entry tile, on the map)."""
        return self.char(tile) not in BLOCKED

    def push(self, tile: Tile) -> Tile | None:
        """The (d_row, d_col) a push tile pushes by, or None."""
        return PUSH.get(self.char(tile))

    @cached_property
    def free_tiles(self) -> tuple[Tile, ...]:
        """Every free tile, in reading order (row by row)."""
        grid = np.array([list(row) for row in self.rows])
        free = ~np.isin(grid, sorted(BLOCKED))
        return tuple((r, c) for r, c in np.argwhere(free).tolist())  # row-major: reading order

    @cached_property
    def index(self) -> dict[Tile, int]:
        """Free tile -> its position in :attr:`free_tiles` (a dense state index)."""
        return {tile: i for i, tile in enumerate(self.free_tiles)}

    @property
    def has_push_tiles(self) -> bool:
        return any(ch in PUSH for row in self.rows for ch in row)

    def neighbours(self, tile: Tile) -> list[Tile]:
        """Free tiles one move away, in the order up, down, left, right."""
        r, c = tile
        return [(r + dr, c + dc) for dr, dc in MOVES if self.is_free((r + dr, c + dc))]

    def distances_from(self, start: Tile) -> dict[Tile, int]:
        """Moves from ``start`` to every reachable free tile (breadth-first; pushes ignored)."""
        if not self.is_free(start):
            raise LayoutError(f"layout {self.name!r}: tile {start} is not a free tile of the map")
        dist = {start: 0}
        queue = deque([start])
        while queue:
            tile = queue.popleft()
            for nxt in self.neighbours(tile):
                if nxt not in dist:
                    dist[nxt] = dist[tile] + 1
                    queue.append(nxt)
        return dist

    def without_push_tiles(self) -> Layout:
        """The same room with every push tile turned into plain floor."""
        if not self.has_push_tiles:
            return self
        table = str.maketrans({ch: FLOOR for ch in PUSH})
        return Layout(tuple(row.translate(table) for row in self.rows), f"{self.name}-calm")


def _where(r: int, c: int) -> str:
    return f"row {r + 1}, column {c + 1}"


def _validate(rows: tuple[str, ...], name: str) -> tuple[Tile, Tile | None]:
    prefix = f"layout {name!r}: "
    if not rows:
        raise LayoutError(prefix + "the map is empty; give one line of tiles per row")
    widest = max(len(row) for row in rows)
    if len(rows) > MAX_LAYOUT_SIDE or widest > MAX_LAYOUT_SIDE:
        raise LayoutError(
            prefix + f"the map has {len(rows)} rows of up to {widest} tiles, and a layout has at "
            f"most {MAX_LAYOUT_SIDE} x {MAX_LAYOUT_SIDE}; split the room or draw it coarser"
        )
    width = len(rows[0])
    for r, row in enumerate(rows):
        if len(row) != width:
            raise LayoutError(
                prefix + f"row {r + 1} has {len(row)} tiles but row 1 has {width}; "
                "every row must have the same length (rows are ragged)"
            )
        for c, ch in enumerate(row):
            if ch not in CHARS:
                raise LayoutError(
                    prefix + f"unknown tile {ch!r} at {_where(r, c)}; "
                    f"use one of {' '.join(sorted(CHARS))}"
                )
    entrances = [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch == ENTRANCE]
    if not entrances:
        raise LayoutError(prefix + "no entrance: mark the one tile where the robot enters with 'E'")
    if len(entrances) > 1:
        where = "; ".join(_where(*t) for t in entrances)
        raise LayoutError(
            prefix + f"{len(entrances)} entrances ({where}); a room has exactly one 'E'"
        )
    exits = [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch == EXIT]
    if len(exits) > 1:
        where = "; ".join(_where(*t) for t in exits)
        raise LayoutError(prefix + f"{len(exits)} exits ({where}); mark at most one 'O'")
    entrance = entrances[0]
    height = len(rows)
    r, c = entrance
    if not (r in (0, height - 1) or c in (0, width - 1)):
        raise LayoutError(
            prefix + f"the entrance at {_where(r, c)} is inside the room; it must be a gap "
            "in the outer wall (first or last row or column)"
        )

    def free(t: Tile) -> bool:
        return 0 <= t[0] < height and 0 <= t[1] < width and rows[t[0]][t[1]] not in BLOCKED

    seen = {entrance}
    queue = deque([entrance])
    while queue:
        tr, tc = queue.popleft()
        for dr, dc in MOVES:
            nxt = (tr + dr, tc + dc)
            if free(nxt) and nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    unreachable = [
        (r, c) for r in range(height) for c in range(width) if free((r, c)) and (r, c) not in seen
    ]
    if unreachable:
        listed = "; ".join(_where(*t) for t in unreachable[:5])
        more = f" and {len(unreachable) - 5} more" if len(unreachable) > 5 else ""
        raise LayoutError(
            prefix + f"{len(unreachable)} free tile(s) cannot be reached from the entrance: "
            f"{listed}{more}; open a way to them or make them walls"
        )
    return entrance, (exits[0] if exits else None)


def parse(text: str, name: str = "custom") -> Layout:
    """A layout from a text map (leading and trailing blank lines and indentation ignored)."""
    lines = [line.strip() for line in text.strip("\n").splitlines()]
    while lines and not lines[0]:
        lines.pop(0)
    while lines and not lines[-1]:
        lines.pop()
    return Layout(tuple(lines), name)


def _read_map_file(path: Path) -> str:
    """The text of a layout file; a LayoutError when it is not text (a binary or other file)."""
    data = path.read_bytes()
    try:
        if b"\0" in data:
            raise UnicodeDecodeError("utf-8", data, 0, 1, "NUL byte")
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise LayoutError(
            f"{path} is not a text layout (it is not UTF-8 text; is it an image or a run file?); "
            "a layout file holds the map as plain text, one line per row"
        ) from None


def get_layout(spec: str | Path | Layout) -> Layout:
    """A layout from a built-in name, a file path, a map string, or a Layout (returned as is).

    A string is a built-in name if it is one, a map if it has several lines or only map
    characters, and otherwise the path of a text file holding a map.
    """
    if isinstance(spec, Layout):
        return spec
    text = str(spec)
    if text in BUILTIN:
        return parse(BUILTIN[text], text)
    if "\n" in text:
        return parse(text)
    if isinstance(spec, Path) or not set(text) <= CHARS:
        path = Path(text)
        try:
            is_file = path.is_file()
        except OSError:
            is_file = False
        if is_file:
            return parse(_read_map_file(path), path.stem)
    elif text:
        return parse(text)  # a one-row map such as "#E...#"
    raise LayoutError(
        f"no layout named {text!r}: built-in layouts are {', '.join(BUILTIN)}; "
        "or pass a map as a string (one line per row) or the path of a text file"
    )


# -- names of generated rooms ---------------------------------------------------------------
_RANDOM_NAME = re.compile(r"random(?:-(\d+)[xX](\d+))?(?:@(\d+))?")


@dataclass(frozen=True)
class RandomSpec:
    """A parsed generated-room name: interior size (None: drawn) and seed (None: the caller's)."""

    width: int | None = None
    height: int | None = None
    seed: int | None = None

    @property
    def name(self) -> str:
        """The canonical name, e.g. ``random``, ``random-8x6``, ``random-8x6@3``."""
        return random_name(self.width, self.height, self.seed)


def random_name(width: int | None = None, height: int | None = None, seed: int | None = None) -> str:
    """``random[-WxH][@SEED]``: the name that :func:`random_spec` reads back."""
    size = f"-{width}x{height}" if width is not None and height is not None else ""
    return RANDOM + size + (f"@{seed}" if seed is not None else "")


def check_random_size(width: int, height: int, what: str | None = None) -> None:
    """Raise :class:`LayoutError` unless a W x H interior is within the generator's range."""
    what = what or random_name(width, height)
    if width < MIN_RANDOM_SIZE or height < MIN_RANDOM_SIZE:
        raise LayoutError(
            f"{what} is too small: at least {MIN_RANDOM_SIZE}x{MIN_RANDOM_SIZE} interior"
        )
    if width > MAX_RANDOM_SIZE or height > MAX_RANDOM_SIZE:
        raise LayoutError(
            f"{what} is too large: at most {MAX_RANDOM_SIZE}x{MAX_RANDOM_SIZE} interior"
        )


def random_spec(spec: object) -> RandomSpec | None:
    """The :class:`RandomSpec` a generated-room name stands for, or None for any other spec.

    Names: ``random`` (size drawn), ``random-WxH`` (W columns by H rows of interior tiles,
    inside the outer wall), either followed by ``@SEED`` to fix the room. A string that starts
    like one (``random-``, ``random@``) but does not parse raises :class:`LayoutError`, unless
    it is the path of an existing file.
    """
    if not isinstance(spec, str):
        return None
    match = _RANDOM_NAME.fullmatch(spec)
    if match is None:
        if spec.startswith((RANDOM + "-", RANDOM + "@")) and not Path(spec).is_file():
            raise LayoutError(
                f"bad generated-room name {spec!r}: use random, random-WxH (interior tiles, "
                "e.g. random-8x8) or either with @SEED (e.g. random-8x8@3)"
            )
        return None
    w, h, seed = match.groups()
    if w is not None:
        check_random_size(int(w), int(h), spec)
    return RandomSpec(
        None if w is None else int(w),
        None if h is None else int(h),
        None if seed is None else int(seed),
    )
