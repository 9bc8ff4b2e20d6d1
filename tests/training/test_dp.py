"""Dynamic programming: hand-solved chain, linear-solve evaluation, the seed maze, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from robolab.envs.grid_room import GridRoomEnv
from robolab.planning import shortest_path
from robolab.training.dp import (
    ConvergenceError,
    bellman_residual,
    greedy_policy,
    policy_evaluation,
    policy_iteration,
    q_from_v,
    value_iteration,
)

LEFT, RIGHT = 0, 1


def chain() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States 0 1 2 in a row, then the terminal 3 (absorbing, reward 0).

    Moving left or right costs 0.1 (left from 0 bumps the wall and stays); moving right from
    2 into the terminal pays +1 instead. Optimal: always right, so with gamma = 0.9
    V*(2) = 1, V*(1) = -0.1 + 0.9 * 1 = 0.8, V*(0) = -0.1 + 0.9 * 0.8 = 0.62.
    """
    P, R = np.zeros((4, 2, 4)), np.full((4, 2), -0.1)
    for s in range(3):
        P[s, LEFT, max(s - 1, 0)] = 1.0
        P[s, RIGHT, s + 1] = 1.0
    R[2, RIGHT] = 1.0
    P[3, :, 3], R[3] = 1.0, 0.0
    return P, R, np.array([False, False, False, True])


def random_mdp(n_s: int = 6, n_a: int = 3, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.dirichlet(np.ones(n_s), size=(n_s, n_a)), rng.normal(size=(n_s, n_a))


@pytest.mark.parametrize("use_mask", [False, True])
def test_chain_by_hand(use_mask: bool) -> None:
    P, R, terminal = chain()
    mask = terminal if use_mask else None
    V, pi, info = value_iteration(P, R, 0.9, terminal=mask)
    np.testing.assert_allclose(V, [0.62, 0.8, 1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(pi, [RIGHT, RIGHT, RIGHT, 0])
    assert info["iterations"] == 4  # exact after 3 sweeps (the longest path), the 4th changes 0
    assert info["delta"] == 0.0 and info["residual"] < 1e-12
    V2, pi2, info2 = policy_iteration(P, R, 0.9, terminal=mask)
    np.testing.assert_allclose(V2, [0.62, 0.8, 1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(pi2, pi)
    assert info2["residual"] < 1e-12
    # Q by hand: left from 0 stays at 0, right from 0 goes to 1.
    Q = q_from_v(P, R, V, 0.9)
    np.testing.assert_allclose(Q[0], [-0.1 + 0.9 * 0.62, 0.62], atol=1e-12)
    np.testing.assert_allclose(Q[2], [-0.1 + 0.9 * 0.8, 1.0], atol=1e-12)


def test_chain_undiscounted() -> None:
    P, R, terminal = chain()
    V, pi, _ = value_iteration(P, R, 1.0, terminal=terminal)
    np.testing.assert_allclose(V, [0.8, 0.9, 1.0, 0.0], atol=1e-12)
    # Exact evaluation at gamma = 1 needs a proper starting policy (only all-right is one
    # here); all-left never ends.
    V2, pi2, _ = policy_iteration(P, R, 1.0, terminal=terminal, policy0=[1, 1, 1, 1])
    np.testing.assert_allclose(V2, V, atol=1e-12)
    np.testing.assert_array_equal(pi2, pi)
    with pytest.raises(ValueError, match=r"never leads from state 0 \(3 states in all\)"):
        policy_iteration(P, R, 1.0, terminal=terminal)


def test_terminal_mask_pins_v_to_zero() -> None:
    # A terminal state that (wrongly) pays 5 a step: the mask overrides what P and R say.
    P, R, terminal = chain()
    R[3] = 5.0
    right = [1, 1, 1, 0]
    for method in ("iterative", "exact"):
        V = policy_evaluation(P, R, right, 0.9, 1e-12, terminal=terminal, method=method)
        np.testing.assert_allclose(V, [0.62, 0.8, 1.0, 0.0], atol=1e-10)
        unpinned = policy_evaluation(P, R, right, 0.9, 1e-12, method=method)
        assert unpinned[3] == pytest.approx(5.0 / (1 - 0.9), abs=1e-9)
    V, _, _ = value_iteration(P, R, 0.9, terminal=terminal)
    np.testing.assert_allclose(V, [0.62, 0.8, 1.0, 0.0], atol=1e-12)


def test_policy_evaluation_matches_the_linear_solve() -> None:
    P, R = random_mdp()
    rng = np.random.default_rng(1)
    gamma = 0.9
    deterministic = rng.integers(3, size=6)
    stochastic = rng.dirichlet(np.ones(3), size=6)
    for policy in (deterministic, stochastic):
        pi = np.eye(3)[policy] if policy.ndim == 1 else policy
        P_pi = np.einsum("sa,sat->st", pi, P)
        R_pi = (pi * R).sum(axis=1)
        expected = np.linalg.solve(np.eye(6) - gamma * P_pi, R_pi)
        V = policy_evaluation(P, R, policy, gamma, tol=1e-12)
        np.testing.assert_allclose(V, expected, atol=1e-10)
        exact = policy_evaluation(P, R, policy, gamma, method="exact")
        np.testing.assert_allclose(exact, expected, atol=1e-12)
    # A one-hot (S, A) matrix is the same policy as its int array.
    one_hot = np.eye(3)[deterministic]
    np.testing.assert_allclose(
        policy_evaluation(P, R, one_hot, gamma, 1e-12),
        policy_evaluation(P, R, deterministic, gamma, 1e-12),
        atol=1e-13,
    )


def test_value_and_policy_iteration_agree_on_a_random_mdp() -> None:
    P, R = random_mdp(n_s=12, n_a=4, seed=5)
    V, pi, info = value_iteration(P, R, 0.95, tol=1e-10)
    V2, pi2, info2 = policy_iteration(P, R, 0.95)
    np.testing.assert_array_equal(pi, pi2)
    np.testing.assert_allclose(V, V2, atol=info["error_bound"] + 1e-12)
    assert info["error_bound"] < 1e-8
    assert bellman_residual(P, R, V2, 0.95) < 1e-12
    # V2 is the value of pi2 and satisfies the optimality equation: no action is better.
    Q = q_from_v(P, R, V2, 0.95)
    np.testing.assert_allclose(Q.max(axis=1), V2, atol=1e-12)


def test_ties_go_to_the_lowest_action() -> None:
    # State 0: action 0 pays 0, actions 1 and 2 pay 1; all end in the terminal state 1.
    P = np.zeros((2, 3, 2))
    P[:, :, 1] = 1.0
    R = np.array([[0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    assert value_iteration(P, R, 0.9)[1].tolist() == [1, 0]
    assert policy_iteration(P, R, 0.9, policy0=[2, 2])[1].tolist() == [1, 0]
    Q = np.array([[1.0, 1.0 + 1e-12, 0.0]])
    assert greedy_policy(Q).tolist() == [1]
    assert greedy_policy(Q, tie_tol=1e-9).tolist() == [0]


def test_seed_maze_greedy_policy_walks_a_shortest_path() -> None:
    env = GridRoomEnv(layout="seed-maze", task="goal")
    lay = env.layout
    P, R, terminal = env.transition_model()
    gamma = 0.95
    V, pi, info = value_iteration(P, R, gamma, terminal=terminal)
    V2, pi2, _ = policy_iteration(P, R, gamma, terminal=terminal)
    np.testing.assert_array_equal(pi2, pi)
    np.testing.assert_allclose(V2, V, atol=1e-10)
    assert info["residual"] < 1e-10

    # Walk the env with the greedy policy from the entrance.
    shortest = len(shortest_path(lay, lay.entrance, lay.exit)) - 1
    assert shortest == 18
    obs, _ = env.reset(seed=0)
    terminated, info = False, {"moves": 0}
    while not terminated and info["moves"] < 100:
        obs, _, terminated, _, info = env.step(int(pi[obs]))
    assert terminated and info["moves"] == shortest
    # V at the entrance by hand: 17 moves of -0.05, then +1 for the move onto the exit.
    start = env.encode_state(lay.entrance)
    by_hand = sum(-0.05 * gamma**k for k in range(shortest - 1)) + gamma ** (shortest - 1)
    assert V[start] == pytest.approx(by_hand, abs=1e-12)

    # From every free tile the policy's path is as short as breadth-first search says.
    dist = lay.distances_from(lay.exit)
    for tile in lay.free_tiles:
        s, steps = env.encode_state(tile), 0
        while not terminal[s]:
            s = int(np.argmax(P[s, pi[s]]))
            steps += 1
        assert steps == dist[tile], tile


def test_convergence_error_when_out_of_iterations() -> None:
    P, R, _ = chain()
    with pytest.raises(ConvergenceError, match="max_iterations"):
        value_iteration(P, R, 0.9, max_iterations=2)
    Pr, Rr = random_mdp()
    with pytest.raises(ConvergenceError, match="max_iterations"):
        policy_evaluation(Pr, Rr, np.zeros(6, dtype=int), 0.99, max_iterations=10)


def _bad_rows() -> tuple[np.ndarray, np.ndarray]:
    P, R, _ = chain()
    P[1, RIGHT, 2] = 0.9
    return P, R


def _negative() -> tuple[np.ndarray, np.ndarray]:
    P, R, _ = chain()
    P[0, LEFT, 0], P[0, LEFT, 1] = 1.5, -0.5
    return P, R


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.full((3, 2, 4), 0.25), np.zeros((3, 2))), r"shape \(S, A, S\)"),
        ((np.full((3, 3), 1 / 3), np.zeros((3, 3))), r"shape \(S, A, S\)"),
        ((chain()[0], np.zeros((4, 3))), r"R must have shape \(S, A\) = \(4, 2\)"),
        (_bad_rows(), r"sum to 1, got sum\(P\[1, 1, :\]\) = 0.9"),
        (_negative(), r"non-negative, got P\[0, 0, 1\] = -0.5"),
        ((np.zeros((4, 2, 4)), chain()[1]), "sum to 1"),
        ((chain()[0], np.full((4, 2), np.nan)), "finite"),
    ],
)
def test_bad_mdp_raises(args: tuple, match: str) -> None:
    P, R = args
    with pytest.raises(ValueError, match=match):
        value_iteration(P, R, 0.9)
    with pytest.raises(ValueError, match=match):
        policy_iteration(P, R, 0.9)
    with pytest.raises(ValueError, match=match):
        q_from_v(P, R, np.zeros(P.shape[0]), 0.9)


@pytest.mark.parametrize("gamma", [1.5, -0.1, float("nan"), True, "0.9"])
def test_gamma_outside_0_1_raises(gamma) -> None:
    P, R, _ = chain()
    for call in (
        lambda: value_iteration(P, R, gamma),
        lambda: policy_iteration(P, R, gamma),
        lambda: policy_evaluation(P, R, [1, 1, 1, 0], gamma),
        lambda: q_from_v(P, R, np.zeros(4), gamma),
    ):
        with pytest.raises(ValueError, match=r"gamma must be a number in \[0, 1\]"):
            call()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"policy": [0, 1, 2, 0]}, r"in \[0, 1\], got policy\[2\] = 2"),
        ({"policy": np.zeros(4)}, "int array"),
        ({"policy": [0, 1]}, "shape"),
        ({"policy": np.full((4, 2), 0.6)}, "sum to 1"),
        ({"tol": 0.0}, "tol must be"),
        ({"terminal": [0, 0, 0, 1]}, "bool array"),
        ({"method": "direct"}, "method"),
    ],
)
def test_bad_policy_evaluation_arguments_raise(kwargs: dict, match: str) -> None:
    P, R, _ = chain()
    args = {"policy": [1, 1, 1, 0], "gamma": 0.9} | kwargs
    with pytest.raises(ValueError, match=match):
        policy_evaluation(P, R, **args)
