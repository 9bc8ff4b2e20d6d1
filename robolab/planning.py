"""Coverage and maze walks on room layouts, with proofs of optimality.

The textbook exercise: a robot enters a room through its entrance tile ``E``, must pass over
every free tile at least once and leave by the entrance again. :func:`exact_coverage` finds
the exact minimum number of moves; :func:`boustrophedon` is the lawn-mower baseline;
:func:`maze_walks` gives the shortest walks between the entrance and the exit ``O`` of a maze.

A covering closed walk is a *graphical travelling-salesman tour* of the grid graph (free tiles,
4-neighbour moves). :func:`exact_coverage` solves it as an integer programme on the sparse grid
graph itself, not on a metric closure:

* ``x_e`` in {0, 1, 2} for every edge between adjacent free tiles: how often the walk crosses it
  (either direction). Some optimal walk crosses no edge more than twice: removing two crossings
  of an edge crossed three or more times keeps every degree even and the walk connected.
* ``sum(x_e, e at v) = 2 y_v`` with integer ``y_v >= 1`` for every free tile ``v``: every tile
  has even degree (so the multigraph is Eulerian) and is entered at least once.
* ``sum(x_e, e leaving S) >= 2`` for tile sets ``S`` without the entrance (connectivity). These
  cut constraints are added lazily: after each solve the connected components of the support
  graph ``{e: x_e > 0}`` are found and each component without the entrance gets its cut.

Every covering closed walk (after the shortcut above) satisfies every constraint, so each
programme in the loop is a *relaxation* and its optimal value (or HiGHS's dual bound) is a lower
bound on the minimum. The loop stops at a connected solution, which is an Eulerian multigraph
spanning every tile: its Eulerian circuit from the entrance (Hierholzer) is a covering closed
walk whose length meets the bound, hence optimal.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_array

from robolab.layouts import BLOCKED, BUILTIN, MOVES, Layout, Tile, get_layout

__all__ = [
    "PlanningError",
    "Walk",
    "boustrophedon",
    "check_walk",
    "covers",
    "exact_coverage",
    "maze_walks",
    "shortest_path",
    "summary",
    "trivial_lower_bound",
]

LayoutSpec = Layout | str | Path  # anything get_layout accepts


class PlanningError(ValueError):
    """A walk that cannot be planned or checked; the message says what is wrong and what to do."""


@dataclass(frozen=True)
class Walk:
    """A walk over a layout's free tiles.

    ``tiles`` lists every tile stood on, one move apart; coverage walks start and end at the
    entrance. ``lower_bound`` is a proven lower bound on the minimum number of moves of any walk
    doing the same job; it equals ``moves`` exactly when ``optimal`` is True.
    """

    layout: str
    tiles: tuple[Tile, ...]
    moves: int
    method: str  # "exact-milp", "boustrophedon" or "shortest-path"
    optimal: bool
    lower_bound: int
    seconds: float
    certificate: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (tiles as ``[row, col]`` lists)."""
        out = asdict(self)
        out["tiles"] = [list(t) for t in self.tiles]
        return out


def _layout(spec: LayoutSpec) -> Layout:
    return spec if isinstance(spec, Layout) else get_layout(spec)


def _refuse_push_tiles(layout: Layout, what: str) -> None:
    if layout.has_push_tiles:
        raise PlanningError(
            f"layout {layout.name!r} has push tiles, which move the robot by themselves, so "
            f"{what} does not apply; plan on layout.without_push_tiles() instead "
            "(the same room with push tiles as plain floor)"
        )


def _check_reachable(layout: Layout) -> None:
    dist = layout.distances_from(layout.entrance)
    missing = [t for t in layout.free_tiles if t not in dist]
    if missing:
        listed = ", ".join(map(str, missing[:8])) + (" ..." if len(missing) > 8 else "")
        raise PlanningError(
            f"layout {layout.name!r}: {len(missing)} free tile(s) (row, col from 0) cannot be "
            f"reached from the entrance {layout.entrance}: {listed}; no walk can cover them - "
            "open a way to them or make them walls"
        )


def trivial_lower_bound(layout: LayoutSpec) -> int:
    """A lower bound on the moves of any covering closed walk from the entrance.

    With ``n`` free tiles and ``n > 1`` the walk stands on ``n`` distinct tiles and returns, so
    it makes at least ``n`` moves; the grid graph is bipartite (colour tiles by ``row + col``),
    so every closed walk has even length: the bound is ``n`` rounded up to even (0 if n == 1).
    """
    n = len(_layout(layout).free_tiles)
    return 0 if n <= 1 else n + n % 2


# -- exact coverage ------------------------------------------------------------------------
def _edges(layout: Layout) -> list[tuple[int, int]]:
    """Edges (i, j) between adjacent free tiles (indices into free_tiles), each once."""
    index = layout.index
    edges = []
    for (r, c), i in index.items():
        for nxt in ((r, c + 1), (r + 1, c)):
            if nxt in index:
                edges.append((i, index[nxt]))
    return edges


def _cut(edges: list[tuple[int, int]], inside: set[int]) -> list[int]:
    return [k for k, (i, j) in enumerate(edges) if (i in inside) != (j in inside)]


def _components(n: int, edges: list[tuple[int, int]], x: np.ndarray) -> list[set[int]]:
    adj: list[list[int]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(edges):
        if x[k] > 0:
            adj[i].append(j)
            adj[j].append(i)
    seen = [False] * n
    comps = []
    for s in range(n):
        if not seen[s]:
            seen[s], comp, stack = True, {s}, [s]
            while stack:
                for w in adj[stack.pop()]:
                    if not seen[w]:
                        seen[w] = True
                        comp.add(w)
                        stack.append(w)
            comps.append(comp)
    return comps


def _initial_cuts(layout: Layout, edges: list[tuple[int, int]]) -> list[list[int]]:
    """Cuts around every pair of adjacent tiles and every 2 x 2 block of free tiles.

    They forbid the cheapest subtours (an edge walked there and back, a 4-cycle) up front and
    are valid for every covering walk because each such set misses some other free tile.
    """
    n, index = len(layout.free_tiles), layout.index
    sets = [{i, j} for i, j in edges]
    for r, c in layout.free_tiles:
        block = [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)]
        if all(t in index for t in block):
            sets.append({index[t] for t in block})
    return [_cut(edges, s) for s in sets if len(s) < n]


def _eulerian_circuit(layout: Layout, edges: list[tuple[int, int]], x: np.ndarray) -> list[Tile]:
    """Hierholzer's algorithm from the entrance over the multigraph with x_e copies of edge e."""
    tiles = layout.free_tiles
    adj: list[list[tuple[int, int]]] = [[] for _ in tiles]  # (neighbour, copy id)
    copy = 0
    for k, (i, j) in enumerate(edges):
        for _ in range(int(round(x[k]))):
            adj[i].append((j, copy))
            adj[j].append((i, copy))
            copy += 1
    used, ptr = [False] * copy, [0] * len(tiles)
    stack, circuit = [layout.index[layout.entrance]], []
    while stack:
        v = stack[-1]
        while ptr[v] < len(adj[v]) and used[adj[v][ptr[v]][1]]:
            ptr[v] += 1
        if ptr[v] < len(adj[v]):
            w, cid = adj[v][ptr[v]]
            used[cid] = True
            stack.append(w)
        else:
            circuit.append(stack.pop())
    return [tiles[i] for i in reversed(circuit)]


def _even_ceil(bound: float) -> int:
    """The least even integer >= bound (less a float tolerance): closed grid walks are even."""
    k = math.ceil(bound - 1e-6)
    return k + k % 2


def exact_coverage(layout: LayoutSpec, time_limit: float = 60.0) -> Walk:
    """The minimum covering closed walk from the entrance, with a proof of optimality.

    Returns a :class:`Walk` (``method="exact-milp"``, ``optimal=True``, ``lower_bound ==
    moves``) starting and ending at the entrance and standing on every free tile. Its
    certificate records the final MILP status, objective, HiGHS dual bound and gap, the cut
    rounds and the trivial bound. Optimal because the final integer programme, a relaxation of
    the coverage problem (see the module docstring), is solved to a zero gap and its solution is
    itself a covering walk. A room whose only free tile is ``E`` needs 0 moves.

    Raises :class:`PlanningError` for push tiles, unreachable tiles, or when ``time_limit``
    seconds (for the whole solve) run out.
    """
    start = time.perf_counter()
    lay = _layout(layout)
    if not time_limit > 0:
        raise PlanningError(f"time_limit must be a positive number of seconds, not {time_limit!r}")
    _refuse_push_tiles(lay, "exact coverage")
    _check_reachable(lay)
    n, lower = len(lay.free_tiles), trivial_lower_bound(lay)
    base: dict[str, Any] = {
        "free_tiles": n,
        "trivial_lower_bound": lower,
        "scipy": scipy.__version__,
    }
    if n == 1:
        cert = {**base, "status": 0, "objective": 0, "dual_bound": 0.0, "mip_gap": 0.0}
        cert.update(cut_rounds=0, cuts=0, edges=0, proof="only the entrance is free: 0 moves")
        seconds = time.perf_counter() - start
        return Walk(lay.name, (lay.entrance,), 0, "exact-milp", True, 0, seconds, cert)

    edges = _edges(lay)
    m = len(edges)
    # Degree rows: sum of x_e at v - 2 y_v = 0 (variables: x for the edges, then y).
    ends = np.array(edges).ravel()  # edge k joins tiles ends[2k] and ends[2k + 1]
    rows = np.r_[ends, np.arange(n)]
    cols = np.r_[np.repeat(np.arange(m), 2), m + np.arange(n)]
    vals = np.r_[np.ones(2 * m), np.full(n, -2.0)]
    a_deg = coo_array((vals, (rows, cols)), shape=(n, m + n)).tocsr()
    degree = [len(lay.neighbours(t)) for t in lay.free_tiles]
    c = np.r_[np.ones(m), np.zeros(n)]
    bounds = Bounds(np.r_[np.zeros(m), np.ones(n)], np.r_[np.full(m, 2.0), degree])
    integrality = np.ones(m + n)

    cuts = _initial_cuts(lay, edges)
    n_initial, rounds, nodes, best_bound = len(cuts), 0, 0, float(lower)
    deadline = start + time_limit
    entrance = lay.index[lay.entrance]
    while True:
        remaining = deadline - time.perf_counter()
        res = None
        if remaining > 0:
            cut_rows = [r for r, cut in enumerate(cuts) for _ in cut]
            cut_cols = [k for cut in cuts for k in cut]
            shape = (len(cuts), m + n)
            a_cut = coo_array((np.ones(len(cut_cols)), (cut_rows, cut_cols)), shape=shape).tocsr()
            constraints = [LinearConstraint(a_deg, 0, 0), LinearConstraint(a_cut, 2, np.inf)]
            options = {"time_limit": remaining, "mip_rel_gap": 0.0}
            res = milp(
                c, integrality=integrality, bounds=bounds, constraints=constraints, options=options
            )
            rounds += 1
            nodes += int(getattr(res, "mip_node_count", 0) or 0)
            dual = getattr(res, "mip_dual_bound", None)
            if res.status == 0 and dual is None:
                dual = res.fun
            if res.status in (0, 1) and dual is not None and np.isfinite(dual):
                best_bound = max(best_bound, float(dual))  # a bound on a relaxation: valid
        if res is None or res.status == 1:
            raise PlanningError(
                f"layout {lay.name!r}: the time limit of {time_limit:g} s ran out after "
                f"{rounds} MILP round(s) ({n} free tiles, {len(cuts)} cuts; best proven lower "
                f"bound {_even_ceil(best_bound)} moves); raise time_limit, or use "
                "boustrophedon() for a quick walk without a proof"
            )
        if res.status != 0 or res.x is None:
            raise PlanningError(
                f"layout {lay.name!r}: the MILP solver failed ({res.message}); this should not "
                "happen for a valid layout - please report it with the map"
            )
        x = np.round(res.x[:m]).astype(int)
        outside = [s for s in _components(n, edges, x) if entrance not in s]
        if not outside:
            break
        cuts.extend(_cut(edges, s) for s in outside)

    tiles = _eulerian_circuit(lay, edges, x)
    moves = len(tiles) - 1
    bound = max(lower, _even_ceil(best_bound))
    if moves != int(x.sum()) or tiles[-1] != lay.entrance or bound > moves:
        raise PlanningError(f"layout {lay.name!r}: inconsistent solution; please report it")
    cert = {
        **base,
        "solver": "scipy.optimize.milp (HiGHS)",
        "status": int(res.status),
        "message": str(res.message),
        "objective": float(res.fun),
        "dual_bound": best_bound,
        "mip_gap": float(getattr(res, "mip_gap", 0.0) or 0.0),
        "cut_rounds": rounds,
        "cuts": len(cuts),
        "initial_cuts": n_initial,
        "edges": m,
        "milp_nodes": nodes,
        "doubled_tree_upper_bound": 2 * (n - 1),
        "proof": "the final MILP (a relaxation: every covering walk satisfies its degree and "
        "cut constraints) is solved with zero gap and its connected solution is a covering walk",
    }
    seconds = time.perf_counter() - start
    return Walk(lay.name, tuple(tiles), moves, "exact-milp", bound == moves, bound, seconds, cert)


# -- shortest paths and the lawn-mower plan --------------------------------------------------
def shortest_path(layout: LayoutSpec, start: Tile, goal: Tile) -> list[Tile]:
    """A shortest list of tiles from ``start`` to ``goal`` (both included), by breadth-first
    search over free tiles; push tiles count as floor.

    Shortest because BFS reaches tiles in order of distance. Ties are broken deterministically:
    neighbours are expanded in the order up, down, left, right. Raises :class:`PlanningError`
    if either end is not a free tile or ``goal`` cannot be reached.
    """
    lay = _layout(layout)
    start, goal = tuple(start), tuple(goal)  # type: ignore[assignment]
    for what, tile in (("start", start), ("goal", goal)):
        if not lay.is_free(tile):
            kind = f"a {lay.char(tile)!r} tile" if _on_map(lay, tile) else "off the map"
            raise PlanningError(
                f"layout {lay.name!r}: the {what} {tile} (row, col from 0) is {kind}, not free; "
                f"pick a free tile (not one of {' '.join(sorted(BLOCKED))})"
            )
    parent: dict[Tile, Tile | None] = {start: None}
    queue = deque([start])
    while queue and goal not in parent:
        tile = queue.popleft()
        for nxt in lay.neighbours(tile):
            if nxt not in parent:
                parent[nxt] = tile
                queue.append(nxt)
    if goal not in parent:
        raise PlanningError(
            f"layout {lay.name!r}: no path from {start} to {goal}; they are in separate parts "
            "of the room"
        )
    path = [goal]
    while (prev := parent[path[-1]]) is not None:
        path.append(prev)
    return path[::-1]


def _on_map(lay: Layout, tile: Tile) -> bool:
    return 0 <= tile[0] < lay.height and 0 <= tile[1] < lay.width


def boustrophedon(layout: LayoutSpec) -> Walk:
    """The lawn-mower covering walk: a baseline, not optimal in general.

    Targets are the free tiles row by row from the top, left to right on even map rows and
    right to left on odd ones; tiles already stood on are skipped, consecutive targets are
    joined by :func:`shortest_path`, and the walk returns to the entrance at the end. Push
    tiles are treated as plain floor (the plan ignores their pushes). Returns a :class:`Walk`
    with ``method="boustrophedon"``, ``optimal=False`` and the trivial lower bound.
    """
    start = time.perf_counter()
    lay = _layout(layout)
    _check_reachable(lay)
    order = sorted(lay.free_tiles, key=lambda t: (t[0], t[1] if t[0] % 2 == 0 else -t[1]))
    tiles, seen = [lay.entrance], {lay.entrance}
    for target in order:
        if target not in seen:
            leg = shortest_path(lay, tiles[-1], target)[1:]
            tiles.extend(leg)
            seen.update(leg)
    tiles.extend(shortest_path(lay, tiles[-1], lay.entrance)[1:])
    lower = trivial_lower_bound(lay)
    cert = {
        "free_tiles": len(lay.free_tiles),
        "trivial_lower_bound": lower,
        "push_tiles": "treated as floor" if lay.has_push_tiles else "none",
    }
    walk, seconds = tuple(tiles), time.perf_counter() - start
    return Walk(lay.name, walk, len(walk) - 1, "boustrophedon", False, lower, seconds, cert)


def maze_walks(layout: LayoutSpec) -> dict[str, Any]:
    """The shortest entrance-to-exit and exit-to-entrance walks of a maze, and their mean.

    Returns ``{"layout", "entry_to_exit": Walk, "exit_to_entry": Walk, "entry_to_exit_moves",
    "exit_to_entry_moves", "mean_moves"}``; both walks are optimal (breadth-first search) and,
    moves being reversible, equally long. Raises :class:`PlanningError` if the layout has no
    exit ``O`` or has push tiles.
    """
    lay = _layout(layout)
    if lay.exit is None:
        raise PlanningError(
            f"layout {lay.name!r} has no exit; mark the goal tile with 'O' (e.g. seed-maze)"
        )
    _refuse_push_tiles(lay, "the maze walk")
    walks = []
    for a, b in ((lay.entrance, lay.exit), (lay.exit, lay.entrance)):
        t0 = time.perf_counter()
        path = tuple(shortest_path(lay, a, b))
        moves, seconds = len(path) - 1, time.perf_counter() - t0
        cert = {"solver": "breadth-first search", "from": list(a), "to": list(b)}
        walks.append(Walk(lay.name, path, moves, "shortest-path", True, moves, seconds, cert))
    there, back = walks
    return {
        "layout": lay.name,
        "entry_to_exit": there,
        "exit_to_entry": back,
        "entry_to_exit_moves": there.moves,
        "exit_to_entry_moves": back.moves,
        "mean_moves": (there.moves + back.moves) / 2,
    }


# -- checking and showing walks -----------------------------------------------------------
def check_walk(layout: LayoutSpec, tiles: list[Tile] | tuple[Tile, ...]) -> None:
    """Return None if ``tiles`` is a legal walk: free tiles, each one move from the last.

    Raises :class:`PlanningError` naming the first bad tile or step.
    """
    lay = _layout(layout)
    if len(tiles) == 0:
        raise PlanningError("the walk is empty; a walk lists at least its starting tile")
    for k, tile in enumerate(tiles):
        if not lay.is_free(tuple(tile)):
            raise PlanningError(f"step {k}: tile {tuple(tile)} is not a free tile of {lay.name!r}")
    for k in range(1, len(tiles)):
        (r0, c0), (r1, c1) = tiles[k - 1], tiles[k]
        if (r1 - r0, c1 - c0) not in MOVES:
            raise PlanningError(
                f"step {k}: {tuple(tiles[k - 1])} -> {tuple(tiles[k])} is not one move up, "
                "down, left or right"
            )


def covers(layout: LayoutSpec, tiles: list[Tile] | tuple[Tile, ...]) -> bool:
    """Whether every free tile of the layout appears in ``tiles``."""
    return set(_layout(layout).free_tiles) <= {tuple(t) for t in tiles}


def summary(walk: Walk, layout: LayoutSpec | None = None) -> str:
    """A one-paragraph description of ``walk`` and, when the layout is known (given, or
    ``walk.layout`` is a built-in name), its map with each tile's first-visit step."""
    proof = (
        f"proven optimal (lower bound {walk.lower_bound})"
        if walk.optimal
        else f"not proven optimal (lower bound {walk.lower_bound})"
    )
    text = (
        f"{walk.layout}: {walk.method} walk of {walk.moves} moves over "
        f"{len(set(walk.tiles))} distinct tiles from {walk.tiles[0]} to {walk.tiles[-1]}; "
        f"{proof}; {walk.seconds:.3f} s."
    )
    if layout is None and walk.layout not in BUILTIN:
        return text
    lay = _layout(layout if layout is not None else walk.layout)
    first: dict[Tile, int] = {}
    for k, tile in enumerate(walk.tiles):
        first.setdefault(tile, k)
    width = len(str(len(walk.tiles)))
    lines = []
    for r, row in enumerate(lay.rows):
        cells = [str(first[(r, c)]) if (r, c) in first else ch for c, ch in enumerate(row)]
        lines.append(" ".join(cell.rjust(width) for cell in cells))
    return text + "\n" + "\n".join(lines)
