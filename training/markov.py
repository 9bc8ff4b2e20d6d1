"""Finite Markov chains: the closed loop of a fixed policy on GridRoom, and its analysis.

The textbook's finite-state Markov chain has states ``S = {1, ..., N}`` and the state-transition
matrix ``P = [P_ij]``, ``P_ij = P(X_t+1 = j | X_t = i)``. A fixed policy ``pi`` on GridRoom
makes one. Its state is what the dynamics and the policy need: ``(p, mask)``, the robot's free
tile and the cleaned mask (just the tile for the goal task under the ``"position"``
observation, where neither needs the mask), and

    P_pi(s, s') = sum_a pi(a | o(s)) P(s' | s, a)

with ``o(s)`` the observation the policy sees and ``P(s' | s, a)`` the env's exact model
(:meth:`GridRoomEnv.model_outcomes`, which ``transition_model`` tabulates too).
:func:`policy_chain` builds ``P_pi`` over the states reachable from the start, as a sparse
matrix; terminal states (the task complete) are absorbing.

Classes. States that lead to each other form communicating classes; a class that nothing
leaves is closed (recurrent), the others are transient. A terminal state is a closed class of
its own; a closed class of other states is a loop the policy never leaves (a deterministic
greedy policy can cycle, or bump into a wall for ever), and an episode that enters one never
finishes.

Absorption. With the transient states first, the canonical form is ::

    P = | Q  R  |      N = (I - Q)^-1  (the fundamental matrix)
        | 0  Pc |

``N_ij`` is the expected number of visits to ``j`` from ``i`` before a closed class is
entered, ``t = N 1`` the expected moves until then, ``B = N R`` the probabilities of entering
each closed class, and ``Var T = (2N - I) t - t^2``. ``N`` is never formed: ``I - Q`` is
factorised once (sparse LU, in an order where moves never unclean a tile, so that it fills in
little) and each of these is a solve, from the start state's row (``N^T e_start``) or
against a column.

Steady state. In a closed class ``C`` the stationary distribution solves ``pi_C P_C = pi_C``
with ``sum pi_C = 1`` (the textbook's (4.84) and (4.85)). It is the long-run fraction of time
in each state, also in a periodic class, where the distribution at time ``t`` does not settle
(the period is reported: 1 means the class is ergodic).

Episode length. The transient part of the distribution at time ``k``, ``x_k`` (``x_0`` the
start), propagates as ``x_k+1 = x_k Q``, and ``P(T = k + 1) = x_k r`` with ``r`` the one-step
probability of finishing. The env's time limit ``L`` ends an episode at ``min(T, L)`` moves:
``P(terminated) = P(T <= L)`` and ``E min(T, L) = sum_k<L P(T > k)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, RecordEpisodeStatistics, TimeLimit
from scipy import sparse
from scipy.sparse import csgraph
from scipy.sparse.linalg import splu

from robolab.checks import check_number
from robolab.envs.grid_room import GridRoomEnv

__all__ = [
    "DEFAULT_HORIZON",
    "DEFAULT_MAX_STATES",
    "ChainAnalysis",
    "Loop",
    "PolicyAnalysis",
    "PolicyChain",
    "action_probabilities",
    "analyze_chain",
    "analyze_policy",
    "communicating_classes",
    "compare_episodes",
    "period",
    "policy_chain",
    "stationary_distribution",
]

DEFAULT_MAX_STATES = 500_000
DEFAULT_HORIZON = 1000  # P(T = k) for k up to this (or the env's time limit, if longer)
ROW_SUM_ATOL = 1e-9
JSON_LOOPS = 10  # loops listed in to_dict, the most likely first
# Wrappers that leave GridRoom's observations, actions and dynamics alone.
_PLAIN_WRAPPERS = (TimeLimit, OrderEnforcing, PassiveEnvChecker, RecordEpisodeStatistics)


# -- the chain of a policy -----------------------------------------------------------------
@dataclass
class PolicyChain:
    """``P_pi`` over the states a policy reaches from the start; state ``i`` is the robot on
    free tile ``p[i]`` with cleaned mask ``masks[i]`` (0 when the chain does not track it)."""

    P: sparse.csr_array  # (S, S): P[i, j] = P_pi(i -> j); rows sum to 1
    start: int  # the state every episode starts in
    terminal: np.ndarray  # bool (S,): the task is complete (absorbing)
    p: np.ndarray  # int (S,): index into env.layout.free_tiles
    masks: list[int]  # cleaned mask per state (Python ints: rooms may exceed 64 tiles)
    env: GridRoomEnv
    time_limit: int | None  # the env's max_episode_steps
    tracks_mask: bool = True  # False: goal task under "position", the tile is the state

    @property
    def n_states(self) -> int:
        return self.P.shape[0]


def _grid_room(env: gym.Env) -> GridRoomEnv:
    """The GridRoomEnv under ``env``'s plain wrappers; a wrapper that may change what the
    policy sees or does is refused."""
    inner = env
    while isinstance(inner, gym.Wrapper):
        if type(inner) not in _PLAIN_WRAPPERS:
            raise ValueError(
                f"the chain is built on GridRoom's own observations and actions, and "
                f"{type(inner).__name__} wraps this env; analyse a policy that acts in "
                "robolab/GridRoom-v0 itself (a run without env_wrapper)"
            )
        inner = inner.env
    if not isinstance(inner, GridRoomEnv):
        raise ValueError(
            f"the Markov chain analysis needs robolab/GridRoom-v0 (a finite model), got "
            f"{type(inner).__name__}"
        )
    return inner


def _one_hot(action: Any, n_actions: int) -> np.ndarray:
    a = np.asarray(action)
    if a.size != 1 or a.dtype.kind not in "iu" or not 0 <= int(a.item()) < n_actions:
        raise ValueError(
            f"the policy must return an action in [0, {n_actions - 1}], got {action!r}"
        )
    out = np.zeros(n_actions)
    out[int(a.item())] = 1.0
    return out


def action_probabilities(policy: Any, n_actions: int) -> Callable[[int], np.ndarray]:
    """``obs -> pi(. | obs)``: ``policy.action_probabilities(obs)`` where the policy has it
    (e.g. the built-in ``random``), else ``policy(obs)`` taken as a deterministic action; a
    callable that answers the same observation twice with different actions is refused."""
    if hasattr(policy, "action_probabilities"):

        def stochastic(obs: int) -> np.ndarray:
            pi = np.asarray(policy.action_probabilities(obs), dtype=float)
            if (
                pi.shape != (n_actions,)
                or not np.all(np.isfinite(pi))
                or np.any(pi < 0)
                or abs(pi.sum() - 1.0) > ROW_SUM_ATOL
            ):
                raise ValueError(
                    f"action_probabilities({obs}) must be {n_actions} probabilities summing "
                    f"to 1, got {pi!r}"
                )
            return pi

        return stochastic
    if not callable(policy):
        raise ValueError(f"a policy is a callable obs -> action, got {type(policy).__name__}")

    def deterministic(obs: int) -> np.ndarray:
        first, second = policy(obs), policy(obs)
        if np.any(np.asarray(first) != np.asarray(second)):
            raise ValueError(
                f"the policy chose {first!r} and then {second!r} for observation {obs}: a "
                "stochastic policy needs an action_probabilities(obs) method"
            )
        return _one_hot(first, n_actions)

    return deterministic


def policy_chain(
    env: gym.Env,
    policy: Any,
    *,
    max_states: int = DEFAULT_MAX_STATES,
    time_limit: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> PolicyChain:
    """The closed-loop chain of ``policy`` (``obs -> action``, or with an
    ``action_probabilities(obs)`` method) in GridRoom ``env``, over the states reachable from
    the start, breadth first. ``time_limit`` defaults to ``env.spec.max_episode_steps``.

    Raises ValueError when more than ``max_states`` states are reachable: the cleaned mask
    makes up to ``n * 2**(n-1)`` states, which a policy that goes everywhere (``random`` on a
    room of 31 tiles) reaches in their millions.
    """
    raw = _grid_room(env)
    max_states = check_number("max_states", max_states, 1, integer=True)
    if time_limit is None and env.spec is not None:
        time_limit = env.spec.max_episode_steps
    if time_limit is not None:
        time_limit = check_number("time_limit", time_limit, 1, integer=True)
    n_actions = int(raw.action_space.n)
    probs = action_probabilities(policy, n_actions)
    tracks = raw.task == "coverage" or raw.observation_mode != "position"
    p0, m0 = raw.model_start()
    states = [(p0, m0 if tracks else 0)]
    index = {states[0]: 0}
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    terminal: list[bool] = []
    i = 0
    while i < len(states):
        p, mask = states[i]
        done = raw.model_terminal(p, mask)
        terminal.append(done)
        row: dict[int, float] = {i: 1.0} if done else {}
        pi = probs(raw.model_observation(p, mask)) if not done else np.zeros(0)
        for a in np.flatnonzero(pi):
            for o in raw.model_outcomes(p, mask, int(a)):
                key = (o.p, o.mask if tracks else 0)
                j = index.get(key)
                if j is None:
                    if len(states) == max_states:
                        raise ValueError(
                            f"the chain of this policy on {raw.layout.name!r} reaches more than "
                            f"{max_states} states (robot tile x cleaned tiles); raise "
                            "max_states (--max-states), or analyse a smaller room or a policy "
                            "that visits fewer cleaning orders"
                        )
                    j = index[key] = len(states)
                    states.append(key)
                row[j] = row.get(j, 0.0) + pi[a] * o.prob
        rows += [i] * len(row)
        cols += list(row)
        vals += list(row.values())
        i += 1
        if progress is not None and i % 100_000 == 0:
            progress(f"analyze: {i} states expanded, {len(states)} reached")
    n = len(states)
    # Ordered by cleaned tiles: a move never uncleans one, so Q is block upper triangular in
    # this order, and analyze_chain's LU in it fills in little (COLAMD's order took 100x longer).
    order = sorted(range(n), key=lambda k: (states[k][1].bit_count(), states[k][1], states[k][0]))
    rank = np.empty(n, dtype=np.intp)
    rank[order] = np.arange(n)
    P = sparse.csr_array((vals, (rank[rows], rank[cols])), shape=(n, n))
    return PolicyChain(
        P=P,
        start=int(rank[0]),
        terminal=np.array(terminal, dtype=bool)[order],
        p=np.array([states[k][0] for k in order], dtype=np.intp),
        masks=[states[k][1] for k in order],
        env=raw,
        time_limit=time_limit,
        tracks_mask=tracks,
    )


# -- chain algebra -------------------------------------------------------------------------
def _check_chain(P: Any, start: Any, terminal: Any) -> tuple[sparse.csr_array, int, np.ndarray]:
    P = sparse.csr_array(P, dtype=float)
    n = P.shape[0]
    if P.ndim != 2 or P.shape != (n, n) or n < 1:
        raise ValueError(f"P must be a square (N, N) matrix, got shape {P.shape}")
    P.eliminate_zeros()
    if not np.all(np.isfinite(P.data)) or np.any(P.data < 0):
        raise ValueError("P must hold finite probabilities >= 0")
    sums = np.asarray(P.sum(axis=1)).ravel()
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_ATOL)
    if bad.size:
        raise ValueError(
            f"every row of P must sum to 1, got sum(P[{bad[0]}]) = {float(sums[bad[0]])!r} "
            f"({bad.size} bad rows)"
        )
    start = check_number("start", start, 0, n - 1, integer=True)
    mask = np.zeros(n, dtype=bool) if terminal is None else np.asarray(terminal)
    if mask.shape != (n,) or mask.dtype != bool:
        raise ValueError(f"terminal must be a bool array of shape ({n},), got {mask.shape}")
    stay = P.diagonal()
    if np.any(mask & (np.abs(stay - 1.0) > ROW_SUM_ATOL)):
        s = int(np.flatnonzero(mask & (np.abs(stay - 1.0) > ROW_SUM_ATOL))[0])
        raise ValueError(f"terminal states must be absorbing (P[s, s] = 1), got P[{s}, {s}]")
    return P, int(start), mask


def communicating_classes(P: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(labels, closed)``: the communicating class of every state (strongly connected
    components of the graph ``P_ij > 0``) and, per class, whether it is closed (no
    transition leaves it: recurrent) or not (transient)."""
    P = sparse.csr_array(P)
    n_classes, labels = csgraph.connected_components(P, directed=True, connection="strong")
    coo = P.tocoo()
    leaves = (labels[coo.row] != labels[coo.col]) & (coo.data > 0)
    closed = np.ones(n_classes, dtype=bool)
    closed[labels[coo.row[leaves]]] = False
    return labels, closed


def period(P: Any) -> int:
    """The period of an irreducible chain: the gcd of its cycle lengths (1: aperiodic), from
    breadth-first levels ``d``: the gcd of ``d(i) + 1 - d(j)`` over its transitions."""
    P = sparse.csr_array(P)
    level = csgraph.shortest_path(P, unweighted=True, indices=0)
    coo = P.tocoo()
    return int(np.gcd.reduce(np.abs(level[coo.row] + 1 - level[coo.col]).astype(np.int64)))


def stationary_distribution(P: Any) -> np.ndarray:
    """``pi`` with ``pi P = pi`` and ``sum pi = 1`` for an irreducible chain ``P``: the
    equations ``(P^T - I) pi = 0`` with the last replaced by the normalisation, solved by
    sparse LU (the system is regular exactly when the chain is irreducible)."""
    P = sparse.csr_array(P, dtype=float)
    n = P.shape[0]
    if n == 1:
        return np.ones(1)
    A = (P.T - sparse.eye_array(n)).tolil()
    A[n - 1, :] = np.ones(n)
    b = np.zeros(n)
    b[-1] = 1.0
    pi = splu(sparse.csc_array(A)).solve(b)
    pi = np.clip(pi, 0.0, None)  # rounding; the exact solution is positive
    return pi / pi.sum()


@dataclass
class Loop:
    """A closed class of non-terminal states: the episodes that enter it never finish."""

    states: np.ndarray  # chain state indices
    probability: float  # of entering it from the start
    period: int
    stationary: np.ndarray  # pi over ``states``: the long-run fraction of time in each


@dataclass
class ChainAnalysis:
    """What :func:`analyze_chain` finds from the start state; ``T`` is the number of moves to
    a terminal state (inf on the episodes that never finish)."""

    n_states: int
    transient: int  # states in transient classes
    p_finish: float  # P(T < inf): ending in a terminal state
    p_never: float  # ending in a loop
    expected_steps_to_closed: float  # moves until a closed class (terminal or loop) is entered
    expected_moves: float  # E T (inf when p_never > 0)
    std_moves: float  # sd of T (inf when p_never > 0)
    expected_moves_given_finish: float | None  # E[T | T < inf]; None when p_finish = 0
    length_pmf: np.ndarray  # P(T = k) for k = 1 .. horizon
    loops: list[Loop] = field(default_factory=list)  # most likely first
    time_limit: int | None = None
    p_terminated: float | None = None  # P(T <= time_limit)
    expected_length: float | None = None  # E min(T, time_limit): the env's episode length
    std_length: float | None = None

    @property
    def horizon(self) -> int:
        return len(self.length_pmf)

    @property
    def tail(self) -> float:
        """P(T > horizon), the episodes that never finish included."""
        return max(0.0, 1.0 - float(self.length_pmf.sum()))


def _check_horizon(horizon: Any, time_limit: Any) -> tuple[int, int | None]:
    """``(horizon, time_limit)`` checked, the horizon raised to the time limit."""
    if time_limit is not None:
        time_limit = check_number("time_limit", time_limit, 1, integer=True)
    horizon = check_number(
        "horizon", DEFAULT_HORIZON if horizon is None else horizon, 1, integer=True
    )
    return max(horizon, time_limit or 0), time_limit


def analyze_chain(
    P: Any, start: int, terminal: Any, *, horizon: int | None = None, time_limit: int | None = None
) -> ChainAnalysis:
    """Absorption, the fundamental matrix's moments, the episode-length distribution up to
    ``horizon`` (default :data:`DEFAULT_HORIZON`, at least ``time_limit``) and the stationary
    distribution of every loop, for the chain ``P`` (dense or sparse, rows summing to 1)
    started in ``start``, finishing in the absorbing states of the bool mask ``terminal``.
    ``I - Q`` is factorised in the states' own order: one in which transitions mostly go
    forward (as :func:`policy_chain` orders them) keeps the factors sparse."""
    P, start, terminal = _check_chain(P, start, terminal)
    horizon, time_limit = _check_horizon(horizon, time_limit)
    n = P.shape[0]
    labels, closed = communicating_classes(P)
    in_closed = closed[labels]
    T = np.flatnonzero(~in_closed)
    pmf = np.zeros(horizon)
    if in_closed[start]:  # the start is terminal or in a loop: nothing is transient for it
        enter = np.zeros(n)
        enter[start] = 1.0
        t_start, var, given = 0.0, 0.0, (0.0 if terminal[start] else None)
    else:
        pos = np.full(n, -1)
        pos[T] = np.arange(T.size)
        s = int(pos[start])
        PT = P[T]  # rows of the transient states
        Q = PT[:, T]
        # I - Q is a nonsingular M-matrix: LU needs no pivoting, and the states' own order is
        # kept (callers order them so that transitions mostly go forward, as policy_chain does).
        A = sparse.csc_array(sparse.eye_array(T.size) - Q)
        lu = splu(A, permc_spec="NATURAL", diag_pivot_thresh=0.0)
        e = np.zeros(T.size)
        e[s] = 1.0
        y = lu.solve(e, trans="T")  # N^T e_start: expected visits to each transient state
        t = lu.solve(np.ones(T.size))  # t = N 1
        enter = PT.T @ y  # expected entries into each state from the transient ones
        enter[T] = 0.0
        r_finish = np.asarray(PT[:, np.flatnonzero(terminal)].sum(axis=1)).ravel()
        h = lu.solve(r_finish)  # P(finish | from each transient state) = N r
        t_start = float(t[s])
        var = 2.0 * float(y @ t) - t_start - t_start**2  # ((2N - I) t - t^2) at the start
        given = float(y @ h) / h[s] if h[s] > 0 else None  # E[T 1{finish}] = sum_j N_sj h_j
        x, Qt = e, sparse.csr_array(Q.T)
        near = np.flatnonzero(r_finish)  # the few states one move from finishing
        r_near = r_finish[near]
        for k in range(horizon):
            pmf[k] = x[near] @ r_near
            x = Qt @ x
            # Mass below 1e-250 adds nothing to any figure, and arithmetic on the subnormal
            # numbers it decays into is 100x slower.
            x[x < 1e-250] = 0.0
    p_finish = min(float(enter[terminal].sum()), 1.0)  # rounding can add 1e-15
    # The loops: closed classes without a terminal state (each of those is a class of its
    # own) that the start leads to; states grouped by class once, as there may be thousands.
    entered = np.bincount(labels, weights=enter, minlength=closed.size)
    loop_class = closed & (entered > 0)
    loop_class[labels[terminal]] = False
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(closed.size + 1))
    loops = []
    for c in np.flatnonzero(loop_class):
        states = order[bounds[c] : bounds[c + 1]]
        sub = P[states][:, states]
        loops.append(Loop(states, float(entered[c]), period(sub), stationary_distribution(sub)))
    loops.sort(key=lambda loop: -loop.probability)
    p_never = float(sum(loop.probability for loop in loops))
    finite = not loops
    out = ChainAnalysis(
        n_states=n,
        transient=int(T.size),
        p_finish=p_finish,
        p_never=p_never,
        expected_steps_to_closed=t_start,
        expected_moves=t_start if finite else math.inf,
        std_moves=math.sqrt(max(var, 0.0)) if finite else math.inf,
        expected_moves_given_finish=given,
        length_pmf=pmf,
        loops=loops,
        time_limit=time_limit,
    )
    if time_limit is not None:
        # P(T > k) for k = 0 .. L - 1; E min(T, L) = sum P(T > k), E min^2 = sum (2k + 1) P(T > k)
        survive = 1.0 - np.concatenate(([0.0], np.cumsum(pmf[: time_limit - 1])))
        k = np.arange(time_limit)
        out.p_terminated = min(float(pmf[:time_limit].sum()), 1.0)
        out.expected_length = float(survive.sum())
        out.std_length = math.sqrt(
            max(float(((2 * k + 1) * survive).sum()) - out.expected_length**2, 0.0)
        )
    return out


def compare_episodes(result: ChainAnalysis, lengths: Any, terminated: Any) -> dict[str, Any]:
    """``result`` against episodes played under its time limit: their mean length, its standard
    error and ``z = (mean - E min(T, L)) / se``, the fraction terminated, and a chi-square test
    of the counts of (finished at k, truncated) against the chain's, neighbouring outcomes merged
    until each bin expects at least 5 (``chi2_pvalue`` None with fewer than two bins)."""
    if result.time_limit is None:
        raise ValueError("compare_episodes needs the time limit the episodes were played under")
    lengths = np.asarray(lengths, dtype=np.int64)
    terminated = np.asarray(terminated, dtype=bool)
    n, limit = lengths.size, result.time_limit
    if n < 2 or terminated.shape != lengths.shape or np.any((lengths < 1) | (lengths > limit)):
        raise ValueError(f"need at least 2 episodes with lengths in [1, {limit}]")
    mean, se = float(lengths.mean()), float(lengths.std(ddof=1) / math.sqrt(n))
    assert result.expected_length is not None
    pmf = result.length_pmf[:limit]
    expected = np.append(pmf, max(0.0, 1.0 - pmf.sum())) * n
    observed = np.bincount(np.where(terminated, lengths, limit + 1) - 1, minlength=limit + 1)
    f_obs, f_exp, o, e = [], [], 0.0, 0.0
    for ob, ex in zip(observed, expected, strict=True):
        o, e = o + ob, e + ex
        if e >= 5:
            f_obs.append(o)
            f_exp.append(e)
            o = e = 0.0
    if f_obs:
        f_obs[-1] += o
        f_exp[-1] += e
    pvalue = None
    if len(f_obs) >= 2:
        from scipy.stats import chisquare

        scaled = np.array(f_exp) * (sum(f_obs) / sum(f_exp))  # the sums differ by rounding
        pvalue = float(chisquare(f_obs, scaled).pvalue)
    diff = mean - result.expected_length
    return {
        "episodes": n,
        "mean_length": mean,
        "se_length": se,
        "z": diff / se if se > 0 else (0.0 if diff == 0 else math.copysign(math.inf, diff)),
        "terminated": float(terminated.mean()),
        "impossible": int(observed[expected < 1e-12 * n].sum()),  # outcomes the chain rules out
        "chi2_bins": len(f_obs),
        "chi2_pvalue": pvalue,
    }


# -- a policy on GridRoom ------------------------------------------------------------------
@dataclass
class PolicyAnalysis:
    """:func:`analyze_chain` of a :class:`PolicyChain`, read back onto the room's tiles."""

    chain: PolicyChain
    result: ChainAnalysis

    def tile_distribution(self, states: np.ndarray, weights: np.ndarray) -> list[dict[str, Any]]:
        """``weights`` over chain ``states`` summed per tile, most likely first."""
        tiles = self.chain.env.layout.free_tiles
        mass = np.bincount(self.chain.p[states], weights=weights, minlength=len(tiles))
        order = [int(i) for i in np.argsort(-mass, kind="stable") if mass[i] > 0]
        return [{"tile": list(tiles[i]), "probability": float(mass[i])} for i in order]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: infinities as None, the loops' stationary distributions per tile."""
        r, chain, env = self.result, self.chain, self.chain.env

        def number(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        loops = []
        for loop in r.loops[:JSON_LOOPS]:
            loops.append(
                {
                    "states": int(loop.states.size),
                    "probability": loop.probability,
                    "period": loop.period,
                    "cleaned": chain.masks[int(loop.states[0])].bit_count()
                    if chain.tracks_mask
                    else None,
                    "stationary_by_tile": self.tile_distribution(loop.states, loop.stationary),
                }
            )
        return {
            "layout": env.layout.name,
            "task": env.task,
            "observation": env.observation_mode,
            "free_tiles": len(env.layout.free_tiles),
            "states": r.n_states,
            "transient_states": r.transient,
            "p_finish": r.p_finish,
            "p_never": r.p_never,
            "expected_moves": number(r.expected_moves),
            "std_moves": number(r.std_moves),
            "expected_moves_given_finish": number(r.expected_moves_given_finish),
            "expected_steps_to_closed": r.expected_steps_to_closed,
            "horizon": r.horizon,
            "length_pmf": r.length_pmf.tolist(),
            "tail": r.tail,
            "loops": len(r.loops),
            "largest_loops": loops,
            "time_limit": r.time_limit,
            "p_terminated": r.p_terminated,
            "expected_length": r.expected_length,
            "std_length": r.std_length,
        }

    def summary(self) -> str:
        """A few lines for the terminal."""
        r, env = self.result, self.chain.env
        lines = [
            f"{env.layout.name} ({env.task}, {env.observation_mode} observation): "
            f"{r.n_states} states reachable, {r.transient} transient, {len(r.loops)} loops"
        ]
        if r.p_never > 0:
            lines.append(
                f"finishes with probability {r.p_finish:.6f}, loops for ever with "
                f"{r.p_never:.6f} (after {r.expected_steps_to_closed:.2f} moves on average)"
            )
        if r.expected_moves_given_finish is not None:
            what = "expected moves to finish" if r.p_never == 0 else "given it finishes"
            sd = f" (sd {r.std_moves:.2f})" if r.p_never == 0 else ""
            lines.append(f"{what}: {r.expected_moves_given_finish:.3f}{sd}")
        cdf = np.cumsum(r.length_pmf)
        if r.p_finish > 0:
            by = [
                str(int(np.searchsorted(cdf, x * r.p_finish)) + 1)
                if cdf[-1] >= x * r.p_finish
                else f"more than {r.horizon}"
                for x in (0.1, 0.5, 0.9)
            ]
            lines.append(
                f"moves to finish: 10% by {by[0]}, half by {by[1]}, 90% by {by[2]}; "
                f"P(T > {r.horizon}) = {r.tail:.3g}"
            )
        if r.time_limit is not None:
            lines.append(
                f"with the time limit of {r.time_limit} moves: P(terminated) = "
                f"{r.p_terminated:.6f}, mean episode length {r.expected_length:.3f} "
                f"(sd {r.std_length:.2f})"
            )
        for loop in r.loops[:3]:
            where = ", ".join(
                f"{tuple(d['tile'])} {d['probability']:.3f}"
                for d in self.tile_distribution(loop.states, loop.stationary)[:4]
            )
            lines.append(
                f"loop of {loop.states.size} states (probability {loop.probability:.4f}, "
                f"period {loop.period}): time spent {where}"
            )
        return "\n".join(lines)


def analyze_policy(
    env: gym.Env,
    policy: Any,
    *,
    max_states: int = DEFAULT_MAX_STATES,
    horizon: int | None = None,
    time_limit: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> PolicyAnalysis:
    """:func:`policy_chain` then :func:`analyze_chain` from the start state."""
    _check_horizon(horizon, time_limit)  # before the work
    chain = policy_chain(
        env, policy, max_states=max_states, time_limit=time_limit, progress=progress
    )
    if progress is not None:
        progress(f"analyze: {chain.n_states} states; solving (I - Q) t = 1 and the rest")
    result = analyze_chain(
        chain.P, chain.start, chain.terminal, horizon=horizon, time_limit=chain.time_limit
    )
    return PolicyAnalysis(chain, result)
