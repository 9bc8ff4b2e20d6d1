"""The cleaner's world: a layout built into models/room.xml with MjSpec, and a coverage grid.

Map coordinates: tile (row, col) has its centre at ``x = (col + 0.5) * s``,
``y = (rows - row - 0.5) * s`` for tile size ``s``, so the map covers
``[0, cols * s] x [0, rows * s]`` with row 0 at the top (north, +y) as in the text map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from robolab import assets
from robolab.layouts import ENTRANCE, EXIT, NO_ENTRY, PUSH, WALL, Layout, Tile

__all__ = [
    "OBSTACLE_HEIGHT",
    "PUSH_MATERIAL",
    "WALL_HEIGHT",
    "CoverageGrid",
    "RoomFrame",
    "add_layout",
    "build_room",
    "build_team_room",
    "push_direction",
    "set_rangefinders",
]

WALL_HEIGHT = 0.25
OBSTACLE_HEIGHT = 0.12
PUSH_MATERIAL = {"Y": "push_yellow", "B": "push_blue", "R": "push_red", "G": "push_green"}
# CoverageGrid.sweep: up to this many candidate cells are tested in Python, more in NumPy.
_FEW_CELLS = 12


@dataclass(frozen=True)
class RoomFrame:
    """Conversions between tiles and world coordinates for one layout and tile size."""

    layout: Layout
    tile_size: float

    def center(self, tile: Tile) -> tuple[float, float]:
        r, c = tile
        return (c + 0.5) * self.tile_size, (self.layout.height - r - 0.5) * self.tile_size

    def tile_at(self, x: float, y: float) -> Tile:
        return (
            int(math.floor(self.layout.height - y / self.tile_size)),
            int(math.floor(x / self.tile_size)),
        )

    @staticmethod
    def world_direction(move: Tile) -> tuple[float, float]:
        """A (d_row, d_col) move as a world (dx, dy): rows grow southwards (-y)."""
        return float(move[1]), float(-move[0])


def _runs(row: str, chars: set[str]) -> list[tuple[int, int]]:
    """[start, end) column runs of ``row`` whose characters are in ``chars``."""
    runs, start = [], None
    for c, ch in enumerate(row + "\0"):
        if ch in chars and start is None:
            start = c
        elif ch not in chars and start is not None:
            runs.append((start, c))
            start = None
    return runs


def _box(spec_body, name: str, x0, x1, y0, y1, z0, z1, cls, material: str) -> None:
    spec_body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2],
        size=[(x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2],
        material=material,
        default=cls,
    )


def set_rangefinders(spec: mujoco.MjSpec, count: int) -> None:
    """Replace the MJCF's ring of 8 rangefinders with ``count`` evenly spaced ones."""
    template = spec.sensor("range_0")
    intprm, noise = list(template.intprm), template.noise
    radius, z = 0.171, 0.07
    for i in range(8):
        spec.delete(spec.sensor(f"range_{i}"))
        spec.delete(spec.site(f"range_{i}"))
    robot = spec.body("robot")
    rangefinder_class = spec.find_default("rangefinder")
    for i in range(count):
        angle = 2 * math.pi * i / count
        direction = [math.cos(angle), math.sin(angle), 0.0]
        site = robot.add_site(
            name=f"range_{i}",
            pos=[radius * direction[0], radius * direction[1], z],
            default=rangefinder_class,
        )
        site.alt.type = mujoco.mjtOrientation.mjORIENTATION_ZAXIS
        site.alt.zaxis = direction
        sensor = spec.add_sensor(
            name=f"range_{i}",
            type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"range_{i}",
            noise=noise,
        )
        sensor.intprm = intprm


def _load_spec(name: str) -> mujoco.MjSpec:
    path = assets.model_path(name)
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as err:
        raise assets.ModelError(f"MuJoCo could not load {path}: {err}") from err


def _compile(spec: mujoco.MjSpec, layout: Layout) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as err:
        raise assets.ModelError(
            f"MuJoCo could not compile the room for {layout.name!r}: {err}"
        ) from err


def build_room(layout: Layout, tile_size: float, rangefinders: int = 8) -> mujoco.MjModel:
    """models/room.xml with the layout's walls, obstacles and floor markings added."""
    spec = _load_spec("room")
    if rangefinders != 8:
        set_rangefinders(spec, rangefinders)
    add_layout(spec, layout, tile_size)
    return _compile(spec, layout)


def build_team_room(
    layout: Layout,
    tile_size: float,
    robots: int,
    rangefinders: int = 8,
    parking: list[tuple[float, float]] | None = None,
    colors: list[tuple[float, float, float]] | None = None,
) -> mujoco.MjModel:
    """The room of :func:`build_room` with ``robots`` copies of models/cleaner.xml, robot i's
    names prefixed ``robot{i}/`` (``robot0/robot``, ``robot1/left_motor``, ...).

    Robot i's body starts at ``parking[i]`` (x, y) (default: in a row outside the map), and
    with ``colors`` its lid takes ``colors[i]`` so the robots tell apart in frames.
    """
    spec = _load_spec("room")
    # room.xml includes one robot: take it out (its actuators, sensors and the keyframe
    # that sizes qpos for it) and attach the team's copies instead.
    spec.delete(spec.body("robot"))
    for item in [*spec.actuators, *spec.sensors, *spec.keys]:
        spec.delete(item)
    add_layout(spec, layout, tile_size)
    for i in range(robots):
        robot = _load_spec("cleaner")
        if rangefinders != 8:
            set_rangefinders(robot, rangefinders)
        if colors is not None:
            robot.material("top").rgba = [*colors[i], 1.0]
        x, y = parking[i] if parking is not None else (-2.0 - i, -2.0)
        frame = spec.worldbody.add_frame(pos=[x, y, 0.0])
        frame.attach_body(robot.body("robot"), f"robot{i}/", "")
    return _compile(spec, layout)


def add_layout(spec: mujoco.MjSpec, layout: Layout, tile_size: float) -> None:
    """Add the layout's walls, obstacles, floor markings and boundary to a room spec, and
    place its top camera over the map."""
    world = spec.worldbody
    wall_class = spec.find_default("wall")
    marking_class = spec.find_default("marking")
    s, rows, cols = tile_size, layout.height, layout.width

    def y_of(r: int) -> float:
        return (rows - r) * s  # top edge of row r

    for r, row in enumerate(layout.rows):
        for i, (c0, c1) in enumerate(_runs(row, {WALL})):
            _box(
                world,
                f"wall_{r}_{i}",
                c0 * s,
                c1 * s,
                y_of(r + 1),
                y_of(r),
                0,
                WALL_HEIGHT,
                wall_class,
                "wall",
            )
        for i, (c0, c1) in enumerate(_runs(row, {NO_ENTRY})):
            _box(
                world,
                f"obstacle_{r}_{i}",
                c0 * s,
                c1 * s,
                y_of(r + 1),
                y_of(r),
                0,
                OBSTACLE_HEIGHT,
                wall_class,
                "no_entry",
            )
        for c, ch in enumerate(row):
            material = PUSH_MATERIAL.get(ch) or {ENTRANCE: "entrance", EXIT: "exit"}.get(ch)
            if material:
                inset = 0.04 * s
                _box(
                    world,
                    f"marking_{r}_{c}",
                    c * s + inset,
                    (c + 1) * s - inset,
                    y_of(r + 1) + inset,
                    y_of(r) - inset,
                    0,
                    0.002,
                    marking_class,
                    material,
                )
    # The outer boundary: everything outside the map is wall (it closes the entrance's gap).
    t = s / 2
    width, height = cols * s, rows * s
    for name, x0, x1, y0, y1 in (
        ("boundary_south", -t, width + t, -t, 0.0),
        ("boundary_north", -t, width + t, height, height + t),
        ("boundary_west", -t, 0.0, 0.0, height),
        ("boundary_east", width, width + t, 0.0, height),
    ):
        _box(world, name, x0, x1, y0, y1, 0, WALL_HEIGHT, wall_class, "wall")

    # The top camera over the middle, high enough to see the whole map.
    top = spec.camera("top")
    fovy = math.radians(top.fovy)
    span = max(height, width * 3 / 4) / 2 + s / 2  # frames are 4:3 by default
    top.pos = [width / 2, height / 2, span / math.tan(fovy / 2)]
    floor = spec.material("floor")
    floor.texrepeat = [1 / (2 * s), 1 / (2 * s)]  # one checker square per tile, if textured
    if spec.material("grid") is not None:
        # Tile edges as thin flat boxes: texturing the whole floor cost software GL half the
        # top view's frame rate (benchmarks/render.py); a few hundred boxes cost almost nothing.
        half = max(0.006 * s, span / 400)  # about a pixel wide in a 480-pixel-high top view
        for c in range(cols + 1):
            x0, x1 = c * s - half, c * s + half
            _box(world, f"grid_col_{c}", x0, x1, 0, height, 0, 0.001, marking_class, "grid")
        for r in range(rows + 1):
            y0, y1 = r * s - half, r * s + half
            _box(world, f"grid_row_{r}", 0, width, y0, y1, 0, 0.001, marking_class, "grid")


class CoverageGrid:
    """Which parts of the floor the cleaning footprint has passed over.

    The floor is split into ``cells_per_tile ** 2`` square cells per tile. :meth:`sweep` marks
    every free cell whose centre lies within the footprint radius of the segment the
    footprint centre moved along (a capsule), so coverage follows the path, not only the
    points where steps end.
    """

    def __init__(self, frame: RoomFrame, cells_per_tile: int, radius: float) -> None:
        layout, k = frame.layout, cells_per_tile
        self.frame, self.k, self.radius = frame, k, radius
        self.cell = frame.tile_size / k
        free = np.array(
            [[layout.is_free((r, c)) for c in range(layout.width)] for r in range(layout.height)]
        )
        # Row 0 of the grid is the bottom (y = 0): index [iy, ix].
        self.free = np.kron(free[::-1], np.ones((k, k), dtype=bool))
        self.cleaned = np.zeros_like(self.free)
        self.total = int(self.free.sum())
        self.count = 0
        # Cell centres along x and y, computed once for sweep's windows.
        self._centres = (np.arange(max(self.free.shape) + 1) + 0.5) * self.cell
        self._centre_list = self._centres.tolist()
        self._patch_size = 0

    def __getstate__(self) -> dict:
        # The padded grids of patch() hold ``cleaned`` as a view, which a pickle would split
        # from them: copy ``cleaned`` alone, and let patch() pad it again.
        state = {k: v for k, v in self.__dict__.items() if not k.startswith("_pad")}
        state["cleaned"] = self.cleaned.copy()
        state["_patch_size"] = 0
        return state

    def reset(self) -> None:
        self.cleaned[:] = False
        self.count = 0

    @property
    def fraction(self) -> float:
        return self.count / self.total

    def sweep(self, x0: float, y0: float, x1: float, y1: float) -> int:
        """Mark cells under the footprint moving from (x0, y0) to (x1, y1); return how many are new."""
        r, c = self.radius, self.cell
        ny, nx = self.free.shape
        ix0 = max(int((min(x0, x1) - r) / c), 0)
        ix1 = min(int((max(x0, x1) + r) / c) + 1, nx)
        iy0 = max(int((min(y0, y1) - r) / c), 0)
        iy1 = min(int((max(y0, y1) + r) / c) + 1, ny)
        if ix0 >= ix1 or iy0 >= iy1:
            return 0
        free = self.free[iy0:iy1, ix0:ix1]
        window = self.cleaned[iy0:iy1, ix0:ix1]
        # The free cells not yet cleaned (free > cleaned); none is the common case of driving
        # over cleaned floor, and a few (the edge of the cleaned area) are tested one by one
        # in Python floats: the same arithmetic as the NumPy path, without its dozen calls.
        dirty_y, dirty_x = np.nonzero(free > window)
        if len(dirty_y) == 0:
            return 0
        if len(dirty_y) <= _FEW_CELLS:
            return self._sweep_cells(x0, y0, x1, y1, window, ix0, iy0, dirty_x, dirty_y)
        centres = self._centres
        px = centres[ix0:ix1] - x0  # broadcast as a row ...
        py = (centres[iy0:iy1] - y0)[:, None]  # ... against a column
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        if length2 > 0:
            # minimum/maximum, not np.clip: the same numbers without np.clip's Python wrapper
            # (this runs every control step on a window of a few dozen cells).
            t = np.minimum(np.maximum((px * dx + py * dy) / length2, 0.0), 1.0)
            px, py = px - t * dx, py - t * dy
        hit = (px * px + py * py <= r * r) & free
        new = hit & ~window
        n = np.count_nonzero(new)
        if n:
            window |= new
            self.count += n
        return n

    def _sweep_cells(self, x0, y0, x1, y1, window, ix0, iy0, dirty_x, dirty_y) -> int:
        """:meth:`sweep` for a few candidate cells (window-relative indices)."""
        centres = self._centre_list
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        r2 = self.radius * self.radius
        n = 0
        for iy, ix in zip(dirty_y.tolist(), dirty_x.tolist(), strict=True):
            px = centres[ix0 + ix] - x0
            py = centres[iy0 + iy] - y0
            if length2 > 0:
                t = min(max((px * dx + py * dy) / length2, 0.0), 1.0)
                px, py = px - t * dx, py - t * dy
            if px * px + py * py <= r2:
                window[iy, ix] = True
                n += 1
        self.count += n
        return n

    def patch(self, x: float, y: float, heading: float, size: int) -> np.ndarray:
        """A size x size egocentric view (robot at the centre, facing +row): 1 cleaned, 0 dirty, -1 blocked."""
        if self._patch_size != size:
            self._pad_for(size)
        fwd, left = self._fwd, self._left
        ch, sh = math.cos(heading), math.sin(heading)
        wx = x + fwd * ch - left * sh
        wy = y + fwd * sh + left * ch
        ix = np.floor(wx / self.cell).astype(np.intp)
        iy = np.floor(wy / self.cell).astype(np.intp)
        ny, nx = self.free.shape
        m = self._pad_margin
        if 0.0 <= x <= nx * self.cell and 0.0 <= y <= ny * self.cell:
            # The robot is on the map, so the patch lies within the padding around it, which
            # reads as blocked: two lookups instead of masking the cells off the map.
            ix += m
            iy += m
            out = self._pad_cleaned[iy, ix].astype(np.float64)
            out[~self._pad_free[iy, ix]] = -1.0
            return out
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        ix[~inside] = 0
        iy[~inside] = 0
        out = self.cleaned[iy, ix].astype(np.float64)
        out[~(inside & self.free[iy, ix])] = -1.0
        return out

    def _pad_for(self, size: int) -> None:
        """The patch offsets for ``size``, and ``free`` and ``cleaned`` inside a margin of
        blocked cells wide enough for a patch around any point of the map; ``cleaned``
        becomes a view into its padded grid (sweep and direct writes show in both)."""
        offsets = (np.arange(size) - (size - 1) / 2) * self.cell
        self._fwd, self._left = np.meshgrid(offsets[::-1], offsets, indexing="ij")
        m = int(math.ceil((size - 1) / 2 * math.sqrt(2))) + 2
        ny, nx = self.free.shape
        self._pad_free = np.zeros((ny + 2 * m, nx + 2 * m), dtype=bool)
        self._pad_free[m : m + ny, m : m + nx] = self.free
        self._pad_cleaned = np.zeros_like(self._pad_free)
        self._pad_cleaned[m : m + ny, m : m + nx] = self.cleaned
        self.cleaned = self._pad_cleaned[m : m + ny, m : m + nx]
        self._pad_margin = m
        self._patch_size = size

    def cleaned_boxes(self) -> list[tuple[float, float, float, float]]:
        """The cleaned area as (x0, x1, y0, y1) boxes, one per run of cells in a grid row."""
        boxes = []
        for iy in np.flatnonzero(self.cleaned.any(axis=1)):
            row = self.cleaned[iy]
            edges = np.flatnonzero(np.diff(np.concatenate(([0], row.view(np.int8), [0]))))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                boxes.append((a * self.cell, b * self.cell, iy * self.cell, (iy + 1) * self.cell))
        return boxes


def push_direction(layout: Layout, tile: Tile) -> tuple[float, float] | None:
    """The world (dx, dy) a push tile pushes towards, or None."""
    move = PUSH.get(layout.char(tile))
    return None if move is None else RoomFrame.world_direction(move)
