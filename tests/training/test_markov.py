"""Markov chains: the textbook's chains by hand, and policies on GridRoom against the env itself.

Every Monte Carlo check steps ``gymnasium.make("robolab/GridRoom-v0", ...)`` with the policy
the chain was built from, 10,000 episodes, seeded: the mean episode length within 3 standard
errors of the exact figure, and the length distribution by a chi-square test.
"""

from __future__ import annotations

import json
import math
import re

import gymnasium as gym
import numpy as np
import pytest

import robolab  # noqa: F401  (registers robolab/GridRoom-v0)
from robolab.cli import main
from robolab.controllers import RandomPolicy
from robolab.layouts import parse
from robolab.training.config import resolve
from robolab.training.dp import value_iteration
from robolab.training.evaluate import play
from robolab.training.markov import (
    analyze_chain,
    analyze_policy,
    communicating_classes,
    compare_episodes,
    period,
    policy_chain,
    stationary_distribution,
)
from robolab.training.policies import load_policy
from robolab.training.tabular.loop import train_tabular

UP, DOWN, LEFT, RIGHT = range(4)
EPISODES = 10_000
# The red push tile (1, 1) pushes right onto (1, 2), also when entered from (1, 2).
TINY = parse(
    """
    ####
    #R.#
    #E##
    """,
    "tiny",
)
# Seven free tiles, push tiles of three colours: small enough for the dense transition_model.
WINDY = parse(
    """
    #####
    #.Y.#
    #G.B#
    #E###
    """,
    "windy",
)
# A loop (2,1) -> (1,1) -> (1,2) -> (2,2) -> (2,1) whose last tile, green, pushes left.
LOOP = parse(
    """
    ######
    #....#
    #.G..#
    #E####
    """,
    "loop",
)


def _grid(layout, **kwargs) -> gym.Env:
    return gym.make("robolab/GridRoom-v0", layout=layout, **kwargs)


def _monte_carlo(env: gym.Env, policy, episodes: int = EPISODES) -> tuple[np.ndarray, np.ndarray]:
    episodes_ = list(play(env, policy, episodes))
    return np.array([e.steps for e in episodes_]), np.array([e.terminated for e in episodes_])


def _agrees(analysis, lengths: np.ndarray, terminated: np.ndarray) -> None:
    """Mean length within 3 standard errors; P(terminated) within 3 binomial standard errors;
    the distribution of (length, terminated) by chi-square, bins merged to >= 5 expected."""
    r = analysis.result
    n = len(lengths)
    assert abs(lengths.mean() - r.expected_length) < 3 * lengths.std(ddof=1) / math.sqrt(n)
    p = r.p_terminated
    assert abs(terminated.mean() - p) <= 3 * math.sqrt(p * (1 - p) / n) + 1e-12
    check = compare_episodes(r, lengths, terminated)
    assert check["impossible"] == 0 and abs(check["z"]) < 3
    assert check["chi2_bins"] >= 5 and check["chi2_pvalue"] > 1e-3


# -- the textbook's chains -------------------------------------------------------------------
def test_the_robot_on_the_production_line_is_accepted_eight_ninths_of_the_time() -> None:
    # Accepted -> accepted 0.9, unaccepted -> accepted 0.8: pi P = pi, sum pi = 1 gives 8/9.
    P = np.array([[0.9, 0.1], [0.8, 0.2]])
    np.testing.assert_allclose(stationary_distribution(P), [8 / 9, 1 / 9], atol=1e-12)
    r = analyze_chain(P, 0, np.zeros(2, dtype=bool))
    assert r.p_never == 1.0 and r.p_finish == 0.0 and r.transient == 0
    assert r.expected_moves == math.inf and r.expected_moves_given_finish is None
    (loop,) = r.loops
    assert loop.period == 1
    np.testing.assert_allclose(loop.stationary, [8 / 9, 1 / 9], atol=1e-12)


def _ruin(a: int, b: int) -> np.ndarray:
    """The symmetric random walk on -a .. b (states 0 .. a + b), both ends absorbing."""
    n = a + b + 1
    P = np.zeros((n, n))
    for i in range(1, n - 1):
        P[i, i - 1] = P[i, i + 1] = 0.5
    P[0, 0] = P[-1, -1] = 1.0
    return P


@pytest.mark.parametrize(("a", "b"), [(3, 5), (1, 1), (4, 4), (2, 9)])
def test_gamblers_ruin_by_its_formulas(a: int, b: int) -> None:
    P, n = _ruin(a, b), a + b + 1
    win = np.zeros(n, dtype=bool)
    win[-1] = True
    r = analyze_chain(P, a, win)
    # Reaching +b before -a: a / (a + b); the walk lasts a b moves on average, and a walk that
    # wins ((a + b)^2 - a^2) / 3 (the start is a above the losing end).
    assert r.p_finish == pytest.approx(a / (a + b), abs=1e-12)
    assert r.p_never == pytest.approx(b / (a + b), abs=1e-12)
    assert r.expected_steps_to_closed == pytest.approx(a * b, abs=1e-9)
    assert r.expected_moves == math.inf
    assert r.expected_moves_given_finish == pytest.approx(((a + b) ** 2 - a**2) / 3, abs=1e-9)
    # Both ends finishing: E T = a b, Var T = a b (a^2 + b^2 - 2) / 3.
    both = win.copy()
    both[0] = True
    r = analyze_chain(P, a, both)
    assert r.p_finish == pytest.approx(1.0) and r.p_never == 0.0 and not r.loops
    assert r.expected_moves == pytest.approx(a * b, abs=1e-9)
    assert r.std_moves**2 == pytest.approx(a * b * (a * a + b * b - 2) / 3, abs=1e-7)


def test_length_distribution_and_time_limit_by_matrix_powers() -> None:
    # A random chain of 8 states: 0 .. 5 transient, 6 terminal, 7 a trap (a loop of one).
    rng = np.random.default_rng(4)
    P = np.zeros((8, 8))
    P[:6] = rng.dirichlet(np.ones(8), size=6)
    P[6, 6] = P[7, 7] = 1.0
    terminal = np.arange(8) == 6
    r = analyze_chain(P, 2, terminal, horizon=60, time_limit=25)
    assert r.horizon == 60 and r.time_limit == 25
    # P(T = k) = P(in state 6 at k) - P(at k - 1): by dense matrix powers.
    at = np.array([np.linalg.matrix_power(P, k)[2, 6] for k in range(61)])
    np.testing.assert_allclose(r.length_pmf, np.diff(at), atol=1e-13)
    trap = np.linalg.matrix_power(P, 2000)[2, 7]
    assert r.p_never == pytest.approx(trap, abs=1e-12)
    assert r.p_finish + r.p_never == pytest.approx(1.0, abs=1e-12)
    assert r.tail == pytest.approx(1.0 - at[60], abs=1e-12)
    # With the limit: P(T <= 25), and E min(T, 25) = sum_k<25 P(T > k).
    assert r.p_terminated == pytest.approx(at[25], abs=1e-12)
    assert r.expected_length == pytest.approx(sum(1.0 - at[k] for k in range(25)), abs=1e-10)
    # The fundamental matrix, formed here for once: E[T | finish] and the loop's odds.
    T = np.arange(6)
    N = np.linalg.inv(np.eye(6) - P[np.ix_(T, T)])
    B = N @ P[np.ix_(T, [6, 7])]
    assert r.p_finish == pytest.approx(B[2, 0], abs=1e-12)
    assert r.expected_steps_to_closed == pytest.approx(N[2].sum(), abs=1e-10)
    given = (N[2] @ B[:, 0]) / B[2, 0]
    assert r.expected_moves_given_finish == pytest.approx(given, abs=1e-10)


def test_classes_and_periods() -> None:
    # 0 -> 1 <-> 2 (a 2-cycle: period 2); 3 -> 4 -> 5 -> 3 and 5 -> 4 (cycles of 3 and 2).
    P = np.zeros((6, 6))
    P[0, 1] = 1.0
    P[1, 2] = P[2, 1] = 1.0
    P[3, 4] = P[4, 5] = 1.0
    P[5, 3] = P[5, 4] = 0.5
    labels, closed = communicating_classes(P)
    assert len(set(labels.tolist())) == 3 and not closed[labels[0]]
    assert closed[labels[1]] and closed[labels[3]] and labels[1] == labels[2]
    assert period(P[np.ix_([1, 2], [1, 2])]) == 2
    assert period(P[np.ix_([3, 4, 5], [3, 4, 5])]) == 1
    np.testing.assert_allclose(stationary_distribution(P[1:3, 1:3]), [0.5, 0.5])
    # 3 -> 4 -> 5 -> {3, 4}: visits 4 and 5 twice as often as 3.
    np.testing.assert_allclose(stationary_distribution(P[3:, 3:]), [0.2, 0.4, 0.4], atol=1e-12)
    r = analyze_chain(P, 0, np.zeros(6, dtype=bool))
    assert [loop.period for loop in r.loops] == [2] and r.expected_steps_to_closed == 1.0


# -- policies on GridRoom against the env ----------------------------------------------------
def test_random_policy_on_a_windy_room_against_the_env() -> None:
    env = _grid(TINY, sensing_error=0.2, push_prob=0.5)
    analysis = analyze_policy(env, RandomPolicy(env, seed=0))
    r = analysis.result
    assert r.p_finish == pytest.approx(1.0) and r.p_never == 0.0
    assert r.time_limit == 1000 and r.tail < 1e-12  # the registered limit never binds here
    assert r.expected_length == pytest.approx(r.expected_moves, abs=1e-9)
    assert r.expected_moves == pytest.approx(100 / 3)
    lengths, terminated = _monte_carlo(env, RandomPolicy(env, seed=0))
    _agrees(analysis, lengths, terminated)
    assert abs(lengths.mean() - r.expected_moves) < 3 * r.std_moves / math.sqrt(EPISODES)
    # The same checks tell the chain of another room apart: pushes at 0.2 instead of 0.5.
    other = _grid(TINY, sensing_error=0.2, push_prob=0.2)
    lengths, terminated = _monte_carlo(other, RandomPolicy(other, seed=0), 2000)
    check = compare_episodes(r, lengths, terminated)
    assert check["z"] < -3 and check["chi2_pvalue"] < 1e-3


def _greedy_visited(env: gym.Env) -> np.ndarray:
    P, R, terminal = env.unwrapped.transition_model()
    return value_iteration(P, R, 0.99, terminal=terminal)[1]


def test_value_iteration_policy_with_pushes_and_sensing_errors_against_the_env() -> None:
    env = _grid(WINDY, observation="visited", sensing_error=0.1, push_prob=0.5)
    pi = _greedy_visited(env)

    def policy(obs: int) -> int:
        return int(pi[obs])

    analysis = analyze_policy(env, policy)
    r = analysis.result
    assert r.p_never == 0.0 and r.expected_moves > 7  # 7 tiles: at least 7 moves
    lengths, terminated = _monte_carlo(env, policy)
    _agrees(analysis, lengths, terminated)
    assert abs(lengths.mean() - r.expected_moves) < 3 * lengths.std(ddof=1) / math.sqrt(EPISODES)


def test_a_policy_that_sometimes_loops_for_ever_against_the_env() -> None:
    # The greedy policy, except on (2, 2) while (1, 2) is uncleaned: there it bumps into the
    # wall below for ever. A push from the yellow (1, 2) down onto (2, 2) leads there.
    env = _grid(WINDY, observation="visited", push_prob=0.5, max_episode_steps=40)
    raw, pi = env.unwrapped, _greedy_visited(env)

    def policy(obs: int) -> int:
        tile, cleaned = raw.decode_state(obs)[:2]
        if tile == (2, 2) and not cleaned[raw.layout.index[(1, 2)]]:
            return DOWN
        return int(pi[obs])

    analysis = analyze_policy(env, policy)
    r = analysis.result
    assert 0.05 < r.p_never < 0.95 and r.p_finish == pytest.approx(1.0 - r.p_never)
    assert r.expected_moves == math.inf and r.expected_moves_given_finish > 7
    (loop,) = r.loops
    assert loop.states.size == 1 and loop.period == 1
    assert raw.layout.free_tiles[analysis.chain.p[loop.states[0]]] == (2, 2)
    # Truncated at 40 moves: every looping episode, and none of the others.
    assert r.p_terminated == pytest.approx(r.p_finish, abs=1e-9)
    lengths, terminated = _monte_carlo(env, policy)
    _agrees(analysis, lengths, terminated)
    assert np.all(lengths[~terminated] == 40)


def test_a_looping_policy_spends_the_stationary_fractions_of_its_time() -> None:
    moves = {(3, 1): UP, (2, 1): UP, (1, 1): RIGHT, (1, 2): DOWN, (2, 2): LEFT}
    steps = 100_000
    env = _grid(LOOP, sensing_error=0.2, push_prob=0.5, max_episode_steps=steps)
    raw = env.unwrapped

    def policy(obs: int) -> int:
        return moves.get(raw.tile_of(obs), UP)

    analysis = analyze_policy(env, policy)
    r = analysis.result
    assert r.p_never == 1.0 and r.p_finish == 0.0
    (loop,) = r.loops
    tiles = [raw.layout.free_tiles[p] for p in analysis.chain.p[loop.states]]
    # By hand: the jumps visit (2,1), (1,1), (1,2) once a round and (2,2) unless pushed past
    # (1 - q); every state holds the robot 1 / (1 - e) steps, so pi = (1, 1, 1, 1 - q) / (4 - q).
    by_hand = {(2, 1): 1 / 3.5, (1, 1): 1 / 3.5, (1, 2): 1 / 3.5, (2, 2): 0.5 / 3.5}
    assert dict(zip(tiles, loop.stationary.tolist(), strict=True)) == pytest.approx(by_hand)
    # Long-run visit frequencies of one long episode in the env. Their standard error comes from
    # the chain's fundamental matrix Z = (I - P + 1 pi)^-1: sigma_j^2 = pi_j (2 Z_jj - 1 - pi_j).
    obs, _ = env.reset(seed=0)
    counts = dict.fromkeys(tiles, 0)
    for _ in range(steps):
        obs, _, terminated, _, _ = env.step(policy(obs))
        assert not terminated
        counts[raw.position()] += 1
    sub = analysis.chain.P[loop.states][:, loop.states].toarray()
    pi = loop.stationary
    Z = np.linalg.inv(np.eye(len(pi)) - sub + np.outer(np.ones(len(pi)), pi))
    sigma = np.sqrt(pi * (2 * np.diag(Z) - 1 - pi))
    freq = np.array([counts[t] for t in tiles]) / steps
    assert np.all(np.abs(freq - pi) < 4 * sigma / math.sqrt(steps))


def test_greedy_q_learning_policy_of_a_run_against_the_env(tmp_path) -> None:
    overrides = {
        "env_kwargs": {"layout": str(WINDY), "task": "coverage", "observation": "frontier"},
        "planning": "none",
        "alpha": 0.5,
        "q_init": 0.0,
        "max_episode_steps": 60,
        "eval_every": 50,
        "eval_episodes": 10,
    }
    config = resolve("robolab/GridRoom-v0", "q-learning", overrides=overrides, episodes=400)
    run = train_tabular(config, tmp_path, progress=False).run
    env, policy = load_policy(run)
    analysis = analyze_policy(env, policy)
    r = analysis.result
    assert r.time_limit == 60 and r.p_finish > 0.5
    lengths, terminated = _monte_carlo(env, policy)
    _agrees(analysis, lengths, terminated)


def test_the_chain_tracks_the_mask_only_where_it_matters() -> None:
    # Goal task, position observation: the tile is the state (the dense transition_model's).
    env = _grid("seed-maze", task="goal", sensing_error=0.1)
    chain = policy_chain(env, RandomPolicy(env, seed=0))
    raw = env.unwrapped
    assert chain.n_states == len(raw.layout.free_tiles) and set(chain.masks) == {0}
    P, _, terminal = raw.transition_model()
    order = chain.p  # chain state i is free tile p[i], the observation p[i]
    np.testing.assert_allclose(chain.P.toarray(), P.mean(axis=1)[np.ix_(order, order)])
    np.testing.assert_array_equal(chain.terminal, terminal[order])
    # Coverage: (tile, mask) pairs, as many as the visited observations it reaches.
    env = _grid(WINDY)
    chain = policy_chain(env, RandomPolicy(env, seed=0))
    assert len(set(zip(chain.p.tolist(), chain.masks, strict=True))) == chain.n_states > 7


# -- bad input -----------------------------------------------------------------------------
def test_refusals_say_what_to_do() -> None:
    env = _grid(TINY)
    with pytest.raises(ValueError, match="needs robolab/GridRoom-v0"):
        policy_chain(gym.make("robolab/CartPole-v0"), lambda obs: 0)
    with pytest.raises(ValueError, match="TransformObservation wraps this env"):
        wrapped = gym.wrappers.TransformObservation(env, lambda o: o, env.observation_space)
        policy_chain(wrapped, lambda obs: 0)
    draws = iter(range(10**6))
    with pytest.raises(ValueError, match="needs an action_probabilities"):
        policy_chain(env, lambda obs: next(draws) % 4)
    with pytest.raises(ValueError, match=r"an action in \[0, 3\], got 7"):
        policy_chain(env, lambda obs: 7)
    with pytest.raises(ValueError, match="reaches more than 10 states.*max_states"):
        policy_chain(_grid(WINDY), RandomPolicy(env, seed=0), max_states=10)
    with pytest.raises(ValueError, match=r"every row of P must sum to 1"):
        analyze_chain(np.array([[0.5, 0.4], [0.0, 1.0]]), 0, None)
    with pytest.raises(ValueError, match="terminal states must be absorbing"):
        analyze_chain(np.array([[0.5, 0.5], [0.5, 0.5]]), 0, np.array([False, True]))


# -- the command -----------------------------------------------------------------------------
def test_analyze_command_prints_one_json_object(capsys) -> None:
    argv = ["analyze", "--policy", "random", "--layout", str(TINY), "--sensing-error", "0.2"]
    assert main([*argv, "--push-prob", "0.6", "--max-episode-steps", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    env = _grid(TINY, sensing_error=0.2, push_prob=0.6, max_episode_steps=30)
    r = analyze_policy(env, RandomPolicy(env, seed=0)).result
    assert out["expected_moves"] == pytest.approx(r.expected_moves)
    assert out["expected_length"] == pytest.approx(r.expected_length)
    assert r.expected_length < r.expected_moves
    assert out["time_limit"] == 30 and len(out["length_pmf"]) == 1000 and out["loops"] == 0
    assert main([*argv, "--max-episode-steps", "5", "--horizon", "10"]) == 0
    text = capsys.readouterr().out
    assert "expected moves to finish" in text and "90% by more than 10" in text
    assert "with the time limit of 5 moves: P(terminated) = " in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--layout", "seed-room-wind", "--max-states", "1000"], "reaches more than 1000 states"),
        (["--push-prob", "2"], r"push_prob must be a number in \[0, 1\]"),
        (["--max-episode-steps", "0"], "--max-episode-steps must be >= 1"),
        (["--horizon", "0"], "horizon must be an integer >= 1"),
    ],
)
def test_analyze_command_refuses_bad_input_in_one_line(argv, message, capsys) -> None:
    assert main(["analyze", "--policy", "random", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("robolab analyze: error: ")
    assert re.search(message, err)
