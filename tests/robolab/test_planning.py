"""Tests of robolab.planning: exact coverage walks, the lawn-mower baseline, maze walks."""

from __future__ import annotations

import json
import random
import time
from collections import deque

import pytest

from robolab.layouts import BUILTIN, Layout, get_layout, parse
from robolab.planning import (
    PlanningError,
    Walk,
    boustrophedon,
    check_walk,
    covers,
    exact_coverage,
    maze_walks,
    shortest_path,
    summary,
    trivial_lower_bound,
)

CALM = [name for name in BUILTIN if not get_layout(name).has_push_tiles]
# Optima of the built-in maps as they are now (update these if a map changes). The empty rooms
# by hand: E hangs off the room (2 moves there and back) and an even-sided rectangle has a
# Hamiltonian cycle, so 36 + 2 and 100 + 2; that is also the trivial bound.
OPTIMUM = {
    "seed-room-a": 34,
    "seed-room-b": 36,
    "seed-office": 144,
    "seed-maze": 56,
    "empty-6x6": 38,
    "empty-10x10": 102,
}


def assert_coverage_walk(layout: Layout, walk: Walk) -> None:
    check_walk(layout, walk.tiles)
    assert covers(layout, walk.tiles)
    assert walk.tiles[0] == walk.tiles[-1] == layout.entrance
    assert walk.moves == len(walk.tiles) - 1


def brute_force_optimum(layout: Layout) -> int:
    """Minimum covering closed walk by BFS over (tile, visited set): exact for small rooms."""
    index = layout.index
    full = (1 << len(index)) - 1
    start = (layout.entrance, 1 << index[layout.entrance])
    dist = {start: 0}
    queue = deque([start])
    while queue:
        tile, seen = state = queue.popleft()
        if tile == layout.entrance and seen == full:
            return dist[state]
        for nxt in layout.neighbours(tile):
            new = (nxt, seen | 1 << index[nxt])
            if new not in dist:
                dist[new] = dist[state] + 1
                queue.append(new)
    raise AssertionError("no covering walk")


# -- rooms whose optimum is known by hand ---------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_corridor_walks_to_the_end_and_back(n: int) -> None:
    layout = parse("#E" + "." * (n - 1) + "#")
    walk = exact_coverage(layout)
    assert walk.moves == walk.lower_bound == 2 * (n - 1)
    assert walk.optimal and walk.method == "exact-milp"
    assert_coverage_walk(layout, walk)
    assert walk.tiles[n - 1] == (0, n)  # the far end, halfway


def test_vertical_corridor() -> None:
    layout = parse("#.#\n#.#\n#.#\n#E#")
    assert exact_coverage(layout).moves == 6


def test_single_tile_room_needs_no_moves() -> None:
    walk = exact_coverage(parse("#E#"))
    assert walk.moves == 0 and walk.tiles == ((0, 1),) and walk.optimal
    assert boustrophedon(parse("#E#")).moves == 0


def test_two_by_three_room_is_a_hamiltonian_cycle() -> None:
    layout = parse("E..\n...")
    walk = exact_coverage(layout)
    assert walk.moves == walk.lower_bound == 6
    assert_coverage_walk(layout, walk)
    assert sorted(walk.tiles[:-1]) == sorted(layout.free_tiles)  # each tile exactly once
    text = summary(walk, layout)
    assert "6 moves" in text and "proven optimal" in text
    assert sorted(int(cell) for cell in text.split("\n", 1)[1].split()) == list(range(6))
    assert summary(walk).count("\n") == 0  # a custom map's name is not looked up


def test_dead_ends_force_revisits() -> None:
    # A tree (E below the middle of a comb): every edge is walked twice, 2 * (6 - 1) = 10,
    # far above the trivial bound of 6.
    comb = parse("#.#.#\n#...#\n##E##")
    walk = exact_coverage(comb)
    assert walk.moves == 10 and trivial_lower_bound(comb) == 6
    assert_coverage_walk(comb, walk)
    # A ring of 8 with E hanging off it and a 2-tile dead end: 1 + 8 + 2 * 2 + 1 = 14 moves,
    # above the trivial bound of 12 for 11 tiles.
    ring = parse("#E###\n#...#\n#.#.#\n#...#\n###.#\n###.#\n#####")
    walk = exact_coverage(ring)
    assert walk.moves == walk.lower_bound == 14 and trivial_lower_bound(ring) == 12
    assert_coverage_walk(ring, walk)
    assert walk.tiles.count((3, 3)) == 2  # the tile at the dead end's mouth, twice


def test_exact_matches_brute_force_on_random_small_rooms() -> None:
    rng = random.Random(7)
    checked = 0
    while checked < 12:
        rows = ["".join(rng.choice("..#") for _ in range(4)) for _ in range(3)]
        col = rng.randrange(4)
        rows.append("#" * col + "E" + "#" * (3 - col))
        try:
            layout = parse("\n".join(rows))
        except ValueError:  # the entrance does not reach every tile
            continue
        if len(layout.free_tiles) < 3:
            continue
        walk = exact_coverage(layout)
        assert walk.moves == walk.lower_bound == brute_force_optimum(layout), str(layout)
        assert_coverage_walk(layout, walk)
        assert boustrophedon(layout).moves >= walk.moves
        checked += 1


# -- the built-in layouts ----------------------------------------------------------------------
@pytest.mark.parametrize("name", CALM)
def test_builtin_exact_and_boustrophedon(name: str) -> None:
    layout = get_layout(name)
    start = time.perf_counter()
    walk = exact_coverage(name, time_limit=30.0)
    assert time.perf_counter() - start < 30.0
    assert walk.optimal and walk.moves == walk.lower_bound == OPTIMUM[name]
    assert walk.lower_bound >= trivial_lower_bound(layout)
    assert walk.certificate["status"] == 0 and walk.certificate["mip_gap"] <= 1e-9
    assert walk.certificate["objective"] == pytest.approx(walk.moves, abs=1e-6)
    assert walk.certificate["free_tiles"] == len(layout.free_tiles)
    assert_coverage_walk(layout, walk)
    json.dumps(walk.to_dict())
    lawn = boustrophedon(layout)
    assert lawn.method == "boustrophedon" and not lawn.optimal
    assert lawn.lower_bound == trivial_lower_bound(layout)
    assert_coverage_walk(layout, lawn)
    assert lawn.moves >= walk.moves
    assert f"{walk.moves} moves" in summary(walk)


def test_push_tiles_are_refused_with_a_way_out() -> None:
    with pytest.raises(PlanningError, match="without_push_tiles"):
        exact_coverage("seed-room-wind")
    calm = get_layout("seed-room-wind").without_push_tiles()
    assert exact_coverage(calm).moves == 34
    wind = get_layout("seed-room-wind")  # the baseline treats push tiles as floor
    assert_coverage_walk(wind, boustrophedon(wind))


def test_tiny_time_limit_raises_instead_of_hanging() -> None:
    # 1 ms: no machine proves seed-office (0.5 s here) in it, nor even starts its MILP.
    start = time.perf_counter()
    with pytest.raises(PlanningError, match="time limit"):
        exact_coverage("seed-office", time_limit=1e-3)
    assert time.perf_counter() - start < 2.0
    with pytest.raises(PlanningError, match="time_limit"):
        exact_coverage("seed-room-a", time_limit=0)


def test_best_effort_out_of_time_returns_a_walk_with_its_gap() -> None:
    # The time-limit branch on every machine: in 1 ms no MILP round runs, so the bound stays
    # the trivial one (130 tiles), below seed-office's optimum of 144 and so below any walk.
    layout = get_layout("seed-office")
    walk = exact_coverage(layout, time_limit=1e-3, best_effort=True)
    assert_coverage_walk(layout, walk)
    assert not walk.optimal and walk.certificate["status"] == "time limit"
    assert walk.method in ("spanning-tree", "boustrophedon")
    assert walk.lower_bound == trivial_lower_bound(layout) == 130
    assert walk.moves >= OPTIMUM["seed-office"]
    assert walk.certificate["gap"] == pytest.approx(1 - walk.lower_bound / walk.moves)
    assert walk.certificate["gap"] > 0


def _unvalidated(rows: tuple[str, ...], entrance: tuple[int, int]) -> Layout:
    """A Layout that skips validation, to reach checks a parsed map never fails."""
    layout = object.__new__(Layout)
    for key, value in (("rows", rows), ("name", "broken"), ("entrance", entrance), ("exit", None)):
        object.__setattr__(layout, key, value)
    return layout


def test_unreachable_tiles_are_named() -> None:
    broken = _unvalidated(("E.#..",), (0, 0))
    with pytest.raises(PlanningError, match=r"2 free tile.*\(0, 3\), \(0, 4\)"):
        exact_coverage(broken)
    with pytest.raises(PlanningError, match="no path"):
        shortest_path(broken, (0, 0), (0, 4))


# -- shortest paths and mazes ------------------------------------------------------------------
def test_shortest_path() -> None:
    layout = get_layout("seed-room-a")
    path = shortest_path(layout, layout.entrance, (1, 1))
    check_walk(layout, path)
    assert path[0] == layout.entrance and path[-1] == (1, 1)
    assert len(path) - 1 == layout.distances_from(layout.entrance)[(1, 1)] == 8
    assert shortest_path(layout, (1, 1), (1, 1)) == [(1, 1)]
    with pytest.raises(PlanningError, match="not free"):
        shortest_path(layout, layout.entrance, (2, 2))  # a wall
    with pytest.raises(PlanningError, match="off the map"):
        shortest_path(layout, (40, 40), layout.entrance)
    with pytest.raises(PlanningError, match="'X'"):
        shortest_path("seed-room-b", (1, 1), (2, 4))


def test_maze_walks() -> None:
    maze = get_layout("seed-maze")
    result = maze_walks(maze)
    there, back = result["entry_to_exit"], result["exit_to_entry"]
    distance = maze.distances_from(maze.entrance)[maze.exit]
    assert distance == maze.distances_from(maze.exit)[maze.entrance] == 18
    assert there.moves == back.moves == distance
    assert result["entry_to_exit_moves"] == result["exit_to_entry_moves"] == 18
    assert result["mean_moves"] == 18.0
    assert there.tiles[0] == back.tiles[-1] == maze.entrance
    assert there.tiles[-1] == back.tiles[0] == maze.exit
    check_walk(maze, there.tiles)
    check_walk(maze, back.tiles)
    assert there.optimal and there.method == "shortest-path"
    with pytest.raises(PlanningError, match="no exit"):
        maze_walks("seed-room-a")


# -- checking walks ------------------------------------------------------------------------------
def test_check_walk_and_covers_reject_bad_walks() -> None:
    layout = parse("E..\n...")
    check_walk(layout, [(0, 0), (0, 1), (1, 1)])
    for bad, why in [
        ([], "empty"),
        ([(0, 0), (0, 2)], "not one move"),
        ([(0, 0), (1, 1)], "not one move"),
        ([(0, 0), (0, 0)], "not one move"),
        ([(0, 0), (-1, 0)], "not a free tile"),
    ]:
        with pytest.raises(PlanningError, match=why):
            check_walk(layout, bad)
    with pytest.raises(PlanningError, match="not a free tile"):
        check_walk("seed-room-a", [(7, 3), (7, 2)])
    assert covers(layout, [(0, 0), (0, 1), (0, 2), (1, 2), (1, 1), (1, 0)])
    assert not covers(layout, [(0, 0), (0, 1), (0, 2), (1, 2), (1, 1)])


def _huge_room(n: int = 150, seed: int = 0) -> Layout:
    """An n x n room with scattered no-entry tiles on even rows (every tile reachable)."""
    rng = random.Random(seed)
    rows = []
    for r in range(n):
        row = [
            "#"
            if r in (0, n - 1) or c in (0, n - 1)
            else ("X" if r % 2 == 0 and rng.random() < 0.05 else ".")
            for c in range(n)
        ]
        rows.append(row)
    rows[n - 1][1] = "E"
    return parse("\n".join("".join(row) for row in rows), "huge")


# What a call on _huge_room may take beyond its limit: the work between two looks at the clock
# (building the MILP's rows from half a million cut nonzeros: 0.2 s here) on a machine 3x
# slower, with room to spare.
HUGE_SLACK = 1.5


def test_the_time_limit_holds_on_a_huge_room() -> None:
    """150 x 150, half a million cut nonzeros: the clock is read while the cuts are built.

    Out of time (as on this machine) or proven optimal (as a fast enough machine might), the
    call keeps its limit."""
    room = _huge_room()
    start = time.perf_counter()
    try:
        walk = exact_coverage(room, time_limit=2)
    except PlanningError as err:
        assert "time limit of 2 s ran out while" in str(err)
    else:
        assert walk.optimal and walk.moves == walk.lower_bound
        assert_coverage_walk(room, walk)
    assert time.perf_counter() - start < 2 + HUGE_SLACK


def test_best_effort_returns_the_best_walk_with_its_gap_in_time() -> None:
    room = _huge_room(seed=1)
    start = time.perf_counter()
    # The spanning-tree walk is made before the clock is first read: a walk on any machine.
    walk = exact_coverage(room, time_limit=2, best_effort=True)
    assert time.perf_counter() - start < 2 + HUGE_SLACK
    assert_coverage_walk(room, walk)
    assert walk.lower_bound >= trivial_lower_bound(room)
    assert walk.optimal == (walk.moves == walk.lower_bound)
    if not walk.optimal:  # out of time: the best walk with its proven gap
        assert walk.certificate["status"] == "time limit"
        assert walk.certificate["gap"] == pytest.approx(1 - walk.lower_bound / walk.moves)


def test_best_effort_on_a_small_room_is_still_the_proven_optimum() -> None:
    walk = exact_coverage("seed-room-a", time_limit=30, best_effort=True)
    assert walk.optimal and walk.moves == OPTIMUM["seed-room-a"]


def test_boustrophedon_time_limit() -> None:
    with pytest.raises(PlanningError, match="no walk within the time limit"):
        boustrophedon(_huge_room(seed=2), time_limit=1e-4)
    with pytest.raises(PlanningError, match="time_limit"):
        boustrophedon("seed-room-a", time_limit=-1)


@pytest.mark.parametrize("name", CALM)
def test_the_spanning_tree_fallback_covers_in_twice_n_minus_one_moves(name: str) -> None:
    from robolab.planning import _graph, _tree_walk

    layout = get_layout(name)
    tiles = _tree_walk(layout, _graph(layout))
    check_walk(layout, tiles)
    assert covers(layout, tiles) and tiles[0] == tiles[-1] == layout.entrance
    assert len(tiles) - 1 == 2 * (len(layout.free_tiles) - 1)
