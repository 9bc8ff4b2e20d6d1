"""Exploration and step-size rules for the tabular learners.

Schedules give a value per episode (epsilon, temperature, ...): :class:`Constant`,
:class:`Linear`, :class:`Exponential`. Explorers turn a row of action values into an action
and give the probabilities of each action (Expected SARSA and off-policy Monte Carlo need
them): :class:`Greedy`, :class:`EpsilonGreedy`, :class:`Softmax`, :class:`UCB`. Ties are
broken at random with the agent's seeded generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "EXPLORERS",
    "SCHEDULES",
    "STEP_SIZES",
    "UCB",
    "Constant",
    "EpsilonGreedy",
    "Exponential",
    "Greedy",
    "Linear",
    "Softmax",
    "argmax_random",
    "make_schedule",
    "step_size",
]


# -- schedules -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Constant:
    value: float

    def __call__(self, episode: int) -> float:
        return self.value


@dataclass(frozen=True)
class Linear:
    """From ``start`` to ``end`` over ``episodes`` episodes, then ``end``."""

    start: float
    end: float
    episodes: int

    def __call__(self, episode: int) -> float:
        if episode >= self.episodes:
            return self.end
        return self.start + (self.end - self.start) * episode / self.episodes


@dataclass(frozen=True)
class Exponential:
    """``end + (start - end) * decay**episode``."""

    start: float
    end: float
    decay: float

    def __call__(self, episode: int) -> float:
        return self.end + (self.start - self.end) * self.decay**episode


SCHEDULES = ("constant", "linear", "exponential")


def make_schedule(kind: str, start: float, end: float, episodes: int, decay: float):
    if kind == "constant":
        return Constant(start)
    if kind == "linear":
        return Linear(start, end, episodes)
    if kind == "exponential":
        return Exponential(start, end, decay)
    raise ValueError(f"unknown schedule {kind!r}; use one of {', '.join(SCHEDULES)}")


# -- explorers -----------------------------------------------------------------------------
def argmax_random(q: np.ndarray, rng: np.random.Generator) -> int:
    """The index of the largest value, ties broken uniformly at random."""
    best = q.max()
    ties = np.flatnonzero(q == best)
    return int(ties[0]) if len(ties) == 1 else int(rng.choice(ties))


class Greedy:
    """Always the best action (ties at random)."""

    def select(self, q: np.ndarray, n: np.ndarray, t: int, rng: np.random.Generator) -> int:
        return argmax_random(q, rng)

    def probabilities(self, q: np.ndarray, n: np.ndarray, t: int) -> np.ndarray:
        best = q == q.max()
        return best / best.sum()


class EpsilonGreedy:
    """With probability epsilon a uniformly random action, otherwise a greedy one.

    ``epsilon`` is a schedule over episodes; :meth:`set_episode` moves it on.
    """

    def __init__(self, epsilon) -> None:
        self.schedule = epsilon
        self.epsilon = float(epsilon(0))

    def set_episode(self, episode: int) -> None:
        self.epsilon = float(self.schedule(episode))

    def select(self, q: np.ndarray, n: np.ndarray, t: int, rng: np.random.Generator) -> int:
        if rng.random() < self.epsilon:
            return int(rng.integers(len(q)))
        return argmax_random(q, rng)

    def probabilities(self, q: np.ndarray, n: np.ndarray, t: int) -> np.ndarray:
        best = q == q.max()
        return self.epsilon / len(q) + (1.0 - self.epsilon) * best / best.sum()


class Softmax:
    """Boltzmann exploration: P(a) proportional to exp(Q(a) / temperature)."""

    def __init__(self, temperature) -> None:
        self.schedule = temperature
        self.temperature = float(temperature(0))

    def set_episode(self, episode: int) -> None:
        self.temperature = float(self.schedule(episode))

    def probabilities(self, q: np.ndarray, n: np.ndarray, t: int) -> np.ndarray:
        z = (q - q.max()) / max(self.temperature, 1e-12)
        p = np.exp(z)
        return p / p.sum()

    def select(self, q: np.ndarray, n: np.ndarray, t: int, rng: np.random.Generator) -> int:
        p = self.probabilities(q, n, t)
        return int(rng.choice(len(q), p=p))


class UCB:
    """Upper confidence bound: argmax Q(s, a) + c sqrt(ln t / N(s, a)); untried actions first."""

    def __init__(self, c: float = 2.0) -> None:
        self.c = c

    def select(self, q: np.ndarray, n: np.ndarray, t: int, rng: np.random.Generator) -> int:
        untried = np.flatnonzero(n == 0)
        if len(untried):
            return int(rng.choice(untried))
        return argmax_random(q + self.c * np.sqrt(math.log(max(t, 1)) / n), rng)

    def probabilities(self, q: np.ndarray, n: np.ndarray, t: int) -> np.ndarray:
        # UCB is deterministic given its counts: all mass on the action it would pick.
        if (n == 0).any():
            p = (n == 0).astype(float)
        else:
            scores = q + self.c * np.sqrt(math.log(max(t, 1)) / n)
            p = (scores == scores.max()).astype(float)
        return p / p.sum()


EXPLORERS = ("greedy", "epsilon-greedy", "softmax", "ucb")


# -- step sizes ----------------------------------------------------------------------------
STEP_SIZES = ("constant", "inverse-count")


def step_size(kind: str, alpha: float, count: float) -> float:
    """``alpha`` (constant, for non-stationary problems) or ``1 / N(s, a)`` (sample average)."""
    if kind == "constant":
        return alpha
    return 1.0 / count
