"""Tabular learners: Q-learning, SARSA, Expected SARSA, n-step SARSA, Monte Carlo control,
and TD / n-step TD / Monte Carlo prediction of a given policy's state values.

Every control agent has the same small interface::

    a = agent.start_episode(s)             # first action, by the behaviour policy
    a = agent.observe(r, s2, terminated, truncated)   # learn from the step; next action (None at the end)
    agent.greedy(s), agent.greedy_policy()
    agent.update(s, a, r, s2, terminated, a2)         # one TD update (TD agents), returns the TD error
    agent.learn_episode(states, actions, rewards, ...)  # one episode (Monte Carlo agents)
    agent.save("q_table.npz"); TabularAgent.load("q_table.npz")

Q-values live in a dense ``(n_states, n_actions)`` array, or, for state spaces too large to
allocate (GridRoom's visited-mask observation), in a dictionary of rows created on first
visit; both behave the same. Symbols as in the textbook: ``Q``, ``N`` (visit counts),
``alpha`` (step size), ``gamma`` (discount), ``G`` (return), ``W``/``C`` (importance weights).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from robolab.checks import check_number
from robolab.fileio import atomic_path
from robolab.training.tabular.exploration import EpsilonGreedy, Greedy, step_size

DENSE_LIMIT = 5_000_000  # more table entries than this and Q is stored sparsely


class QTable:
    """Q(s, a) as a dense array or, for huge state spaces, a dict of rows (``init`` elsewhere)."""

    def __init__(
        self, n_states: int, n_actions: int, init: float = 0.0, sparse: bool | None = None
    ) -> None:
        n_states, n_actions = int(n_states), int(n_actions)
        if sparse is None:
            sparse = n_states * n_actions > DENSE_LIMIT
        self.n_states, self.n_actions = n_states, n_actions
        self.init, self.sparse = float(init), bool(sparse)
        self._dense = None if sparse else np.full((n_states, n_actions), float(init))
        self._rows: dict[int, np.ndarray] = {}

    def row(self, s: int) -> np.ndarray:
        """A writable view of Q(s, .)."""
        if self._dense is not None:
            return self._dense[s]
        row = self._rows.get(s)
        if row is None:
            if not 0 <= s < self.n_states:
                raise IndexError(f"state {s} outside [0, {self.n_states})")
            row = self._rows[s] = np.full(self.n_actions, self.init)
        return row

    def peek(self, s: int) -> np.ndarray:
        """Q(s, .) without creating a row (sparse tables)."""
        if self._dense is not None:
            return self._dense[s]
        return self._rows.get(s, np.full(self.n_actions, self.init))

    @property
    def visited(self) -> int:
        return len(self._rows) if self.sparse else self.n_states

    def to_arrays(self) -> dict[str, np.ndarray]:
        if self._dense is not None:
            return {"values": self._dense}
        keys = np.fromiter(self._rows, dtype=np.int64, count=len(self._rows))
        values = np.array([self._rows[k] for k in keys]).reshape(len(keys), self.n_actions)
        return {"keys": keys, "values": values}

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        if "keys" in arrays:
            self._rows = {
                int(k): v.copy() for k, v in zip(arrays["keys"], arrays["values"], strict=True)
            }
        else:
            assert self._dense is not None
            self._dense[:] = arrays["values"]


# planning name -> the agent class that plans so; each registers itself when defined
# (robolab.training.tabular's __init__ imports every agent module, so a saved agent of any
# kind loads with TabularAgent.load).
PLANNING_AGENTS: dict[str, type[TabularAgent]] = {}


class TabularAgent:
    """Shared machinery; subclasses define how a step or an episode updates Q."""

    algo = "tabular"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        gamma: float = 0.99,
        alpha: float = 0.1,
        step_size_rule: str = "constant",
        explorer: Any = None,
        q_init: float = 0.0,
        seed: int | None = None,
        sparse: bool | None = None,
    ) -> None:
        if n_states < 1 or n_actions < 1:
            raise ValueError(f"need at least one state and one action, got {n_states}, {n_actions}")
        gamma = check_number("gamma", gamma, 0.0, 1.0)
        alpha = check_number("alpha", alpha, 0.0, 1.0, low_open=True)
        q_init = check_number("q_init", q_init)
        if step_size_rule not in ("constant", "inverse-count"):
            raise ValueError(
                f"step_size_rule must be 'constant' or 'inverse-count', got {step_size_rule!r}"
            )
        self.n_states, self.n_actions = int(n_states), int(n_actions)
        self.gamma, self.alpha, self.step_size_rule = float(gamma), float(alpha), step_size_rule
        self.explorer = explorer if explorer is not None else EpsilonGreedy(lambda e: 0.1)
        self.Q = QTable(n_states, n_actions, q_init, sparse)
        self.N = QTable(n_states, n_actions, 0.0, self.Q.sparse)
        self.rng = np.random.default_rng(seed)
        self.t = 0  # steps taken
        self.episode = 0  # episodes finished
        self._s: int | None = None
        self._a: int | None = None

    # -- acting --------------------------------------------------------------------------
    def act(self, s: int) -> int:
        """An action of the behaviour policy (explores)."""
        return self.explorer.select(self.Q.row(s), self.N.row(s), self.t, self.rng)

    def greedy(self, s: int) -> int:
        """The greedy action (lowest index among ties, so evaluation is deterministic)."""
        return int(np.argmax(self.Q.peek(s)))

    def greedy_policy(self) -> np.ndarray:
        """The greedy action of every state (dense tables only)."""
        if self.Q.sparse:
            raise ValueError("greedy_policy() needs a dense table; call greedy(s) per state")
        return np.argmax(self.Q.to_arrays()["values"], axis=1)

    def _alpha(self, s: int, a: int) -> float:
        n = self.N.row(s)
        n[a] += 1
        return step_size(self.step_size_rule, self.alpha, n[a])

    # -- episodes ------------------------------------------------------------------------
    def start_episode(self, s: int) -> int:
        self._s, self._a = s, self.act(s)
        return self._a

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        """Learn from the step (s, a) -> (r, s2); return the next action, or None at the end."""
        raise NotImplementedError

    def _finish(self) -> None:
        self.episode += 1
        if hasattr(self.explorer, "set_episode"):
            self.explorer.set_episode(self.episode)

    # -- persistence ---------------------------------------------------------------------
    def config(self) -> dict[str, Any]:
        return {
            "algo": self.algo,
            "n_states": self.n_states,
            "n_actions": self.n_actions,
            "gamma": self.gamma,
            "alpha": self.alpha,
            "step_size_rule": self.step_size_rule,
            "q_init": self.Q.init,
            "sparse": self.Q.sparse,
            "episode": self.episode,
            "t": self.t,
        }

    def model_arrays(self) -> dict[str, np.ndarray]:
        """What the agent has learnt beyond its tables (a planning agent's model); saved and
        loaded with them so that a resumed run goes on exactly."""
        return {}

    def restore_model(self, config: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`model_arrays` and the model's settings in :meth:`config`."""

    def tables(self) -> dict[str, QTable]:
        """The tables that make up what the agent has learnt, by file prefix."""
        return {"q": self.Q, "n": self.N}

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """Write the tables, the settings and the random state to ``path`` (.npz), atomically.

        ``extra`` (JSON-serialisable) is kept beside them; :func:`read_extra` returns it.
        """
        arrays = {
            f"{prefix}_{k}": v
            for prefix, table in self.tables().items()
            for k, v in table.to_arrays().items()
        }
        arrays |= {f"model_{k}": v for k, v in self.model_arrays().items()}
        config = self.config() | {"rng": self.rng.bit_generator.state}
        with atomic_path(Path(path)) as tmp:
            np.savez_compressed(
                tmp,
                config=np.array(json.dumps(config)),
                extra=np.array(json.dumps(extra or {})),
                **arrays,
            )

    @classmethod
    def load(cls, path: str | Path, **kwargs: Any) -> TabularAgent:
        """An agent with the tables of ``path``; ``kwargs`` override settings (e.g. explorer).

        The agent's random state is the saved one, so training can go on exactly as it would
        have. An unreadable file is a ValueError that names it.
        """
        config, arrays, _ = _read(path)
        agent_cls = ALGORITHMS.get(config["algo"], cls)
        options = {k: config[k] for k in ("gamma", "alpha", "step_size_rule", "q_init", "sparse")}
        if config["algo"] == "n-step-sarsa":
            options["n"] = config["n"]
        planning = config.get("planning")
        if planning is not None:
            if planning not in PLANNING_AGENTS:
                raise ValueError(
                    f"{path} was saved by a {planning!r} planning agent, which this robolab "
                    f"does not have ({', '.join(PLANNING_AGENTS) or 'none'})"
                )
            agent_cls = PLANNING_AGENTS[planning]
            options["simulated_episodes"] = config["simulated_episodes"]
        options.update(kwargs)
        agent = agent_cls(config["n_states"], config["n_actions"], **options)
        try:
            for prefix, table in agent.tables().items():
                part = {k[len(prefix) + 1 :]: v for k, v in arrays.items() if k.startswith(prefix + "_")}
                if part:
                    table.load_arrays(part)
            agent.restore_model(
                config, {k[len("model_") :]: v for k, v in arrays.items() if k.startswith("model_")}
            )
            if "rng" in config:
                agent.rng.bit_generator.state = config["rng"]
        except (ValueError, KeyError, TypeError, AssertionError) as err:
            raise ValueError(f"{path} does not hold a consistent Q-table ({err}); retrain") from err
        agent.episode, agent.t = config["episode"], config["t"]
        if hasattr(agent.explorer, "set_episode"):
            agent.explorer.set_episode(agent.episode)
        return agent


def _read(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """``(config, arrays, extra)`` of a saved agent, or a ValueError naming the file."""
    if Path(path).is_file() and not zipfile.is_zipfile(path):
        # np.load would take it for a pickle and say so, which misleads
        raise ValueError(
            f"{path} is not a readable Q-table: robolab writes a table as a .npz (zip) archive "
            "and this file is not one (empty, truncated, damaged or another kind of file); "
            "retrain, resume the run from its checkpoint, or give the run directory"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as err:
        raise _unreadable(path, err) from err
    if "config" not in arrays:
        raise ValueError(
            f"{path} is a .npz archive but not a robolab Q-table (it holds "
            f"{', '.join(sorted(arrays)) or 'nothing'}, and no config); give a run directory "
            "or its q_table.npz"
        )
    try:
        config = json.loads(str(arrays.pop("config")))
        extra = json.loads(str(arrays.pop("extra"))) if "extra" in arrays else {}
        for key in ("algo", "n_states", "n_actions", "episode", "t"):
            config[key]  # noqa: B018 - a missing key is a damaged file
    except (ValueError, KeyError, TypeError) as err:
        raise _unreadable(path, err) from err
    return config, arrays, extra


def _unreadable(path: str | Path, err: BaseException) -> ValueError:
    return ValueError(
        f"{path} is not a readable Q-table (empty, truncated or not written by robolab: "
        f"{type(err).__name__}: {err}); retrain, or resume the run from its checkpoint"
    )


def read_extra(path: str | Path) -> dict[str, Any]:
    """The ``extra`` mapping saved with an agent (empty if none)."""
    return _read(path)[2]


class TDAgent(TabularAgent):
    """One-step TD control: Q(s,a) <- Q(s,a) + alpha [target - Q(s,a)]; subclasses give the target."""

    def _target(self, r: float, s2: int, terminated: bool, a2: int | None) -> float:
        raise NotImplementedError

    def update(
        self, s: int, a: int, r: float, s2: int, terminated: bool, a2: int | None = None
    ) -> float:
        """One TD update of Q(s, a); returns the TD error."""
        q = self.Q.row(s)
        delta = self._target(r, s2, terminated, a2) - q[a]
        q[a] += self._alpha(s, a) * delta
        return delta


class QLearning(TDAgent):
    """Off-policy TD control: target r + gamma max_a' Q(s', a')."""

    algo = "q-learning"

    def _target(self, r: float, s2: int, terminated: bool, a2: int | None) -> float:
        # no future after a terminal state
        return r if terminated else r + self.gamma * float(self.Q.peek(s2).max())

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        self.update(self._s, self._a, r, s2, terminated)
        self.t += 1
        if terminated or truncated:
            self._finish()
            return None
        self._s, self._a = s2, self.act(s2)
        return self._a


class Sarsa(TDAgent):
    """On-policy TD control: target r + gamma Q(s', a') with a' from the behaviour policy."""

    algo = "sarsa"

    def _target(self, r: float, s2: int, terminated: bool, a2: int | None) -> float:
        if terminated:
            return r
        if a2 is None:
            raise ValueError("SARSA needs the next action a2 for a non-terminal step")
        return r + self.gamma * float(self.Q.peek(s2)[a2])

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        self.t += 1
        if terminated:
            self.update(self._s, self._a, r, s2, True)
            self._finish()
            return None
        a2 = self.act(s2)
        self.update(self._s, self._a, r, s2, False, a2)
        if truncated:  # bootstrapped from Q(s', a'), but the episode stops here
            self._finish()
            return None
        self._s, self._a = s2, a2
        return a2


class ExpectedSarsa(TDAgent):
    """TD control on the expectation: target ``r + gamma sum_a' pi(a'|s') Q(s', a')``."""

    algo = "expected-sarsa"

    def _target(self, r: float, s2: int, terminated: bool, a2: int | None) -> float:
        if terminated:
            return r
        q2 = self.Q.peek(s2)
        pi = self.explorer.probabilities(q2, self.N.peek(s2), self.t)
        return r + self.gamma * float(pi @ q2)

    observe = QLearning.observe


class NStepSarsa(TabularAgent):
    """n-step SARSA (Sutton and Barto, section 7.2): G = sum of n rewards + gamma^n Q(S_t+n, A_t+n)."""

    algo = "n-step-sarsa"

    def __init__(self, n_states: int, n_actions: int, *, n: int = 4, **kwargs: Any) -> None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        super().__init__(n_states, n_actions, **kwargs)
        self.n = n
        self._states: list[int] = []
        self._actions: list[int] = []
        self._rewards: list[float] = []

    def config(self) -> dict[str, Any]:
        return super().config() | {"n": self.n}

    def _update_from(self, tau: int, end: int, bootstrap: float) -> None:
        """Update Q(S_tau, A_tau) from rewards R_tau+1 .. R_end and a bootstrap value."""
        G = 0.0
        for i in range(end - 1, tau - 1, -1):
            G = self._rewards[i] + self.gamma * G
        # G += gamma^(end - tau) * Q(S_end, A_end) unless the episode ended before
        G += self.gamma ** (end - tau) * bootstrap
        s, a = self._states[tau], self._actions[tau]
        q = self.Q.row(s)
        q[a] += self._alpha(s, a) * (G - q[a])

    def start_episode(self, s: int) -> int:
        a = super().start_episode(s)
        self._states, self._actions, self._rewards = [s], [a], []
        return a

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        self.t += 1
        self._rewards.append(r)
        t = len(self._rewards)  # time index of s2
        n = self.n
        if terminated or truncated:
            a2 = None if terminated else self.act(s2)
            tail = 0.0 if terminated else float(self.Q.peek(s2)[a2])
            self._states.append(s2)
            self._actions.append(a2 if a2 is not None else -1)
            for tau in range(max(0, t - n), t):
                self._update_from(tau, t, tail)
            self._finish()
            return None
        a2 = self.act(s2)
        self._states.append(s2)
        self._actions.append(a2)
        tau = t - n
        if tau >= 0:
            self._update_from(tau, t, float(self.Q.peek(s2)[a2]))
        self._s, self._a = s2, a2
        return a2


class MonteCarloControl(TabularAgent):
    """On-policy first-visit Monte Carlo control with an epsilon-soft policy.

    After each episode, every (s, a) first visited at time t moves towards the return
    G_t = R_t+1 + gamma R_t+2 + ...: by 1/N(s, a) (sample average, the default) or alpha.
    """

    algo = "mc"

    def __init__(self, n_states: int, n_actions: int, **kwargs: Any) -> None:
        kwargs.setdefault("step_size_rule", "inverse-count")
        super().__init__(n_states, n_actions, **kwargs)
        self._episode: list[tuple[int, int, float]] = []

    def start_episode(self, s: int) -> int:
        self._episode = []
        return super().start_episode(s)

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        self.t += 1
        self._episode.append((self._s, self._a, r))
        if terminated or truncated:
            states, actions, rewards = zip(*self._episode, strict=True)
            self.learn_episode(list(states), list(actions), list(rewards))
            self._finish()
            return None
        self._s, self._a = s2, self.act(s2)
        return self._a

    def learn_episode(self, states: list[int], actions: list[int], rewards: list[float]) -> None:
        first = {}
        for t, sa in enumerate(zip(states, actions, strict=True)):
            first.setdefault(sa, t)
        G = 0.0
        for t in range(len(rewards) - 1, -1, -1):
            # G_t = R_t+1 + gamma G_t+1
            G = rewards[t] + self.gamma * G
            s, a = states[t], actions[t]
            if first[(s, a)] == t:
                q = self.Q.row(s)
                q[a] += self._alpha(s, a) * (G - q[a])


class OffPolicyMonteCarlo(TabularAgent):
    """Off-policy Monte Carlo control with weighted importance sampling (Sutton and Barto 5.7).

    Behaviour: the explorer (epsilon-greedy by default); target: greedy in Q. Backwards over
    the episode: ``C(s,a) += W``; ``Q(s,a) += W / C(s,a) (G - Q(s,a))``; stop where the action
    was not greedy; ``W *= 1 / b(a|s)``.
    """

    algo = "mc-off-policy"

    def __init__(self, n_states: int, n_actions: int, **kwargs: Any) -> None:
        super().__init__(n_states, n_actions, **kwargs)
        self.C = QTable(n_states, n_actions, 0.0, self.Q.sparse)
        self._episode: list[tuple[int, int, float, float]] = []

    def tables(self) -> dict[str, QTable]:
        return super().tables() | {"c": self.C}

    def start_episode(self, s: int) -> int:
        self._episode = []
        return super().start_episode(s)

    def act(self, s: int) -> int:
        a = super().act(s)
        self._b = float(self.explorer.probabilities(self.Q.peek(s), self.N.peek(s), self.t)[a])
        return a

    def observe(self, r: float, s2: int, terminated: bool, truncated: bool) -> int | None:
        self.t += 1
        self._episode.append((self._s, self._a, r, self._b))
        if terminated or truncated:
            s, a, rw, b = zip(*self._episode, strict=True)
            self.learn_episode(list(s), list(a), list(rw), list(b))
            self._finish()
            return None
        self._s, self._a = s2, self.act(s2)
        return self._a

    def learn_episode(
        self, states: list[int], actions: list[int], rewards: list[float], behaviour: list[float]
    ) -> None:
        """``behaviour[t]`` is b(A_t | S_t), the probability the behaviour policy chose A_t."""
        G, W = 0.0, 1.0
        for t in range(len(rewards) - 1, -1, -1):
            G = rewards[t] + self.gamma * G
            s, a = states[t], actions[t]
            c = self.C.row(s)
            c[a] += W
            q = self.Q.row(s)
            # Q(s,a) <- Q(s,a) + W / C(s,a) [G - Q(s,a)]
            q[a] += W / c[a] * (G - q[a])
            self.N.row(s)[a] += 1
            if a != int(np.argmax(q)):
                break
            W /= behaviour[t]


class GreedyTabularPolicy:
    """The greedy policy of a Q-table: ``argmax_a Q(s, a)`` (lowest index among ties)."""

    def __init__(self, agent: TabularAgent) -> None:
        self.agent = agent

    def __call__(self, obs: Any) -> int:
        return self.agent.greedy(int(obs))


ALGORITHMS: dict[str, type[TabularAgent]] = {
    cls.algo: cls
    for cls in (QLearning, Sarsa, ExpectedSarsa, NStepSarsa, MonteCarloControl, OffPolicyMonteCarlo)
}


def make_agent(algo: str, n_states: int, n_actions: int, **kwargs: Any) -> TabularAgent:
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown tabular algorithm {algo!r}; use one of {', '.join(ALGORITHMS)}")
    return ALGORITHMS[algo](n_states, n_actions, **kwargs)


# -- prediction of a given policy's state values ----------------------------------------------
def td_prediction(
    episodes: list[tuple[list[int], list[float]]],
    n_states: int,
    *,
    n: int = 1,
    alpha: float = 0.1,
    gamma: float = 1.0,
    V: np.ndarray | None = None,
    terminal_last: bool = True,
) -> np.ndarray:
    """n-step TD prediction (TD(0) for n = 1) over recorded episodes.

    Each episode is ``(states, rewards)`` with ``len(states) == len(rewards) + 1``: S_0..S_T
    and R_1..R_T. With ``terminal_last`` the last state is terminal (value 0).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    V = np.zeros(n_states) if V is None else V
    for states, rewards in episodes:
        T = len(rewards)
        for tau in range(T):
            end = min(tau + n, T)
            # G = R_tau+1 + gamma R_tau+2 + ... + gamma^(end-tau-1) R_end (+ gamma^n V(S_tau+n))
            G = 0.0
            for i in range(end - 1, tau - 1, -1):
                G = rewards[i] + gamma * G
            if end < T or not terminal_last:
                G += gamma ** (end - tau) * V[states[end]]
            V[states[tau]] += alpha * (G - V[states[tau]])
    return V


def mc_prediction(
    episodes: list[tuple[list[int], list[float]]], n_states: int, *, gamma: float = 1.0
) -> np.ndarray:
    """First-visit Monte Carlo prediction: V(s) is the average of first-visit returns."""
    total, count = np.zeros(n_states), np.zeros(n_states)
    for states, rewards in episodes:
        first: dict[int, int] = {}
        for t, s in enumerate(states[:-1]):
            first.setdefault(s, t)
        G = 0.0
        for t in range(len(rewards) - 1, -1, -1):
            G = rewards[t] + gamma * G
            if first[states[t]] == t:
                total[states[t]] += G
                count[states[t]] += 1
    return np.divide(total, count, out=np.zeros(n_states), where=count > 0)


def off_policy_mc_prediction(
    episodes: list[tuple[list[int], list[int], list[float]]],
    target: np.ndarray,
    behaviour: np.ndarray,
    n_states: int,
    *,
    gamma: float = 1.0,
    weighted: bool = True,
) -> np.ndarray:
    """V_pi from episodes of behaviour policy b, by ordinary or weighted importance sampling.

    ``target`` and ``behaviour`` are (n_states, n_actions) action probabilities. Every-visit:
    rho_t = prod_k pi(A_k|S_k) / b(A_k|S_k) over k >= t; ordinary: V = sum rho G / n;
    weighted: V = sum rho G / sum rho.
    """
    num, den = np.zeros(n_states), np.zeros(n_states)
    for states, actions, rewards in episodes:
        G, rho = 0.0, 1.0
        for t in range(len(rewards) - 1, -1, -1):
            s, a = states[t], actions[t]
            G = rewards[t] + gamma * G
            rho *= target[s, a] / behaviour[s, a]
            num[s] += rho * G
            den[s] += rho if weighted else 1.0
    return np.divide(num, den, out=np.zeros(n_states), where=den > 0)


__all__ = [
    "ALGORITHMS",
    "GreedyTabularPolicy",
    "PLANNING_AGENTS",
    "ExpectedSarsa",
    "Greedy",
    "MonteCarloControl",
    "NStepSarsa",
    "OffPolicyMonteCarlo",
    "QLearning",
    "QTable",
    "Sarsa",
    "TabularAgent",
    "make_agent",
    "mc_prediction",
    "off_policy_mc_prediction",
    "read_extra",
    "td_prediction",
]
