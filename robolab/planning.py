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

import functools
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

from robolab.checks import check_number
from robolab.layouts import BLOCKED, BUILTIN, MOVES, Layout, Tile, get_layout

__all__ = [
    "MAX_TEAM",
    "PlanningError",
    "TeamPlan",
    "Walk",
    "boustrophedon",
    "check_walk",
    "covers",
    "exact_coverage",
    "maze_walks",
    "shortest_path",
    "summary",
    "team_coverage",
    "trivial_lower_bound",
]

LayoutSpec = Layout | str | Path  # anything get_layout accepts


# Below this many seconds per constraint nonzero left on the clock no MILP round is started.
MILP_SECONDS_PER_NONZERO = 5e-6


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
    method: str  # "exact-milp", "boustrophedon", "spanning-tree" (a time-limit fallback), "shortest-path"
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


class _Deadline:
    """A wall-clock deadline that every long step of a planner checks."""

    def __init__(self, seconds: float, what: str) -> None:
        self.start = time.perf_counter()
        self.end = self.start + seconds
        self.seconds, self.what = seconds, what

    def remaining(self) -> float:
        return self.end - time.perf_counter()

    def check(self, stage: str) -> None:
        if time.perf_counter() > self.end:
            raise _OutOfTime(stage)


def _seconds(time_limit: Any) -> float:
    """A time limit as positive finite seconds, else a PlanningError saying so."""
    try:
        return float(check_number("time_limit", time_limit, 0, low_open=True))
    except ValueError as err:
        raise PlanningError(f"{err} (seconds)") from None


class _OutOfTime(Exception):
    """Raised inside a planner when its deadline passes; turned into a PlanningError."""


@dataclass(frozen=True)
class _Graph:
    """The grid graph of a layout's free tiles, as integer indices into ``free_tiles``.

    ``edges[k] = (i, j)`` joins adjacent free tiles (each edge once, in the order of the tile
    ``i`` in reading order, its right edge before its lower one); ``nbrs[i]`` lists the
    neighbours of ``i`` in the order up, down, left, right (as :meth:`Layout.neighbours`);
    ``inc[i]`` the edges at ``i``. Built with NumPy: a 150 x 150 room in milliseconds.
    """

    n: int
    edges: list[tuple[int, int]]
    nbrs: list[list[int]]
    inc: list[list[int]]


@functools.lru_cache(maxsize=8)
def _graph(layout: Layout) -> _Graph:
    grid = np.array([list(row) for row in layout.rows])
    free = ~np.isin(grid, sorted(BLOCKED))
    idx = np.full(free.shape, -1, dtype=np.int64)
    idx[free] = np.arange(int(free.sum()))
    n = int(free.sum())
    right = free[:, :-1] & free[:, 1:]
    down = free[:-1, :] & free[1:, :]
    pairs = np.concatenate(
        [
            np.stack([idx[:, :-1][right], idx[:, 1:][right]], axis=1),
            np.stack([idx[:-1, :][down], idx[1:, :][down]], axis=1),
        ]
    )
    keys = np.concatenate([2 * pairs[: int(right.sum()), 0], 2 * pairs[int(right.sum()) :, 0] + 1])
    pairs = pairs[np.argsort(keys, kind="stable")]
    edges = [(i, j) for i, j in pairs.tolist()]
    inc: list[list[int]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(edges):
        inc[i].append(k)
        inc[j].append(k)
    nbrs: list[list[int]] = [[] for _ in range(n)]
    padded = np.pad(idx, 1, constant_values=-1)
    h, w = free.shape
    for dr, dc in MOVES:
        shifted = padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        ok = free & (shifted >= 0)
        for i, j in zip(idx[ok].tolist(), shifted[ok].tolist(), strict=True):
            nbrs[i].append(j)
    return _Graph(n, edges, nbrs, inc)


def _bfs_parents(
    graph: _Graph, start: int, goal: int | None = None, deadline: _Deadline | None = None
) -> list[int]:
    """Breadth-first parents from ``start`` (-1: unreached; ``start`` is its own parent),
    stopping early once ``goal`` is reached."""
    parent = [-1] * graph.n
    parent[start] = start
    queue, nbrs = deque([start]), graph.nbrs
    popped = 0
    while queue:
        popped += 1
        if deadline is not None and popped % 4096 == 0:
            deadline.check("making the boustrophedon walk")
        v = queue.popleft()
        for w in nbrs[v]:
            if parent[w] < 0:
                parent[w] = v
                if w == goal:
                    return parent
                queue.append(w)
    return parent


def _distances(graph: _Graph, start: int) -> list[int]:
    """Moves from ``start`` to every tile (-1: unreached), breadth-first over the graph."""
    dist = [-1] * graph.n
    dist[start] = 0
    queue, nbrs = deque([start]), graph.nbrs
    while queue:
        v = queue.popleft()
        for w in nbrs[v]:
            if dist[w] < 0:
                dist[w] = dist[v] + 1
                queue.append(w)
    return dist


@functools.lru_cache(maxsize=8)
def _unreachable(layout: Layout) -> tuple[Tile, ...]:
    """The free tiles that cannot be reached from the entrance (each planner asks once)."""
    parent = _bfs_parents(_graph(layout), layout.index[layout.entrance])
    return tuple(t for t, p in zip(layout.free_tiles, parent, strict=True) if p < 0)


def _check_reachable(layout: Layout) -> None:
    missing = _unreachable(layout)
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
    return _graph(layout).edges


def _cut(graph: _Graph, inside: set[int]) -> list[int]:
    """The edges with exactly one end in ``inside``, from the incidence lists: O(|inside|)."""
    edges, inc = graph.edges, graph.inc
    out = []
    for v in inside:
        for k in inc[v]:
            i, j = edges[k]
            if (j if i == v else i) not in inside:
                out.append(k)
    return sorted(out)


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


def _initial_cuts(layout: Layout, graph: _Graph, deadline: _Deadline) -> list[list[int]]:
    """Cuts around every pair of adjacent tiles and every 2 x 2 block of free tiles.

    They forbid the cheapest subtours (an edge walked there and back, a 4-cycle) up front and
    are valid for every covering walk because each such set misses some other free tile.
    """
    n, index = graph.n, layout.index
    sets = [{i, j} for i, j in graph.edges]
    for r, c in layout.free_tiles:
        block = [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)]
        if all(t in index for t in block):
            sets.append({index[t] for t in block})
    cuts = []
    for k, s in enumerate(sets):
        if k % 2048 == 0:
            deadline.check("building the initial cuts")
        if len(s) < n:
            cuts.append(_cut(graph, s))
    return cuts


def _first_round_nonzeros(lay: Layout, graph: _Graph) -> int:
    """The nonzeros of the first MILP round (degree rows and :func:`_initial_cuts`), counted
    from the degrees without building it: a pair's cut has deg(i) + deg(j) - 2 edges, a 2 x 2
    block's the sum of its degrees less 8."""
    deg = [len(nb) for nb in graph.nbrs]
    count = 2 * len(graph.edges) + graph.n
    count += sum(deg[i] + deg[j] - 2 for i, j in graph.edges)
    index = lay.index
    for r, c in lay.free_tiles:
        block = [index.get(t) for t in ((r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1))]
        if None not in block:
            count += sum(deg[i] for i in block) - 8  # type: ignore[index]
    return count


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


def exact_coverage(
    layout: LayoutSpec, time_limit: float = 60.0, *, best_effort: bool = False
) -> Walk:
    """The minimum covering closed walk from the entrance, with a proof of optimality.

    Returns a :class:`Walk` (``method="exact-milp"``, ``optimal=True``, ``lower_bound ==
    moves``) starting and ending at the entrance and standing on every free tile. Its
    certificate records the final MILP status, objective, HiGHS dual bound and gap, the cut
    rounds and the trivial bound. Optimal because the final integer programme, a relaxation of
    the coverage problem (see the module docstring), is solved to a zero gap and its solution is
    itself a covering walk. A room whose only free tile is ``E`` needs 0 moves.

    ``time_limit`` (seconds) bounds the whole call: building the graph and the initial cuts,
    every MILP round (each gets the time that is left; one that HiGHS could not even presolve
    in it is not started, nor its cuts built), and the fallback walk. When it runs
    out, the default raises :class:`PlanningError` naming the best proven lower bound;
    ``best_effort=True`` instead returns the best covering walk found (the shortest of the
    doubled spanning tree, the boustrophedon walk if it could be made in half the time, and a
    connected MILP incumbent) with ``optimal=False``, the proven
    ``lower_bound`` and the relative gap in ``certificate["gap"]``, or raises a PlanningError
    "no walk within the time limit" when not even that walk could be made in time.

    Raises :class:`PlanningError` for push tiles and unreachable tiles too.
    """
    deadline = _Deadline(_seconds(time_limit), "exact coverage")
    lay = _layout(layout)
    _refuse_push_tiles(lay, "exact coverage")
    state: dict[str, Any] = {"rounds": 0, "cuts": 0, "bound": 0.0, "fallback": None}
    try:
        return _exact(lay, deadline, best_effort, state)
    except _OutOfTime as stage:
        return _out_of_time(lay, deadline, best_effort, state, str(stage))


def _exact(lay: Layout, deadline: _Deadline, best_effort: bool, state: dict[str, Any]) -> Walk:
    start = deadline.start
    graph = _graph(lay)
    _check_reachable(lay)
    n, lower = graph.n, trivial_lower_bound(lay)
    state["bound"] = float(lower)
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
    # HiGHS cannot stop inside presolve: a first round that could not be presolved in the time
    # left is not prepared (its cuts take seconds on a large room).
    hopeless = deadline.remaining() <= MILP_SECONDS_PER_NONZERO * _first_round_nonzeros(lay, graph)
    if best_effort:
        # Walks to fall back on, made first: the doubled spanning tree (linear time, always in
        # time), then boustrophedon if it fits in half the time left; the MILP gets the rest.
        state["fallback"], state["fallback_method"] = _tree_walk(lay, graph), "spanning-tree"
        half = _Deadline(max(deadline.remaining(), 0.0) / 2, "boustrophedon")
        try:
            sweep = _boustrophedon(lay, half)
            if sweep.moves < len(state["fallback"]) - 1:
                state["fallback"], state["fallback_method"] = list(sweep.tiles), "boustrophedon"
        except _OutOfTime:
            pass
    if hopeless:
        raise _OutOfTime("starting MILP round 1")
    deadline.check("building the graph")

    edges = graph.edges
    m = len(edges)
    # Degree rows: sum of x_e at v - 2 y_v = 0 (variables: x for the edges, then y).
    ends = np.array(edges).ravel()  # edge k joins tiles ends[2k] and ends[2k + 1]
    rows = np.r_[ends, np.arange(n)]
    cols = np.r_[np.repeat(np.arange(m), 2), m + np.arange(n)]
    vals = np.r_[np.ones(2 * m), np.full(n, -2.0)]
    a_deg = coo_array((vals, (rows, cols)), shape=(n, m + n)).tocsr()
    degree = [len(nb) for nb in graph.nbrs]
    c = np.r_[np.ones(m), np.zeros(n)]
    bounds = Bounds(np.r_[np.zeros(m), np.ones(n)], np.r_[np.full(m, 2.0), degree])
    integrality = np.ones(m + n)

    cuts = _initial_cuts(lay, graph, deadline)
    n_initial, nodes = len(cuts), 0
    entrance = lay.index[lay.entrance]
    while True:
        state["cuts"] = len(cuts)
        deadline.check("building the MILP")
        cut_rows = [r for r, cut in enumerate(cuts) for _ in cut]
        cut_cols = [k for cut in cuts for k in cut]
        shape = (len(cuts), m + n)
        a_cut = coo_array((np.ones(len(cut_cols)), (cut_rows, cut_cols)), shape=shape).tocsr()
        constraints = [LinearConstraint(a_deg, 0, 0), LinearConstraint(a_cut, 2, np.inf)]
        remaining = deadline.remaining()
        # HiGHS cannot stop inside presolve: a round that cannot finish in the time left is
        # not started (measured: ~5 us per nonzero to presolve on the 2-core machine here).
        if remaining <= MILP_SECONDS_PER_NONZERO * (a_deg.nnz + a_cut.nnz):
            raise _OutOfTime(f"starting MILP round {state['rounds'] + 1}")
        options = {"time_limit": remaining, "mip_rel_gap": 0.0}
        res = milp(
            c, integrality=integrality, bounds=bounds, constraints=constraints, options=options
        )
        state["rounds"] += 1
        nodes += int(getattr(res, "mip_node_count", 0) or 0)
        dual = getattr(res, "mip_dual_bound", None)
        if res.status == 0 and dual is None:
            dual = res.fun
        if res.status in (0, 1) and dual is not None and np.isfinite(dual):
            state["bound"] = max(state["bound"], float(dual))  # a bound on a relaxation: valid
        if res.status == 1:
            if res.x is not None:  # HiGHS's incumbent: a walk if it happens to be connected
                x = np.round(res.x[:m]).astype(int)
                if not [s for s in _components(n, edges, x) if entrance not in s]:
                    state["incumbent"] = _eulerian_circuit(lay, edges, x)
            raise _OutOfTime(f"solving MILP round {state['rounds']}")
        if res.status != 0 or res.x is None:
            raise PlanningError(
                f"layout {lay.name!r}: the MILP solver failed ({res.message}); this should not "
                "happen for a valid layout - please report it with the map"
            )
        x = np.round(res.x[:m]).astype(int)
        outside = [s for s in _components(n, edges, x) if entrance not in s]
        if not outside:
            break
        cuts.extend(_cut(graph, s) for s in outside)

    tiles = _eulerian_circuit(lay, edges, x)
    moves = len(tiles) - 1
    best_bound = state["bound"]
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
        "cut_rounds": state["rounds"],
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


def _tree_walk(lay: Layout, graph: _Graph) -> list[Tile]:
    """A covering closed walk of 2 (n - 1) moves: depth-first around a spanning tree."""
    start = lay.index[lay.entrance]
    seen, walk, stack = [False] * graph.n, [start], [(start, iter(graph.nbrs[start]))]
    seen[start] = True
    while stack:
        v, it = stack[-1]
        for w in it:
            if not seen[w]:
                seen[w] = True
                walk.append(w)
                stack.append((w, iter(graph.nbrs[w])))
                break
        else:
            stack.pop()
            if stack:
                walk.append(stack[-1][0])  # back up the tree edge
    return [lay.free_tiles[i] for i in walk]


def _out_of_time(
    lay: Layout, deadline: _Deadline, best_effort: bool, state: dict[str, Any], stage: str
) -> Walk:
    """What exact_coverage gives when its deadline passed during ``stage``."""
    bound = max(trivial_lower_bound(lay), _even_ceil(state["bound"]))
    limit = f"{deadline.seconds:g} s"
    walks = [w for w in (state.get("incumbent"), state["fallback"]) if w is not None]
    walks = [list(w.tiles) if isinstance(w, Walk) else list(w) for w in walks]
    if not best_effort or not walks:
        what = "no walk within the time limit: " if best_effort else ""
        raise PlanningError(
            f"layout {lay.name!r}: {what}the time limit of {limit} ran out while {stage} "
            f"({state['rounds']} MILP round(s), {len(lay.free_tiles)} free tiles, "
            f"{state['cuts']} cuts; best proven lower bound {bound} moves); raise time_limit, "
            "or use boustrophedon() for a quick walk without a proof"
        ) from None
    tiles = min(walks, key=len)
    moves = len(tiles) - 1
    incumbent = state.get("incumbent")
    if incumbent is not None and len(incumbent) == len(tiles):
        source = "MILP incumbent"
    else:
        source = state["fallback_method"]
    cert = {
        "free_tiles": len(lay.free_tiles),
        "trivial_lower_bound": trivial_lower_bound(lay),
        "status": "time limit",
        "stage": stage,
        "walk": source,
        "dual_bound": state["bound"],
        "gap": (moves - bound) / moves if moves else 0.0,
        "cut_rounds": state["rounds"],
        "cuts": state["cuts"],
        "time_limit": deadline.seconds,
    }
    seconds = time.perf_counter() - deadline.start
    method = "exact-milp" if source == "MILP incumbent" else source
    return Walk(lay.name, tuple(tiles), moves, method, moves == bound, bound, seconds, cert)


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
    graph, index = _graph(lay), lay.index
    return [lay.free_tiles[i] for i in _path(graph, index[start], index[goal], lay, start, goal)]


def _path(
    graph: _Graph,
    a: int,
    b: int,
    lay: Layout,
    start: Tile,
    goal: Tile,
    deadline: _Deadline | None = None,
) -> list[int]:
    parent = _bfs_parents(graph, a, b, deadline)
    if parent[b] < 0:
        raise PlanningError(
            f"layout {lay.name!r}: no path from {start} to {goal}; they are in separate parts "
            "of the room"
        )
    path = [b]
    while path[-1] != a:
        path.append(parent[path[-1]])
    return path[::-1]


def _on_map(lay: Layout, tile: Tile) -> bool:
    return 0 <= tile[0] < lay.height and 0 <= tile[1] < lay.width


def boustrophedon(layout: LayoutSpec, time_limit: float | None = None) -> Walk:
    """The lawn-mower covering walk: a baseline, not optimal in general.

    Targets are the free tiles row by row from the top, left to right on even map rows and
    right to left on odd ones; tiles already stood on are skipped, consecutive targets are
    joined by :func:`shortest_path`, and the walk returns to the entrance at the end. Push
    tiles are treated as plain floor (the plan ignores their pushes). Returns a :class:`Walk`
    with ``method="boustrophedon"``, ``optimal=False`` and the trivial lower bound.
    ``time_limit`` (seconds, default none) raises :class:`PlanningError` when it runs out.
    """
    deadline = _Deadline(math.inf if time_limit is None else _seconds(time_limit), "boustrophedon")
    try:
        return _boustrophedon(_layout(layout), deadline)
    except _OutOfTime as stage:
        raise PlanningError(
            f"boustrophedon: no walk within the time limit of {deadline.seconds:g} s "
            f"(ran out while {stage}); raise time_limit"
        ) from None


def _boustrophedon(lay: Layout, deadline: _Deadline) -> Walk:
    start = time.perf_counter()
    _check_reachable(lay)
    graph, index, tiles_of = _graph(lay), lay.index, lay.free_tiles
    order = sorted(
        range(graph.n),
        key=lambda i: (tiles_of[i][0], tiles_of[i][1] * (1 - 2 * (tiles_of[i][0] % 2))),
    )
    here = index[lay.entrance]
    walk, seen = [here], [False] * graph.n
    seen[here] = True
    for count, target in enumerate(order):
        if seen[target]:
            continue
        if count % 256 == 0:
            deadline.check("making the boustrophedon walk")
        if target in graph.nbrs[here]:  # the usual case: the next tile of the row
            leg = [target]
        else:
            leg = _path(graph, here, target, lay, tiles_of[here], tiles_of[target], deadline)[1:]
        walk.extend(leg)
        for i in leg:
            seen[i] = True
        here = walk[-1]
    home = _path(graph, here, index[lay.entrance], lay, tiles_of[here], lay.entrance, deadline)
    walk.extend(home[1:])
    lower = trivial_lower_bound(lay)
    cert = {
        "free_tiles": graph.n,
        "trivial_lower_bound": lower,
        "push_tiles": "treated as floor" if lay.has_push_tiles else "none",
    }
    tiles, seconds = tuple(tiles_of[i] for i in walk), time.perf_counter() - start
    return Walk(lay.name, tiles, len(tiles) - 1, "boustrophedon", False, lower, seconds, cert)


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


# -- team coverage ---------------------------------------------------------------------------
MAX_TEAM = 4  # robots a team plan takes


@dataclass(frozen=True)
class TeamPlan:
    """k closed walks from the entrance that together stand on every free tile.

    ``walks[r]`` lists robot r's tiles, one move apart, from the entrance back to it (a robot
    with nothing to do has the walk ``(entrance,)``). ``makespan`` is the longest walk's moves;
    ``lower_bound`` a proven lower bound on the least makespan of any such team, equal to
    ``makespan`` when ``optimal``; ``gap`` is ``(makespan - lower_bound) / makespan``.
    """

    layout: str
    walks: tuple[tuple[Tile, ...], ...]
    makespan: int
    lower_bound: int
    optimal: bool
    gap: float
    seconds: float
    method: str = "exact-milp"  # or "split-tour" (the time limit ran out before a MILP walk)
    certificate: dict[str, Any] = field(default_factory=dict)

    @property
    def robots(self) -> int:
        return len(self.walks)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (tiles as ``[row, col]`` lists)."""
        out = asdict(self)
        out["walks"] = [[list(t) for t in walk] for walk in self.walks]
        out["moves"] = [len(w) - 1 for w in self.walks]
        return out


def _split_tour(
    lay: Layout,
    graph: _Graph,
    tour: list[Tile],
    k: int,
    deadline: _Deadline | None = None,
    dist: list[int] | None = None,
) -> tuple[list[list[Tile]], dict[str, Any]]:
    """k closed walks from a covering closed walk (tour splitting, Frederickson, Hecht and Kim
    1978): the tour's cycle is cut into k arcs, and robot r walks the shortest way to the start
    of arc r, along it and the shortest way back. For each rotation of the cycle, the least
    longest walk by binary search over the limit, arcs cut greedily (the cost of an arc,
    distance in + length + distance out, never falls as it grows); a rotation that cannot beat
    the best so far costs one greedy pass. Rotations are tried until ``deadline`` (the first
    always, so there is an answer); the second value says how many were tried. ``dist``:
    each tile's moves from the entrance (by index), when the caller has them."""
    index, entrance = lay.index, lay.entrance
    m = len(tour) - 1
    if k == 1 or m == 0:
        walks = [list(tour)] + [[entrance] for _ in range(k - 1)]
        return walks, {"rotations": 1, "of": max(m, 1)}
    if dist is None:
        dist = _distances(graph, index[entrance])
    d = [dist[index[t]] for t in tour[:m]]

    def cuts(o: int, limit: int) -> list[tuple[int, int]] | None:
        """Arcs (a, b) of positions o .. o + m on the cycle, each within ``limit``."""
        out, a, end = [], o, o + m
        while a < end:
            b = a + 1
            while b < end and d[a % m] + (b + 1 - a) + d[(b + 1) % m] <= limit:
                b += 1
            out.append((a, b))
            if len(out) > k:
                return None
            a = b
        return out

    best, best_cost, tried = None, math.inf, 0
    floor = 2 * max(d)  # no walk is shorter than the way to the farthest tile and back
    for o in range(m):
        if best is not None and deadline is not None and deadline.remaining() <= 0:
            break
        if floor >= best_cost:
            break  # the best so far meets the bound: no rotation can beat it
        tried += 1
        low, high = floor, m  # one arc of the whole tour always fits in m
        if best_cost < math.inf:
            high = int(best_cost) - 1
            if cuts(o, high) is None:  # this rotation cannot beat the best: one pass
                continue
        found = None
        while low <= high:
            mid = (low + high) // 2
            arcs = cuts(o, mid)
            if arcs is None:
                low = mid + 1
            else:
                found, high = arcs, mid - 1
        if found is not None:
            cost = max(d[a % m] + (b - a) + d[b % m] for a, b in found)
            if cost < best_cost:
                best, best_cost = found, cost
    assert best is not None  # the first rotation always has an answer
    walks = []
    for a, b in best:
        start, stop = tour[a % m], tour[b % m]
        there = _path(graph, index[entrance], index[start], lay, entrance, start)
        back = _path(graph, index[stop], index[entrance], lay, stop, entrance)
        middle = [tour[i % m] for i in range(a + 1, b)]
        walks.append(
            [lay.free_tiles[i] for i in there] + middle + [lay.free_tiles[i] for i in back]
        )
    walks += [[entrance] for _ in range(k - len(walks))]
    return walks, {"rotations": tried, "of": m}


def team_coverage(layout: LayoutSpec, robots: int, time_limit: float = 120.0) -> TeamPlan:
    """The least-makespan team of ``robots`` closed walks from the entrance covering every tile.

    A MILP solved by HiGHS, as :func:`exact_coverage` with ``robots`` copies: for robot r,
    ``x[r, e]`` in {0, 1, 2} (crossings of edge e), ``y[r, v] >= 0`` integer with
    ``sum(x[r, e], e at v) = 2 y[r, v]`` (even degrees), ``z[r, v]`` in {0, 1} (r covers v)
    with ``z[r, v] <= y[r, v]`` and ``sum_r z[r, v] >= 1``; ``sum_e x[r, e] <= 2 t`` and the
    objective ``2 t`` (walks on the bipartite grid are even) plus a tie-breaking
    ``sum x / (1 + total edge capacity)`` that cannot change ``t``. Connectivity:
    ``x[r](cut(S)) >= 2 z[r, v]`` for tile sets S without the entrance and v in S, added for
    every robot around each component of a robot's support that has no entrance (and, up
    front, around every pair of adjacent tiles). Walk lengths are ordered (robot 0 longest)
    to break the robots' symmetry. Every team of covering walks satisfies every constraint,
    so each round's bound is valid; a round whose robots' supports are all connected to the
    entrance is an Eulerian team, its circuits from the entrance the walks.

    The lower bound is the largest of the MILP's dual bound, twice the farthest tile's
    distance, and the single-robot minimum (or its proven bound) over ``robots`` (the k walks
    joined at the entrance are one covering walk), each rounded up to even. ``time_limit``
    (seconds) bounds the whole call: the single-robot plan gets a third of it, the split of
    its tour half of what is left, the MILP the rest (a MILP too big to presolve in the time
    left is not built); when it runs out the best walks found are returned with
    ``optimal=False`` and their gap (the split single-robot tour if no MILP round gave
    connected walks). The least work that gives walks at all (the doubled spanning tree, one
    split of it) is done even past the limit: linear in the room, about a second for 40,000
    tiles. Raises :class:`PlanningError` for push tiles, unreachable tiles and a bad
    ``robots``.
    """
    try:
        k = check_number("robots", robots, 1, MAX_TEAM, integer=True)
    except ValueError as err:
        raise PlanningError(str(err)) from None
    deadline = _Deadline(_seconds(time_limit), "team coverage")
    lay = _layout(layout)
    _refuse_push_tiles(lay, "team coverage")
    _check_reachable(lay)
    graph = _graph(lay)
    n = graph.n
    dist = _distances(graph, lay.index[lay.entrance])
    far = 2 * max(dist)
    # The single-robot plan: a bound (its optimum / k) and, split, the walks to fall back on.
    # One robot: the single-robot plan is the team plan, and it gets the whole time limit; so
    # does a room whose team MILP could not even be presolved within the limit (the better
    # the single walk, the better its split).
    hopeless = deadline.remaining() <= MILP_SECONDS_PER_NONZERO * _team_milp_nonzeros(graph, k)
    share = 1.0 if k == 1 else 3 / 4 if hopeless else 1 / 3
    single = exact_coverage(
        lay, time_limit=max(deadline.remaining() * share, 1e-3), best_effort=True
    )
    bound = max(far, _even_ceil(single.lower_bound / k), 0)
    # The split gets half of what is left (its first rotation always runs: the walks to fall
    # back on); the MILP gets the rest.
    split_deadline = _Deadline(max(deadline.remaining(), 0.0) / 2, "splitting the tour")
    best, rotations = _split_tour(lay, graph, list(single.tiles), k, split_deadline, dist)
    method = "split-tour"
    cert: dict[str, Any] = {
        "free_tiles": n,
        "robots": k,
        "single_robot_moves": single.moves,
        "single_robot_optimal": single.optimal,
        "single_robot_lower_bound": single.lower_bound,
        "farthest_tile_bound": far,
        "initial_lower_bound": bound,
        "solver": "scipy.optimize.milp (HiGHS)",
        "split_tour_makespan": max(len(w) - 1 for w in best),
        "split_tour_rotations": rotations["rotations"],
        "split_tour_rotations_of": rotations["of"],
        "status": "not started",
    }
    upper = max(len(w) - 1 for w in best)
    if n > 1 and upper > bound:
        try:
            found, bound = _team_milp(lay, graph, k, deadline, bound, upper, cert)
            if found is not None and max(map(len, found)) <= max(map(len, best)):
                best, method = found, "exact-milp"
        except _OutOfTime as stage:
            cert["status"], cert["stage"] = "time limit", str(stage)
    makespan = max(len(w) - 1 for w in best)
    for w in best:
        check_walk(lay, w)
        if w[0] != lay.entrance or w[-1] != lay.entrance:
            raise PlanningError(f"layout {lay.name!r}: a team walk is not closed; please report it")
    if not covers(lay, [t for w in best for t in w]) or bound > makespan:
        raise PlanningError(f"layout {lay.name!r}: inconsistent team plan; please report it")
    # Longest first, as the MILP orders them; ties by the walks themselves (deterministic).
    walks = tuple(tuple(w) for w in sorted(best, key=lambda w: (-len(w), w)))
    gap = (makespan - bound) / makespan if makespan else 0.0
    seconds = time.perf_counter() - deadline.start
    return TeamPlan(lay.name, walks, makespan, bound, makespan == bound, gap, seconds, method, cert)


def _team_milp_nonzeros(graph: _Graph, k: int) -> int:
    """At least how many nonzeros the team MILP of ``k`` robots has on ``graph``: its degree,
    cover, flow, capacity, length and covered-by-someone rows."""
    return k * (11 * len(graph.edges) + 5 * graph.n - 8)


def _team_milp(
    lay: Layout,
    graph: _Graph,
    k: int,
    deadline: _Deadline,
    bound: int,
    upper_bound: int,
    cert: dict[str, Any],
) -> tuple[list[list[Tile]] | None, int]:
    """The MILP of :func:`team_coverage`: ``(walks or None, proven lower bound)``."""
    n, edges, entrance = graph.n, graph.edges, lay.index[lay.entrance]
    m = len(edges)
    per = 3 * m + 2 * n  # robot r's variables: x (m), y (n), z (n), f (2m: i->j, then j->i)
    nv = k * per + 1  # and t, the half makespan
    tvar = k * per
    # A walk of L moves stands on at most L tiles besides the entrance: flow on an arc is at
    # most what one robot can cover, below the best makespan known.
    cap = float(min(n - 1, upper_bound))
    # A MILP that could not even be presolved in the time left is not built (building it
    # takes seconds on a large room).
    if deadline.remaining() <= MILP_SECONDS_PER_NONZERO * _team_milp_nonzeros(graph, k):
        raise _OutOfTime("starting the team MILP")
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    lo: list[float] = []
    hi: list[float] = []

    def add(entries: list[tuple[int, float]], low: float, high: float) -> None:
        row = len(lo)
        for col, v in entries:
            rows.append(row)
            cols.append(col)
            vals.append(v)
        lo.append(low)
        hi.append(high)

    for r in range(k):
        x0, y0, z0, f0 = r * per, r * per + m, r * per + m + n, r * per + m + 2 * n
        for v in range(n):
            if v % 1024 == 0:
                deadline.check("building the team MILP")
            add([(x0 + e, 1.0) for e in graph.inc[v]] + [(y0 + v, -2.0)], 0, 0)  # even degree
            add([(z0 + v, 1.0), (y0 + v, -1.0)], -np.inf, 0)  # covering v means standing on it
            if v != entrance:  # one unit of flow from the entrance to every tile r covers
                flow = [(z0 + v, -1.0)]
                for e in graph.inc[v]:
                    into = f0 + e + (m if edges[e][0] == v else 0)  # arc towards v
                    out = f0 + e + (0 if edges[e][0] == v else m)
                    flow += [(into, 1.0), (out, -1.0)]
                add(flow, 0, 0)
        for e in range(m):  # flow only over edges the walk crosses
            add([(f0 + e, 1.0), (x0 + e, -cap)], -np.inf, 0)
            add([(f0 + m + e, 1.0), (x0 + e, -cap)], -np.inf, 0)
        add([(x0 + e, 1.0) for e in range(m)] + [(tvar, -2.0)], -np.inf, 0)  # length <= 2t
        if r:  # robot r - 1's walk is at least as long as robot r's (symmetry)
            prev = (r - 1) * per
            add([(prev + e, 1.0) for e in range(m)] + [(x0 + e, -1.0) for e in range(m)], 0, np.inf)
    for v in range(n):
        add([(r * per + m + n + v, 1.0) for r in range(k)], 1, np.inf)  # someone covers v
    # Cuts around adjacent pairs (as exact_coverage's first round): not needed for validity
    # (the flow connects), but they tighten the relaxation.
    for count, (i, j) in enumerate(edges):
        if count % 1024 == 0:
            deadline.check("building the team MILP")
        if entrance in (i, j) or n <= 2:
            continue
        cut = _cut(graph, {i, j})
        for r in range(k):
            for v in (i, j):
                add([(r * per + e, 1.0) for e in cut] + [(r * per + m + n + v, -2.0)], 0, np.inf)
    weight = 1.0 / (1 + 2 * m * k)  # fewer crossings among equal makespans; never worth a move
    c = np.zeros(nv)
    c[tvar] = 2.0
    lower, upper = np.zeros(nv), np.empty(nv)
    degree = [len(nb) for nb in graph.nbrs]
    for r in range(k):
        c[r * per : r * per + m] = weight
        upper[r * per : r * per + m] = 2.0
        upper[r * per + m : r * per + m + n] = degree
        upper[r * per + m + n : r * per + m + 2 * n] = 1.0
        upper[r * per + m + 2 * n : (r + 1) * per] = cap
    integrality = np.ones(nv)
    for r in range(k):
        integrality[r * per + m + 2 * n : (r + 1) * per] = 0  # flows may be fractional
    # Only a team better than the walks in hand is sought: infeasible means they are optimal.
    lower[tvar], upper[tvar] = bound / 2, upper_bound / 2 - 1
    deadline.check("building the team MILP")
    a = coo_array((vals, (rows, cols)), shape=(len(lo), nv)).tocsr()
    remaining = deadline.remaining()
    cert.update(variables=nv, constraints=len(lo), nonzeros=int(a.nnz), flow_capacity=cap)
    if remaining <= MILP_SECONDS_PER_NONZERO * a.nnz:
        raise _OutOfTime("starting the team MILP")
    res = milp(
        c,
        integrality=integrality,
        bounds=Bounds(lower, upper),
        constraints=[LinearConstraint(a, lo, hi)],
        # HiGHS overruns its limit while separating cuts at the root (seen: 4 s in 30 s on a
        # loaded machine): it gets nine tenths of what is left.
        options={"time_limit": 0.9 * remaining, "mip_rel_gap": 0.0},
    )
    cert["milp_nodes"] = int(getattr(res, "mip_node_count", 0) or 0)
    cert["status"], cert["message"] = int(res.status), str(res.message)
    dual = getattr(res, "mip_dual_bound", None)
    if res.status == 0 and dual is None:
        dual = res.fun
    if res.status in (0, 1) and dual is not None and np.isfinite(dual):
        # The objective is 2t plus less than 1, and 2t is even: floor(bound) bounds 2t.
        bound = max(bound, _even_ceil(math.floor(dual + 1e-6)))
        cert["dual_bound"] = float(dual)
    if res.status == 2:  # infeasible below the makespan we have: that one is optimal
        return None, upper_bound
    if res.x is None:
        if res.status == 1:
            return None, bound
        raise PlanningError(
            f"layout {lay.name!r}: the team MILP failed ({res.message}); please report it"
        )
    x = np.round(res.x).astype(int)
    walks = [_eulerian_circuit(lay, edges, x[r * per : r * per + m]) for r in range(k)]
    if not covers(lay, [t for w in walks for t in w]):
        raise PlanningError(
            f"layout {lay.name!r}: the team MILP left tiles uncovered; please report it"
        )
    return walks, bound
