from __future__ import annotations

import math

import numpy as np
import pytest

from robolab.envs.coverage_maps import CoverageMaps, TotalVariation, frontier_mask


def _room() -> np.ndarray:
    """8 x 8 cells of 1 m: a wall around a 6 x 6 interior with one pillar at (iy 4, ix 3)."""
    free = np.ones((8, 8), dtype=bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    free[4, 3] = False
    return free


def _hand_made() -> CoverageMaps:
    maps = CoverageMaps(_room(), 1.0, size=4, scales=2, factor=2)
    maps.add_cleaned(np.array([2, 2, 3]), np.array([2, 3, 2]))
    return maps


# The robot at (4.1, 4.1): scale 0 sees cells ix 2..5 (columns, west to east) and iy 5..2
# (rows, north to south) when it faces north.
NORTH_SCALE_0 = {
    "coverage": [[0, 0, 0, 0], [0, 0, 0, 0], [255, 0, 0, 0], [255, 255, 0, 0]],
    "obstacle": [[0, 0, 0, 0], [0, 255, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]],
    "frontier": [[0, 0, 0, 0], [255, 0, 0, 0], [0, 255, 0, 0], [0, 0, 255, 0]],
}
# Scale 1: pixels of 2 x 2 cells (blocks fixed at even coordinates), blocks bx 0..3, by 3..0.
NORTH_SCALE_1 = {
    # block (by 1, bx 1) holds 3 cleaned cells of 4: 255 * 3 / 4 rounded
    "coverage": [[0, 0, 0, 0], [0, 0, 0, 0], [0, 191, 0, 0], [0, 0, 0, 0]],
    # every block touching the wall, and the pillar's block (by 2, bx 1)
    "obstacle": [
        [255, 255, 255, 255],
        [255, 255, 0, 255],
        [255, 0, 0, 255],
        [255, 255, 255, 255],
    ],
    # frontier cells (1,2) (1,3) (2,1) (3,1) (2,4) (3,3) (4,2) pooled with max
    "frontier": [[0, 0, 0, 0], [0, 255, 0, 0], [255, 255, 255, 0], [0, 255, 0, 0]],
}


def test_finest_scale_matches_the_hand_drawn_maps_facing_north() -> None:
    obs = _hand_made().observe(4.1, 4.1, math.pi / 2)
    assert obs.shape == (6, 4, 4) and obs.dtype == np.uint8
    for channel, name in enumerate(("coverage", "obstacle", "frontier")):
        np.testing.assert_array_equal(obs[channel], NORTH_SCALE_0[name], err_msg=name)


def test_coarse_scale_pools_mean_coverage_and_max_obstacle_and_frontier() -> None:
    obs = _hand_made().observe(4.1, 4.1, math.pi / 2)
    for channel, name in enumerate(("coverage", "obstacle", "frontier")):
        np.testing.assert_array_equal(obs[3 + channel], NORTH_SCALE_1[name], err_msg=name)


def test_facing_east_is_the_north_view_turned_a_quarter() -> None:
    maps = _hand_made()
    north = maps.observe(4.1, 4.1, math.pi / 2)
    east = maps.observe(4.1, 4.1, 0.0)
    # Facing east, what was to the right (east) is now ahead (row 0).
    np.testing.assert_array_equal(east, np.rot90(north, 1, axes=(1, 2)))
    assert not np.array_equal(east, north)
    west = maps.observe(4.1, 4.1, math.pi)
    np.testing.assert_array_equal(west, np.rot90(north, -1, axes=(1, 2)))


def test_outside_the_grid_is_obstacle() -> None:
    maps = CoverageMaps(np.ones((4, 4), dtype=bool), 1.0, size=4, scales=1)
    obs = maps.observe(0.6, 0.6, math.pi / 2)  # at the south-west corner cell, facing north
    # column 0 lies west of the grid (x < 0), row 3 south of it (y < 0)
    expected = np.zeros((4, 4), dtype=np.uint8)
    expected[:, :1] = 255
    expected[3:, :] = 255
    np.testing.assert_array_equal(obs[1], expected)


def test_frontier_definition_on_a_small_grid() -> None:
    free = np.ones((3, 4), dtype=bool)
    free[0, 3] = False
    cleaned = np.zeros_like(free)
    cleaned[1, 1] = True
    expected = np.zeros_like(free)
    expected[0, 1] = expected[2, 1] = expected[1, 0] = expected[1, 2] = True
    np.testing.assert_array_equal(frontier_mask(cleaned, free), expected)
    cleaned[1, 2] = True  # its neighbour (0, 2) joins; (0, 3) is not free
    expected[1, 2] = False
    expected[0, 2] = expected[2, 2] = expected[1, 3] = True
    np.testing.assert_array_equal(frontier_mask(cleaned, free), expected)


@pytest.mark.parametrize("obstacles", ["known", "seen"])
def test_incremental_updates_match_a_recomputation(obstacles: str) -> None:
    rng = np.random.default_rng(3)
    free = rng.random((23, 17)) > 0.2
    maps = CoverageMaps(free, 0.25, size=8, scales=3, obstacles=obstacles)
    truth = np.zeros_like(free)
    for _ in range(60):
        iy, ix = rng.integers(0, 23, 5), rng.integers(0, 17, 5)
        iy, ix = iy[free[iy, ix]], ix[free[iy, ix]]
        truth[iy, ix] = True
        maps.add_cleaned(np.concatenate([iy, iy]), np.concatenate([ix, ix]))  # repeats count once
        if obstacles == "seen":
            maps.mark_obstacles(rng.uniform(-1, 5, 3), rng.uniform(-1, 7, 3))
    np.testing.assert_array_equal(maps.cleaned, truth)
    believed_free = free if obstacles == "known" else ~maps.obstacle
    np.testing.assert_array_equal(maps.frontier, frontier_mask(truth, believed_free))
    # The pooled counts at every scale equal a pooling from scratch.
    fresh = CoverageMaps(free, 0.25, size=8, scales=3, obstacles=obstacles)
    if obstacles == "seen":
        iy, ix = np.nonzero(maps.obstacle)
        fresh.mark_obstacles((ix + 0.5) * 0.25, (iy + 0.5) * 0.25)
    fresh.sync(truth)
    for heading in (0.0, 1.0, 2.5):
        np.testing.assert_array_equal(
            maps.observe(3.0, 2.0, heading), fresh.observe(3.0, 2.0, heading)
        )


def test_seen_mode_marks_only_what_the_rays_hit_and_cleaning_unmarks() -> None:
    maps = CoverageMaps(_room(), 1.0, size=4, scales=1, obstacles="seen")
    # Nothing seen yet: only outside the grid is obstacle, and the walls read free.
    assert not maps.obstacle.any()
    assert maps.observe(4.1, 4.1, math.pi / 2)[1].max() == 0
    maps.mark_obstacles(np.array([3.5, 9.0]), np.array([4.5, 1.0]))  # the pillar; off the grid
    assert maps.obstacle.sum() == 1 and maps.obstacle[4, 3]
    np.testing.assert_array_equal(maps.observe(4.1, 4.1, math.pi / 2)[1], NORTH_SCALE_0["obstacle"])
    maps.add_cleaned(np.array([4]), np.array([3]))  # a wrong mark: the robot cleaned there
    assert not maps.obstacle.any()


def test_total_variation_counts_boundary_edges() -> None:
    free = _room()
    tv = TotalVariation(free)
    # The uncleaned interior (35 cells) against the walls and the pillar: 6 * 4 + 4 edges.
    assert tv.value == tv.recompute() == 28
    # One cell in a corner of the interior: 2 edges against walls go, 2 to floor come.
    assert tv.add(np.array([1]), np.array([1])) == 0
    # Its neighbour along the wall: -1 (wall) -1 (the cleaned cell) +1 (the floor beyond) +1
    assert tv.add(np.array([1]), np.array([2])) == 0
    # A cell in the open, on its own: four new edges.
    assert tv.add(np.array([5]), np.array([5])) == 4
    assert tv.value == tv.recompute() == 32
    iy, ix = np.nonzero(free)
    tv.add(iy, ix)
    assert tv.value == tv.recompute() == 0


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_total_variation_counts_as_the_original_after_a_reset(how: str) -> None:
    import copy
    import pickle

    tv = TotalVariation(_room())
    tv.add(np.array([1, 1, 2]), np.array([1, 2, 2]))
    twin = pickle.loads(pickle.dumps(tv)) if how == "pickle" else copy.deepcopy(tv)
    for t in (tv, twin):
        t.reset()
        # ``grid`` reads the copy's own state: after the reset nothing is done.
        assert not t.grid[_room()].any()
        assert t.add(np.array([1, 5]), np.array([1, 5])) == 4
    assert twin.value == tv.value == twin.recompute()


def test_bad_arguments_say_what_to_change() -> None:
    with pytest.raises(ValueError, match="obstacles must be one of"):
        CoverageMaps(_room(), 1.0, obstacles="guess")
    with pytest.raises(ValueError, match="size must be an integer >= 2"):
        CoverageMaps(_room(), 1.0, size=1)
    with pytest.raises(ValueError, match="cell must be a positive"):
        CoverageMaps(_room(), 0.0)
