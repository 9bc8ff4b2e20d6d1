"""CoverageGrid's fast paths against plain per-cell definitions."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from robolab.envs.room import CoverageGrid, RoomFrame
from robolab.layouts import get_layout


def _grid(cells_per_tile: int = 4) -> CoverageGrid:
    return CoverageGrid(RoomFrame(get_layout("seed-room-a"), 0.5), cells_per_tile, 0.25)


def _patch_by_cells(grid: CoverageGrid, x: float, y: float, heading: float, size: int):
    """The patch's definition, cell by cell: 1 cleaned, 0 dirty, -1 blocked or off the map."""
    out = np.empty((size, size))
    half = (size - 1) / 2
    ny, nx = grid.free.shape
    for i in range(size):
        for j in range(size):
            fwd, left = (half - i) * grid.cell, (j - half) * grid.cell
            wx = x + fwd * math.cos(heading) - left * math.sin(heading)
            wy = y + fwd * math.sin(heading) + left * math.cos(heading)
            ix, iy = math.floor(wx / grid.cell), math.floor(wy / grid.cell)
            if not (0 <= ix < nx and 0 <= iy < ny) or not grid.free[iy, ix]:
                out[i, j] = -1.0
            else:
                out[i, j] = float(grid.cleaned[iy, ix])
    return out


@pytest.mark.parametrize("size", [1, 7, 15])
def test_patch_matches_its_cell_by_cell_definition(size: int) -> None:
    grid = _grid()
    rng = np.random.default_rng(0)
    width, height = grid.free.shape[1] * grid.cell, grid.free.shape[0] * grid.cell
    for _ in range(20):
        x0, y0 = rng.uniform(0, width), rng.uniform(0, height)
        grid.sweep(x0, y0, x0 + rng.uniform(-1, 1), y0 + rng.uniform(-1, 1))
    # On the map (the padded lookups), on its very edges and corners, and off it (masking).
    points = [(rng.uniform(0, width), rng.uniform(0, height)) for _ in range(40)]
    points += [(0.0, 0.0), (width, height), (0.0, height), (width, 0.0), (width / 2, 0.0)]
    points += [(-0.3, 1.0), (width + 0.2, height + 0.4)]
    for x, y in points:
        heading = rng.uniform(-math.pi, math.pi)
        np.testing.assert_array_equal(
            grid.patch(x, y, heading, size), _patch_by_cells(grid, x, y, heading, size)
        )


def test_patch_sees_writes_resets_and_copies() -> None:
    grid = _grid()
    x, y = 2.25, 1.25
    grid.patch(x, y, 0.0, 7)  # pads the grids; cleaned is a view into them from now on
    iy, ix = int(y / grid.cell), int(x / grid.cell)
    assert grid.free[iy, ix] and grid.patch(x, y, 0.0, 7)[3, 3] == 0.0
    grid.cleaned[iy, ix] = True  # written directly, as a test of the env does
    assert grid.patch(x, y, 0.0, 7)[3, 3] == 1.0
    grid.reset()
    assert grid.patch(x, y, 0.0, 7)[3, 3] == 0.0
    # A copy's own sweeps show in its own patch, and not in the original's.
    for clone in (copy.deepcopy(grid), pickle.loads(pickle.dumps(grid))):
        assert clone.sweep(x, y, x, y) > 0
        assert clone.patch(x, y, 0.0, 7)[3, 3] == 1.0
        assert clone.cleaned[iy, ix]
        assert grid.patch(x, y, 0.0, 7)[3, 3] == 0.0 and not grid.cleaned[iy, ix]


def test_sweep_marks_the_cells_within_the_radius_of_the_segment() -> None:
    grid = _grid()
    x0, y0, x1, y1 = 1.1, 1.3, 2.4, 1.9
    new = grid.sweep(x0, y0, x1, y1)
    ny, nx = grid.free.shape
    expected = np.zeros_like(grid.free)
    for iy in range(ny):
        for ix in range(nx):
            px, py = (ix + 0.5) * grid.cell, (iy + 0.5) * grid.cell
            dx, dy = x1 - x0, y1 - y0
            t = min(max(((px - x0) * dx + (py - y0) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
            d2 = (px - x0 - t * dx) ** 2 + (py - y0 - t * dy) ** 2
            expected[iy, ix] = grid.free[iy, ix] and d2 <= grid.radius**2
    np.testing.assert_array_equal(grid.cleaned, expected)
    assert new == grid.count == expected.sum() > 0


def test_sweep_of_a_few_cells_is_the_numpy_sweep(monkeypatch: pytest.MonkeyPatch) -> None:
    # sweep tests up to _FEW_CELLS candidate cells in Python floats (for speed); the
    # cells it cleans must be exactly those of the NumPy path, on random short and long
    # segments, on and off the map.
    import robolab.envs.room as room

    frame = RoomFrame(get_layout("seed-office"), 0.5)
    fast, numpy_only = CoverageGrid(frame, 4, 0.25), CoverageGrid(frame, 4, 0.25)
    rng = np.random.default_rng(0)
    width, height = frame.layout.width * 0.5, frame.layout.height * 0.5
    few = fast_paths = 0
    for k in range(3000):
        x0, y0 = rng.uniform(-0.3, width + 0.3), rng.uniform(-0.3, height + 0.3)
        step = 0.02 if k % 2 else 0.3
        x1, y1 = (x0, y0) if k % 5 == 0 else (x0 + rng.normal(0, step), y0 + rng.normal(0, step))
        dirty = fast.free & ~fast.cleaned
        n_fast = fast.sweep(x0, y0, x1, y1)
        monkeypatch.setattr(room, "_FEW_CELLS", -1)
        n_numpy = numpy_only.sweep(x0, y0, x1, y1)
        monkeypatch.undo()
        assert n_fast == n_numpy
        few += int(0 < dirty.sum())
        fast_paths += int(0 < n_fast <= room._FEW_CELLS)
    np.testing.assert_array_equal(fast.cleaned, numpy_only.cleaned)
    assert fast.count == numpy_only.count == int(fast.cleaned.sum()) > 0
    assert fast_paths > 50  # the Python path was exercised
