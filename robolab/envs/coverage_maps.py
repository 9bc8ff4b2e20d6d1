"""Egocentric multi-scale coverage, obstacle and frontier maps for the learning cleaner.

The representation of Jonnarth, Zhao and Felsberg, "Learning Coverage Paths in Unknown
Environments with Deep Reinforcement Learning" (ICML 2024): ``scales`` maps of ``size`` x
``size`` pixels, each centred on the robot and rotated to its heading; a pixel of scale ``i``
spans ``factor**i`` x ``factor**i`` cells of the coverage grid, so the coarsest scale sees
``factor**(scales - 1)`` times farther than the finest and any room fits a fixed-size input.
Three channels per scale, ``uint8`` 0..255:

* coverage: the fraction of the pixel's cells that are cleaned (mean pooling);
* obstacle: 255 if any of its cells is an obstacle (max pooling); cells outside the grid are
  obstacles;
* frontier: 255 if any of its cells is frontier (max pooling): a cell believed free, not
  cleaned, with a cleaned 4-neighbour.

Channels are ordered by scale: ``[3 * i + 0, 1, 2]`` are coverage, obstacle, frontier of scale
``i``. Image row 0 is ahead of the robot and column 0 to its left, so a robot facing north
(+y) sees the map as it is drawn (north up, west left).

Grids are indexed ``[iy, ix]`` with row 0 at ``y = 0`` (as :class:`robolab.envs.room.CoverageGrid`),
cell ``(iy, ix)`` covering ``[ix * cell, (ix + 1) * cell) x [iy * cell, (iy + 1) * cell)``.

Everything is pure NumPy and incremental: the pooled grids of every scale live in one flat
buffer, a change of a few cells updates only the pooled pixels over them, and an observation is
one gather at precomputed offsets. Pixels are sampled at their centres (nearest neighbour) in
the pooled grids, whose blocks are fixed in the world.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robolab.checks import check_count

__all__ = ["OBSTACLE_MODES", "CoverageMaps", "TotalVariation", "frontier_mask"]

OBSTACLE_MODES = ("known", "seen")
MAX_MAP_SIZE, MAX_MAP_SCALES, MAX_MAP_FACTOR = 256, 8, 8
_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1))


def frontier_mask(cleaned: np.ndarray, believed_free: np.ndarray) -> np.ndarray:
    """Cells believed free, not cleaned, with a cleaned 4-neighbour (the reference definition)."""
    near = np.zeros_like(cleaned)
    near[1:] |= cleaned[:-1]
    near[:-1] |= cleaned[1:]
    near[:, 1:] |= cleaned[:, :-1]
    near[:, :-1] |= cleaned[:, 1:]
    return believed_free & ~cleaned & near


class CoverageMaps:
    """The robot's maps of one room's coverage grid, kept up to date cell by cell.

    ``free`` is the grid's free floor (True where the robot can clean). With
    ``obstacles="known"`` the obstacle map is ``~free`` from the start (the layout known in
    advance); with ``"seen"`` it holds only the cells marked by :meth:`mark_obstacles` (where a
    rangefinder ray ended), every other cell being believed free, and a cell is unmarked once
    it is cleaned (the robot has been there). Call :meth:`add_cleaned` with the newly cleaned
    cells and :meth:`observe` for the maps at a pose.
    """

    def __init__(
        self,
        free: np.ndarray,
        cell: float,
        *,
        size: int = 24,
        scales: int = 4,
        factor: int = 2,
        obstacles: str = "known",
    ) -> None:
        free = np.asarray(free, dtype=bool)
        if free.ndim != 2 or min(free.shape) < 1:
            raise ValueError(f"free must be a 2-D grid of cells, got shape {free.shape}")
        if not (math.isfinite(cell) and cell > 0):
            raise ValueError(f"cell must be a positive size in metres, got {cell!r}")
        # Upper bounds: the observation holds 3 x scales x size^2 bytes, and a pixel of the
        # coarsest scale spans factor^(scales - 1) cells.
        for name, value, low, high in (
            ("size", size, 2, MAX_MAP_SIZE),
            ("scales", scales, 1, MAX_MAP_SCALES),
            ("factor", factor, 2, MAX_MAP_FACTOR),
        ):
            check_count(name, value, high, low, what="map " + name)
        if obstacles not in OBSTACLE_MODES:
            raise ValueError(f"obstacles must be one of {OBSTACLE_MODES}, got {obstacles!r}")
        self.free, self.cell, self.size, self.scales = free, float(cell), size, scales
        self.factor, self.obstacles = factor, obstacles
        ny, nx = free.shape
        self.shape = (ny, nx)
        # Flat grids padded by two cells (obstacle, never cleaned) so that a cell's
        # neighbours, and theirs, need no bounds checks.
        self._w = nx + 4
        self._grid_shape = (ny + 4, nx + 4)
        cells = (ny + 4) * (nx + 4)
        self._cleaned = np.zeros(cells, dtype=bool)
        self._obstacle = np.ones(cells, dtype=bool)
        self._frontier = np.zeros(cells, dtype=bool)
        self._near = np.zeros(cells, dtype=np.int8)  # cleaned 4-neighbours of each cell
        self._offsets = np.array([1, -1, self._w, -self._w], dtype=np.intp)

        # Pooled grids of every scale in one flat buffer; each scale's grid has a margin of
        # `pad` pixels (obstacle) so that every rotated sample falls inside it.
        pad = int(math.ceil(size * math.sqrt(0.5))) + 2
        self._pad = pad
        self._block = np.array([factor**i for i in range(scales)], dtype=np.intp)
        self._dims = []  # (H, W) of each scale's padded grid
        bases, base = [], 0
        for k in self._block:
            h, w = -(-ny // k) + 2 * pad, -(-nx // k) + 2 * pad
            self._dims.append((h, w))
            bases.append(base)
            base += h * w
        self._base = np.array(bases, dtype=np.intp)
        self._width = np.array([w for _, w in self._dims], dtype=np.intp)
        self._n = base
        self._count = np.zeros((3, base), dtype=np.int32)  # cleaned, obstacle, frontier cells
        self._image = np.zeros((3, base), dtype=np.uint8)
        self._cells = np.ones(base, dtype=np.int32)  # cells of the grid under each pixel
        for i, k in enumerate(self._block):
            self._view(self._cells, i)[:] = k * k
        # Each grid cell's pixel at every scale: (scales, cells); the padding maps to 0.
        iy, ix = np.divmod(np.arange(cells), self._w)
        iy, ix = iy - 2, ix - 2
        k = self._block[:, None]
        lut = (
            self._base[:, None]
            + (iy[None] // k + pad) * self._width[:, None]
            + (ix[None] // k + pad)
        )
        lut[:, (iy < 0) | (iy >= ny) | (ix < 0) | (ix >= nx)] = 0
        self._lut = lut

        # Sample offsets (forward, left) of each pixel centre in pixels: the same at every
        # scale, so one rotation serves them all.
        centre = (size - 1) / 2
        rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
        self._fwd = (centre - rows).ravel().astype(np.float64)
        self._left = (centre - cols).ravel().astype(np.float64)
        self._inv_pixel = 1.0 / (self.cell * self._block.astype(np.float64))
        self._extent = (nx * self.cell, ny * self.cell)
        self.reset()

    # -- helpers -----------------------------------------------------------------------------
    def _view(self, flat: np.ndarray, scale: int) -> np.ndarray:
        h, w = self._dims[scale]
        return flat[self._base[scale] : self._base[scale] + h * w].reshape(h, w)

    def _flat(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        return (np.asarray(iy, dtype=np.intp) + 2) * self._w + np.asarray(ix, dtype=np.intp) + 2

    def _inner(self, flat: np.ndarray) -> np.ndarray:
        return flat.reshape(self._grid_shape)[2:-2, 2:-2]

    def _add(self, channel: int, cells: np.ndarray, delta: int | np.ndarray) -> None:
        """Add ``delta`` to the pooled counts over flat grid ``cells`` at every scale."""
        pixels = self._lut[:, cells]
        np.add.at(self._count[channel], pixels, delta)
        self._refresh(channel, pixels.ravel())

    def _refresh(self, channel: int, flat: np.ndarray) -> None:
        count = self._count[channel, flat]
        if channel == 0:
            # Rounded mean: 255 * cleaned / cells.
            self._image[0, flat] = (count * 255 + self._cells[flat] // 2) // self._cells[flat]
        else:
            self._image[channel, flat] = np.where(count > 0, 255, 0)

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Nothing cleaned; obstacles the layout's (``known``) or none seen yet (``seen``)."""
        ny, nx = self.shape
        self._cleaned[:] = False
        self._frontier[:] = False
        self._near[:] = 0
        self._obstacle[:] = True  # the padding stays obstacle
        inner = self._inner(self._obstacle)
        inner[:] = ~self.free if self.obstacles == "known" else False
        self._count[:] = 0
        # Cells outside the grid (the margin, and the part of an edge block past the grid)
        # count as obstacle.
        for i, k in enumerate(self._block):
            h, w = self._dims[i]
            grid = np.ones((h * k, w * k), dtype=bool)
            off = self._pad * k
            grid[off : off + ny, off : off + nx] = inner
            self._view(self._count[1], i)[:] = grid.reshape(h, k, w, k).sum(axis=(1, 3))
        for channel in range(3):
            self._refresh(channel, np.arange(self._n))

    @property
    def cleaned(self) -> np.ndarray:
        """The cleaned cells as the maps know them (a view; do not write)."""
        return self._inner(self._cleaned)

    @property
    def obstacle(self) -> np.ndarray:
        """The obstacle cells as the maps know them (a view; do not write)."""
        return self._inner(self._obstacle)

    @property
    def frontier(self) -> np.ndarray:
        """The frontier cells (a view; do not write)."""
        return self._inner(self._frontier)

    def _update_frontier(self, cells: np.ndarray) -> None:
        """Recompute the frontier at flat grid ``cells`` (unique)."""
        now = (self._near[cells] > 0) & ~self._cleaned[cells] & ~self._obstacle[cells]
        changed = now != self._frontier[cells]
        if changed.any():
            cells, now = cells[changed], now[changed]
            self._frontier[cells] = now
            self._add(2, cells, np.where(now, 1, -1))

    def add_cleaned(self, iy: np.ndarray, ix: np.ndarray) -> None:
        """Mark grid cells (iy, ix) cleaned (cells already cleaned are ignored)."""
        if len(iy) == 0:
            return
        cells = self._flat(iy, ix)
        cells = cells[~self._cleaned[cells]]
        if len(cells) > 1:
            cells = np.unique(cells)  # a cell given twice must count once
        elif len(cells) == 0:
            return
        self._cleaned[cells] = True
        self._add(0, cells, 1)
        if self.obstacles == "seen":
            # The robot has been there: a mark from a noisy ray was wrong.
            marked = cells[self._obstacle[cells]]
            if len(marked):
                self._obstacle[marked] = False
                self._add(1, marked, -1)
        around = (cells[:, None] + self._offsets).ravel()
        np.add.at(self._near, around, 1)
        # A new cell leaves the frontier; its neighbours may join.
        self._update_frontier(np.unique(np.concatenate((cells, around))))

    def sync(self, cleaned: np.ndarray) -> None:
        """Take up every cell of ``cleaned`` (the coverage grid) not yet marked here."""
        iy, ix = np.nonzero(cleaned & ~self.cleaned)
        self.add_cleaned(iy, ix)

    def mark_obstacles(self, x: np.ndarray, y: np.ndarray) -> None:
        """``seen`` mode: mark the cells at world points (x, y) as obstacle (outside: ignored)."""
        if self.obstacles != "seen":
            return
        ix = np.floor(np.asarray(x, dtype=np.float64) / self.cell).astype(np.intp)
        iy = np.floor(np.asarray(y, dtype=np.float64) / self.cell).astype(np.intp)
        ny, nx = self.shape
        keep = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        cells = self._flat(iy[keep], ix[keep])
        cells = cells[~self._obstacle[cells] & ~self._cleaned[cells]]
        if len(cells) == 0:
            return
        cells = np.unique(cells)
        self._obstacle[cells] = True
        self._add(1, cells, 1)
        self._update_frontier(cells)  # an obstacle is never frontier; its neighbours keep theirs

    # -- the observation --------------------------------------------------------------------
    def observe_with_obstacles(
        self, x: float, y: float, heading: float, iy: np.ndarray, ix: np.ndarray
    ) -> np.ndarray:
        """:meth:`observe` with grid cells (iy, ix) drawn as obstacles in this observation
        only (a team's robot sees its teammates' footprints); the maps are left as they were."""
        if len(iy) == 0:
            return self.observe(x, y, heading)
        cells = np.unique(self._flat(iy, ix))
        self._add(1, cells, 1)
        try:
            return self.observe(x, y, heading)
        finally:
            self._add(1, cells, -1)

    def observe(self, x: float, y: float, heading: float) -> np.ndarray:
        """The ``(3 * scales, size, size)`` uint8 maps for the robot at (x, y) facing ``heading``."""
        # Inside the grid every sample lies within the margin (so truncation is floor).
        x = min(max(float(x), 0.0), self._extent[0])
        y = min(max(float(y), 0.0), self._extent[1])
        ch, sh = math.cos(heading), math.sin(heading)
        u = self._fwd * ch - self._left * sh  # pixels east
        v = self._fwd * sh + self._left * ch  # pixels north
        ix = (u + (x * self._inv_pixel + self._pad)[:, None]).astype(np.intp)
        iy = (v + (y * self._inv_pixel + self._pad)[:, None]).astype(np.intp)
        flat = iy * self._width[:, None] + ix
        flat += self._base[:, None]
        out = np.take(self._image, flat, axis=1)  # (3, scales, size * size); 6x fancy indexing
        return out.transpose(1, 0, 2).reshape(3 * self.scales, self.size, self.size)


class TotalVariation:
    """Total variation of the "done" grid (cleaned, or not free): 4-neighbour pairs that differ.

    Cells outside the grid count as done, so a fully cleaned room has a total variation of 0
    and every uncleaned hole adds its perimeter. :meth:`add` returns the change that marking
    new cells cleaned makes, in cell edges, from the new cells' neighbours alone.
    """

    _CHANGE = np.array([1, -1, 0], dtype=np.int64)  # neighbour not done, done, also new

    def __init__(self, free: np.ndarray) -> None:
        free = np.asarray(free, dtype=bool)
        self.free = free
        self._state = np.ones((free.shape[0] + 2, free.shape[1] + 2), dtype=np.int8)
        # A view: 0 where the free floor is not done yet, 1 where done (read-only for callers).
        self.grid = self._state[1:-1, 1:-1]
        self.value = 0
        self.reset()

    def __getstate__(self) -> dict[str, Any]:
        # ``grid`` is a view into ``_state``, which a pickle or deepcopy would split from it.
        return {k: v for k, v in self.__dict__.items() if k != "grid"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.grid = self._state[1:-1, 1:-1]

    def reset(self) -> None:
        self._state[:] = 1
        self._state[1:-1, 1:-1] = ~self.free
        self.value = self.recompute()

    def recompute(self) -> int:
        """The total variation counted over the whole grid."""
        done = self._state > 0
        return int((done[1:] != done[:-1]).sum() + (done[:, 1:] != done[:, :-1]).sum())

    def add_swept(
        self, coverage: Any, x0: float, y0: float, x1: float, y1: float
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """Mark done the cells of ``coverage`` (a :class:`robolab.envs.room.CoverageGrid`, the
        same grid) that are cleaned and not done yet in the window a footprint swept from
        (x0, y0) to (x1, y1), where the only new cells of that sweep lie: the change in total
        variation and the cells (iy, ix)."""
        r, c = coverage.radius, coverage.cell
        ny, nx = coverage.free.shape
        ix0, ix1 = max(int((min(x0, x1) - r) / c), 0), min(int((max(x0, x1) + r) / c) + 1, nx)
        iy0, iy1 = max(int((min(y0, y1) - r) / c), 0), min(int((max(y0, y1) + r) / c) + 1, ny)
        window = (slice(iy0, iy1), slice(ix0, ix1))
        iy, ix = np.nonzero(coverage.cleaned[window] & (self.grid[window] == 0))
        iy += iy0
        ix += ix0
        return self.add(iy, ix), iy, ix

    def add(self, iy: np.ndarray, ix: np.ndarray) -> int:
        """Mark free cells (iy, ix) done; return the change in total variation."""
        py, px = np.asarray(iy, dtype=np.intp) + 1, np.asarray(ix, dtype=np.intp) + 1
        state = self._state
        new = state[py, px] == 0
        py, px = py[new], px[new]
        if len(py) == 0:
            return 0
        if len(py) > 1:  # a cell given twice must count once
            w = state.shape[1]
            py, px = np.divmod(np.unique(py * w + px), w)
        state[py, px] = 2  # new: a pair of two new cells does not change
        delta = 0
        for dy, dx in _NEIGHBOURS:
            delta += int(self._CHANGE[state[py + dy, px + dx]].sum())
        state[py, px] = 1
        self.value += delta
        return delta
