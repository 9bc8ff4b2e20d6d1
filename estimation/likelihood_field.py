"""The likelihood field of a room: the signed distance to the nearest wall, on a fine grid.

Thrun, Burgard and Fox's *likelihood field* (Probabilistic Robotics, 6.4) scores a range
reading by where it ends: the reading ``z`` of a ray from ``o`` along ``d`` ends at
``o + z d``, and the farther that end point lies from any surface of the map, the less likely
the reading. :class:`LikelihoodField` precomputes, once per room, the signed distance from
every point of the plane to the room's solid boxes (:func:`robolab.estimation.rangefinder.layout_boxes`:
walls, no-entry boxes and the outer boundary), positive in free space and negative inside a
box, on a grid of ``resolution`` (1 cm by default), and reads it back by bilinear
interpolation. A particle filter then pays a few array look-ups per particle and ray where a
ray cast pays a slab test against every box.

The grid values are exact: the distance from a grid node to the union of the boxes is the
least distance to any one box, and from a node inside a box to the free space the least
distance to any free rectangle (the runs of free tiles in each row, and the plane beyond the
outer boundary). Between nodes the interpolation is exact where the distance is linear (in
front of a face) and off by at most a fraction of the grid step near corners and where two
walls are equally near (measured at 1 cm: 0.5 mm at worst over 20,000 random points of
seed-office, 0.02 mm rms).

The same distances give the robot's free configuration space: a pose is possible only if its
centre keeps the robot's radius from every box (:meth:`LikelihoodField.sample_free` draws
poses uniformly from it, for a particle filter that starts knowing nothing).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from robolab.checks import check_number
from robolab.estimation.rangefinder import layout_boxes
from robolab.layouts import BLOCKED, Layout, get_layout

__all__ = ["LikelihoodField", "signed_distance"]

# Grid nodes handled per block when the field is computed (bounds the temporary arrays).
_BLOCK = 16384
# Free space beyond the outer boundary: four half-planes as boxes this far out (m).
_FAR = 1.0e6


def _rect_distance(px: np.ndarray, py: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Least Euclidean distance from each point (n,) to the rectangles ``boxes`` (b, 4+)
    as rows ``(x0, x1, y0, y1, ...)``; 0 inside one."""
    dx = np.maximum(np.maximum(boxes[:, 0] - px[:, None], px[:, None] - boxes[:, 1]), 0.0)
    dy = np.maximum(np.maximum(boxes[:, 2] - py[:, None], py[:, None] - boxes[:, 3]), 0.0)
    return np.sqrt(dx * dx + dy * dy).min(axis=1)


def _free_boxes(layout: Layout, tile_size: float) -> np.ndarray:
    """The free space as rectangles ``(x0, x1, y0, y1)``: each row's runs of free tiles, and
    the plane beyond the outer boundary (which :func:`layout_boxes` makes half a tile thick)."""
    s = tile_size
    rows = layout.height
    boxes = []
    for r, row in enumerate(layout.rows):
        top, bottom = (rows - r) * s, (rows - r - 1) * s
        start = None
        for c, ch in enumerate(row + "#"):
            free = ch not in BLOCKED
            if free and start is None:
                start = c
            elif not free and start is not None:
                boxes.append((start * s, c * s, bottom, top))
                start = None
    t = s / 2
    width, height = layout.width * s, rows * s
    boxes += [
        (-_FAR, -t, -_FAR, _FAR),
        (width + t, _FAR, -_FAR, _FAR),
        (-_FAR, _FAR, -_FAR, -t),
        (-_FAR, _FAR, height + t, _FAR),
    ]
    return np.array(boxes, dtype=float)


def _solid_and_free(
    layout: Layout, tile_size: float, min_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """The boxes taller than ``min_height`` and the free rectangles around them (lower boxes
    count as free: the rays pass over them)."""
    solid = layout_boxes(layout, tile_size, min_height=min_height)
    free = _free_boxes(layout, tile_size)
    low = layout_boxes(layout, tile_size)
    low = low[low[:, 4] <= min_height, :4]
    return solid, np.concatenate((free, low)) if len(low) else free


def signed_distance(
    layout: str | Layout, points: Any, tile_size: float = 0.5, min_height: float = 0.0
) -> np.ndarray:
    """The exact signed distance (m) from ``points`` (..., 2) to the room's boxes taller than
    ``min_height``: positive in free space, negative inside a box (the depth to free space)."""
    pts = np.asarray(points, dtype=float)
    flat = pts.reshape(-1, 2)
    solid, free = _solid_and_free(get_layout(layout), tile_size, min_height)
    out = np.empty(len(flat))
    for start in range(0, len(flat), _BLOCK):
        px, py = flat[start : start + _BLOCK, 0], flat[start : start + _BLOCK, 1]
        outside = _rect_distance(px, py, solid)
        inside = _rect_distance(px, py, free)
        out[start : start + _BLOCK] = np.where(outside > 0.0, outside, -inside)
    return out.reshape(pts.shape[:-1])


def _separable_distance(gx: np.ndarray, gy: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Least distance from every node of the grid ``gx`` x ``gy`` to the rectangles
    ``boxes``, (ny, nx): per box the x and y gaps are 1-D, so the grid costs one add and one
    minimum per node and box."""
    best = np.full((gy.size, gx.size), np.inf)
    for x0, x1, y0, y1 in boxes[:, :4]:
        dx = np.maximum(np.maximum(x0 - gx, gx - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - gy, gy - y1), 0.0)
        np.minimum(best, dy[:, None] ** 2 + dx[None, :] ** 2, out=best)
    return np.sqrt(best)


@functools.lru_cache(maxsize=16)
def _grid(
    rows: tuple[str, ...], tile_size: float, resolution: float, min_height: float
) -> tuple[np.ndarray, float, float]:
    """The signed distance (float32) on the grid nodes ``(x0 + i res, y0 + j res)``, shape
    (ny, nx), and ``(x0, y0)``: the outer boundary and a margin of 10 cm around it (cached
    per room)."""
    layout = Layout(rows, "field")
    margin = tile_size / 2 + 0.1
    x0, y0 = -margin, -margin
    nx = int(math.ceil((layout.width * tile_size + 2 * margin) / resolution)) + 1
    ny = int(math.ceil((layout.height * tile_size + 2 * margin) / resolution)) + 1
    gx = x0 + resolution * np.arange(nx)
    gy = y0 + resolution * np.arange(ny)
    solid, free = _solid_and_free(layout, tile_size, min_height)
    outside = _separable_distance(gx, gy, solid)
    inside = _separable_distance(gx, gy, free)
    field = np.where(outside > 0.0, outside, -inside).astype(np.float32)
    field.flags.writeable = False
    return field, x0, y0


class LikelihoodField:
    """The signed distance to the nearest surface of a room, precomputed on a grid.

    Args:
        layout: the room (a name, a map or a :class:`~robolab.layouts.Layout`).
        tile_size: metres per tile (the env's ``frame.tile_size``).
        resolution: the grid step (m); 1 cm by default (the field of seed-office is then
            870 x 770 nodes, 5.4 MB, computed in about 1 s and cached per room).
        min_height: boxes this low or lower are left out (the rangefinders' height: the rays
            pass over lower boxes; every box of robolab's rooms is taller than 0.07 m).

    :meth:`distance` is the signed distance at any points (bilinear between the nodes; off
    the grid, the distance at its edge plus the way out to the point).
    """

    def __init__(
        self,
        layout: str | Layout,
        tile_size: float = 0.5,
        resolution: float = 0.01,
        min_height: float = 0.0,
    ) -> None:
        self.layout = get_layout(layout)
        self.tile_size = check_number("tile_size", tile_size, 0, low_open=True)
        self.resolution = check_number("resolution", resolution, 0, 0.25, low_open=True)
        self.min_height = check_number("min_height", min_height, 0)
        self.grid, self.x0, self.y0 = _grid(
            self.layout.rows, self.tile_size, self.resolution, self.min_height
        )
        self.ny, self.nx = self.grid.shape
        self._flat = self.grid.ravel()
        self._free_cells: dict[float, np.ndarray] = {}

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x0, x1, y0, y1)`` of the grid (m)."""
        r = self.resolution
        return (self.x0, self.x0 + r * (self.nx - 1), self.y0, self.y0 + r * (self.ny - 1))

    def distance(self, x: Any, y: Any) -> np.ndarray:
        """The signed distance (m) at the points ``(x, y)`` (arrays of one shape)."""
        return self._lookup(x, y, gradient=False)[0]

    def distance_and_gradient(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """The signed distance and its gradient (..., 2) at the points ``(x, y)`` (the
        gradient of the bilinear interpolant: a unit vector away from the nearest surface in
        front of a face)."""
        d, g = self._lookup(x, y, gradient=True)
        return d, g

    def _lookup(self, x: Any, y: Any, gradient: bool) -> tuple[np.ndarray, Any]:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        r = self.resolution
        fx = (x - self.x0) * (1.0 / r)
        fy = (y - self.y0) * (1.0 / r)
        cx = np.clip(fx, 0.0, self.nx - 1.0)
        cy = np.clip(fy, 0.0, self.ny - 1.0)
        i = np.minimum(cx.astype(np.intp), self.nx - 2)
        j = np.minimum(cy.astype(np.intp), self.ny - 2)
        tx, ty = cx - i, cy - j
        k = j * self.nx + i
        g = self._flat
        v00, v01 = g[k], g[k + 1]
        v10, v11 = g[k + self.nx], g[k + self.nx + 1]
        # bilinear: (1 - ty) ((1 - tx) v00 + tx v01) + ty ((1 - tx) v10 + tx v11)
        low = v00 + tx * (v01 - v00)
        high = v10 + tx * (v11 - v10)
        d = low + ty * (high - low)
        ox, oy = fx - cx, fy - cy  # grid steps beyond the edge (0 on the grid)
        d = d + r * np.sqrt(ox * ox + oy * oy)
        if not gradient:
            return d, None
        gx = (v01 - v00) + ty * ((v11 - v10) - (v01 - v00))
        gy = high - low
        return d, np.stack((gx, gy), axis=-1) * (1.0 / r)

    def _free(self, clearance: float) -> np.ndarray:
        """Flat indices of the grid cells whose four corners all keep ``clearance``."""
        cells = self._free_cells.get(clearance)
        if cells is None:
            g = self.grid
            ok = (g[:-1, :-1] >= clearance) & (g[:-1, 1:] >= clearance)
            ok &= (g[1:, :-1] >= clearance) & (g[1:, 1:] >= clearance)
            # inside the map only (beyond the outer boundary is free space, but no room)
            r = self.resolution
            x = self.x0 + r * np.arange(self.nx - 1)
            y = self.y0 + r * np.arange(self.ny - 1)
            width = self.layout.width * self.tile_size
            height = self.layout.height * self.tile_size
            ok &= ((y >= 0.0) & (y + r <= height))[:, None] & ((x >= 0.0) & (x + r <= width))
            cells = np.flatnonzero(ok)
            if cells.size == 0:
                raise ValueError(
                    f"room {self.layout.name!r} has no point {clearance} m clear of every wall"
                )
            self._free_cells[clearance] = cells
        return cells

    def free_area(self, clearance: float) -> float:
        """The area (m^2) where a centre keeps ``clearance`` from every box."""
        return float(self._free(clearance).size * self.resolution**2)

    def sample_free(self, n: int, clearance: float, rng: np.random.Generator) -> np.ndarray:
        """``n`` poses (n, 3) uniform over the free configuration space: the centre uniform
        over the points ``clearance`` clear of every box (by grid cell), the heading uniform
        on ``[-pi, pi)``."""
        cells = self._free(clearance)
        pick = cells[rng.integers(0, cells.size, size=n)]
        j, i = np.divmod(pick, self.nx - 1)
        u = rng.random((n, 3))
        r = self.resolution
        out = np.empty((n, 3))
        out[:, 0] = self.x0 + r * (i + u[:, 0])
        out[:, 1] = self.y0 + r * (j + u[:, 1])
        out[:, 2] = 2.0 * math.pi * u[:, 2] - math.pi
        return out
