"""Dyna-Q for room cleaning: Q-learning on GridRoom's ``visited`` observation with a learned map.

The observation is the robot's memory: its tile ``p`` and the mask of tiles it has cleaned,
``s = p * 2**n + mask`` (``GridRoomEnv(observation="visited")``). That is the Markov state of
the coverage task, so Q-learning's greedy policy can be the minimum covering walk; but there
are ``n * 2**n`` states, far too many to learn one by one. Dyna (Sutton and Barto, chapter 8)
makes them cheap: the robot starts knowing nothing of the room, and every real step teaches
its :class:`TileModel` one tile transition (where action ``a`` from tile ``p`` leads, or that
it bumps) and the reward of that kind of move (new tile, revisit, bump, completion). From the
map it simulates any (tile, mask) state, and plans with the Q-learning backup
``Q(s, a) <- r + max_a' Q(s', a')`` on simulated steps:

* **Planning a state** (before the real update from it, and along the greedy walk): every
  action is simulated one step, and the state it leads to is valued by a *rollout* of the
  default policy, nearest dirty tile first (GridRoom's ``frontier`` rule, computed on the
  learned map over cleaned tiles), backed up along the rollout in reverse (Sutton and Barto
  8.10, rollout algorithms). So a planned state's greedy action is at least as good as the
  rule, and often better: it looks one move ahead of it.
* **Simulated episodes** (after every real episode, ``simulated_episodes`` of them): the
  behaviour policy's epsilon-greedy walk from the start in the model, each state on it
  planned and the walk backed up in reverse: exploration at the price of a dictionary look-up
  instead of a real step.
* **Trajectory sampling** (after those, 8.6): the greedy walk from the start is simulated,
  each state on it planned, and the walk backed up in reverse, until it stops changing. The Q-table then holds every state of the greedy walk, so the saved table's
  greedy policy (``robolab evaluate``) walks it in the real room.

Real steps are ordinary Q-learning updates with epsilon-greedy exploration; an exploratory
move reaches a state off the greedy walk, which is planned, and a better continuation found
that way becomes the greedy walk. The model is deterministic: simulated backups are exact
(step size 1) and every value is the return of a walk the robot could make. If the room turns
out not to be deterministic (push tiles, sensing errors: an outcome contradicts the model),
planning switches off and learning goes on as plain Q-learning.

Until the map is known, states cannot be planned and their rows keep ``q_init``, which should
be below every return (the default -1000): rows that planning or a finished rollout valued
then always win over guesses.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from robolab.checks import check_number
from robolab.training.tabular.agents import PLANNING_AGENTS, QLearning

__all__ = ["PLANNING", "CoverageDynaQ", "TileModel", "tiles_of"]

PLANNING = ("none", "dyna")
UNKNOWN, BLOCKED = -2, -1
NEW, REVISIT, BUMP, COMPLETE = "new", "revisit", "bump", "complete"
GREEDY_SWEEPS = 25  # trajectory-sampling passes over the greedy walk after an episode


def tiles_of(n_states: int) -> int:
    """``n`` with ``n * 2**n == n_states`` (the ``visited`` observation), or ValueError."""
    n = 1
    while n * (1 << n) < n_states:
        n += 1
    if n * (1 << n) != n_states:
        raise ValueError(
            f"planning='dyna' needs GridRoom's observation='visited' (n * 2**n states); "
            f"this env has {n_states} states: set env_kwargs.observation=visited or planning=none"
        )
    return n


class TileModel:
    """What the robot has learnt of the room: tile transitions, rewards by kind, termination.

    ``next[p][a]`` is the tile action ``a`` leads to from tile ``p`` (``BLOCKED``: a bump,
    ``UNKNOWN``: not tried yet). Termination is taken to be the coverage task's (every tile
    cleaned, back on the start tile) and checked against what the env does.
    """

    def __init__(self, n: int, n_actions: int) -> None:
        self.n, self.full = n, (1 << n) - 1
        self.next = [[UNKNOWN] * n_actions for _ in range(n)]
        self.reward: dict[str, float] = {}
        self.start: int | None = None
        self.consistent = True
        self.problem = ""

    def _contradiction(self, what: str) -> None:
        if self.consistent:
            self.consistent, self.problem = False, what

    def done(self, tile: int, mask: int) -> bool:
        return tile == self.start and mask == self.full

    def learn(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        """One real step: record where ``a`` led from ``s``'s tile and its reward."""
        p, mask = divmod(s, 1 << self.n)
        p2, mask2 = divmod(s2, 1 << self.n)
        dest = BLOCKED if (p2, mask2) == (p, mask) and not terminated else p2
        if mask2 != mask | (1 << p2):
            self._contradiction(f"tile {p2} was not cleaned on arrival")
        known = self.next[p][a]
        if known not in (UNKNOWN, dest):
            self._contradiction(f"action {a} from tile {p} led to {dest}, before to {known}")
        self.next[p][a] = dest
        if terminated != self.done(p2, mask2):
            self._contradiction(
                "the episode ended where the coverage task would not, or not where it would"
            )
        kind = (
            COMPLETE
            if terminated
            else BUMP
            if dest == BLOCKED
            else REVISIT
            if (mask >> p2) & 1
            else NEW
        )
        if self.reward.setdefault(kind, float(r)) != float(r):
            self._contradiction(f"a {kind} move paid {r}, before {self.reward[kind]}")

    def simulate(self, p: int, mask: int, a: int) -> tuple[float, int, int, bool] | None:
        """``(r, p2, mask2, done)`` of action ``a``, or None where the model does not know."""
        dest = self.next[p][a]
        if dest == UNKNOWN:
            return None
        if dest == BLOCKED:
            kind, p2, mask2 = BUMP, p, mask
        else:
            p2, mask2 = dest, mask | (1 << dest)
            kind = COMPLETE if self.done(p2, mask2) else REVISIT if (mask >> dest) & 1 else NEW
        r = self.reward.get(kind)
        return None if r is None else (r, p2, mask2, kind == COMPLETE)

    def frontier_move(self, p: int, mask: int) -> int | None:
        """The first move of a shortest known path to the nearest dirty tile (over cleaned
        tiles, as GridRoom's ``frontier`` observation), or home when all are clean; None if
        the map does not show the way."""
        first: dict[int, int] = {p: -1}
        queue = [p]
        for q in queue:  # breadth-first: the queue grows while we walk it
            for move, j in enumerate(self.next[q]):
                if j < 0 or j in first:
                    continue
                first[j] = move if q == p else first[q]
                if not (mask >> j) & 1:
                    return first[j]
                queue.append(j)
        if mask == self.full and self.start in first and self.start != p:
            return first[self.start]
        return None


class CoverageDynaQ(QLearning):
    """Q-learning with Dyna planning on a learned :class:`TileModel` (see the module)."""

    algo = "q-learning"  # saved tables load and act as plain Q-learning tables

    def __init__(
        self, n_states: int, n_actions: int, *, simulated_episodes: int = 10, **kwargs: Any
    ) -> None:
        n = tiles_of(n_states)
        simulated_episodes = check_number("simulated_episodes", simulated_episodes, 0, integer=True)
        kwargs.setdefault("q_init", -1000.0)
        kwargs["sparse"] = True
        super().__init__(n_states, n_actions, **kwargs)
        self.n_tiles, self._k = n, 1 << n
        self.simulated_episodes = simulated_episodes
        self.model = TileModel(n, n_actions)
        self._valued: set[int] = set()  # rows with at least one planned or rolled-out value
        self._planned: set[int] = set()  # rows with every action planned
        self._start_state: int | None = None
        self._warned = False

    @property
    def planning(self) -> bool:
        if not self.model.consistent and not self._warned:
            self._warned = True
            warnings.warn(
                f"planning switched off: the room is not deterministic ({self.model.problem}); "
                "learning goes on as plain Q-learning on the visited mask, which is slow to "
                "learn: for push tiles or sensing errors train with "
                "env_kwargs.observation=frontier planning=none",
                RuntimeWarning,
                stacklevel=3,
            )
        return self.model.consistent

    # -- values from the model -----------------------------------------------------------
    def _value(self, s: int) -> float | None:
        """max_a Q(s, a) if planning or a rollout has valued s, else a rollout from s."""
        if s in self._valued:
            return float(self.Q.peek(s).max())
        return self._rollout(s)

    def _backup(self, s: int, a: int, target: float) -> None:
        # Deterministic model: a simulated backup is exact, and every value is the return of
        # a walk the robot can make, so the larger one is kept.
        q = self.Q.row(s)
        if s not in self._valued or target > q[a]:
            if s not in self._valued:
                q[:] = self.Q.init
            q[a] = target
        self._valued.add(s)

    def _rollout(self, s: int) -> float | None:
        """The return of the frontier rule from ``s`` in the model (None if it cannot say)."""
        model, chain = self.model, []
        p, mask = divmod(s, self._k)
        tail = 0.0
        for _ in range(self.n_tiles * self.n_tiles + self.n_tiles):
            key = p * self._k + mask
            if key in self._valued:
                tail = float(self.Q.peek(key).max())
                break
            a = model.frontier_move(p, mask)
            step = None if a is None else model.simulate(p, mask, a)
            if step is None:
                return None
            r, p, mask, done = step
            chain.append((key, a, r))
            if done:
                break
        else:
            return None
        for key, a, r in reversed(chain):
            tail += r
            self._backup(key, a, tail)
        return float(self.Q.peek(s).max())

    def plan(self, s: int) -> None:
        """Back up every action of ``s`` from a simulated step and the value where it leads."""
        if s in self._planned or not self.planning:
            return
        p, mask = divmod(s, self._k)
        if self.model.done(p, mask):
            return
        complete, bumps = True, []
        for a in range(self.n_actions):
            step = self.model.simulate(p, mask, a)
            if step is None:
                complete = False
                continue
            r, p2, mask2, done = step
            if (p2, mask2) == (p, mask):
                bumps.append((a, r))
                continue
            v = 0.0 if done else self._value(p2 * self._k + mask2)
            if v is None:
                complete = False
                continue
            self._backup(s, a, r + v)
        if s in self._valued:
            best = float(self.Q.peek(s).max())
            for a, r in bumps:
                self._backup(s, a, r + best)
        if complete and s in self._valued:
            self._planned.add(s)

    def simulate_episode(self, epsilon: float = 0.0) -> list[tuple[int, int]]:
        """One epsilon-greedy episode in the model from the start, planning every state on
        it, then backed up in reverse (Dyna's simulated experience; greedy with epsilon 0).
        Returns the walk's (state, action) pairs; it stops early where the model cannot say."""
        walk, s = [], self._start_state
        for _ in range(4 * self.n_tiles * self.n_tiles):
            self.plan(s)
            explore = epsilon > 0.0 and self.rng.random() < epsilon
            a = int(self.rng.integers(self.n_actions)) if explore else self.greedy(s)
            p, mask = divmod(s, self._k)
            step = self.model.simulate(p, mask, a)
            if step is None:
                break
            r, p2, mask2, done = step
            s2 = p2 * self._k + mask2
            walk.append((s, a, r, s2, done))
            if done:
                break
            s = s2
        for s, a, r, s2, done in reversed(walk):
            if done or s2 in self._valued:
                self._backup(s, a, r if done else r + float(self.Q.peek(s2).max()))
        return [(s, a) for s, a, *_ in walk]

    def plan_greedy_walk(self) -> None:
        """Trajectory sampling: simulate, plan and back up the greedy walk from the start
        until it is the same walk twice."""
        previous = None
        for _ in range(GREEDY_SWEEPS):
            walk = self.simulate_episode(0.0)
            if walk == previous or not walk:
                break
            previous = walk

    # -- persistence: the learnt model goes with the tables -------------------------------
    def config(self) -> dict[str, Any]:
        model = self.model
        return super().config() | {
            "planning": "dyna",
            "simulated_episodes": self.simulated_episodes,
            "model_reward": model.reward,
            "model_start": model.start,
            "model_consistent": model.consistent,
            "model_problem": model.problem,
            "start_state": self._start_state,
            "warned": self._warned,
        }

    def model_arrays(self) -> dict[str, np.ndarray]:
        return {
            "next": np.array(self.model.next, dtype=np.int64),
            "valued": np.fromiter(sorted(self._valued), dtype=np.int64),
            "planned": np.fromiter(sorted(self._planned), dtype=np.int64),
        }

    def restore_model(self, config: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        model = self.model
        model.next = arrays["next"].astype(int).tolist()
        model.reward = {k: float(v) for k, v in config["model_reward"].items()}
        model.start, model.consistent = config["model_start"], config["model_consistent"]
        model.problem = config["model_problem"]
        self._valued = set(arrays["valued"].tolist())
        self._planned = set(arrays["planned"].tolist())
        self._start_state, self._warned = config["start_state"], config["warned"]

    # -- the agent's interface -----------------------------------------------------------
    def start_episode(self, s: int) -> int:
        p = s // self._k
        if self.model.start is None:
            self.model.start = p
        elif self.model.start != p:
            self.model._contradiction(
                f"an episode started on tile {p}, before on {self.model.start}"
            )
        self._start_state = s
        self.plan(s)
        return super().start_episode(s)

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        self.model.learn(self._s, self._a, r, s2, terminated)
        if not terminated:
            self.plan(s2)  # Dyna: plan where the robot is before the real update from it
        a2 = super().observe(r, s2, terminated, truncated)
        if a2 is None and self.planning:
            epsilon = float(getattr(self.explorer, "epsilon", 0.1))
            for _ in range(self.simulated_episodes):
                self.simulate_episode(epsilon)
            self.plan_greedy_walk()
        return a2

    def update(
        self, s: int, a: int, r: float, s2: int, terminated: bool, a2: int | None = None
    ) -> float:
        """The Q-learning update; in a deterministic room with a valued target, with step
        size 1 (the backup is exact), else the configured one."""
        if self.planning and (terminated or s2 in self._valued):
            target = r if terminated else r + float(self.Q.peek(s2).max())
            before = float(self.Q.peek(s)[a]) if s in self._valued else self.Q.init
            self.N.row(s)[a] += 1
            self._backup(s, a, target)
            return target - before
        return super().update(s, a, r, s2, terminated, a2)


PLANNING_AGENTS["dyna"] = CoverageDynaQ


def make_planning_agent(config: Any, n_states: int, n_actions: int, **kwargs: Any):
    """The agent for ``config.planning`` (``"dyna"``), or ValueError naming what to change."""
    if config.planning not in PLANNING:
        raise ValueError(f"planning must be one of {', '.join(PLANNING)}, got {config.planning!r}")
    if config.algo != "q-learning":
        raise ValueError(
            f"planning='dyna' plans with the Q-learning backup; use --algo q-learning "
            f"(got {config.algo!r}) or planning=none"
        )
    return CoverageDynaQ(n_states, n_actions, **kwargs)
