"""The tabular learners: update rules on hand-computed transitions, and convergence to DP."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import robolab  # noqa: F401
from robolab.layouts import parse
from robolab.training.dp import policy_evaluation, value_iteration
from robolab.training.tabular.agents import (
    ExpectedSarsa,
    MonteCarloControl,
    NStepSarsa,
    OffPolicyMonteCarlo,
    QLearning,
    Sarsa,
    TabularAgent,
    make_agent,
    mc_prediction,
    off_policy_mc_prediction,
    td_prediction,
)
from robolab.training.tabular.exploration import (
    UCB,
    Constant,
    EpsilonGreedy,
    Exponential,
    Greedy,
    Linear,
    Softmax,
    argmax_random,
)

CORRIDOR = parse("#E....O#")  # 6 free tiles in a row; the exit at the east end


def _agent(cls, **kwargs):
    kwargs.setdefault("explorer", EpsilonGreedy(Constant(0.0)))
    return cls(3, 2, gamma=0.9, alpha=0.5, seed=0, **kwargs)


def test_q_learning_update_by_hand() -> None:
    agent = _agent(QLearning)
    agent.Q.row(1)[:] = [2.0, 4.0]
    delta = agent.update(0, 1, 1.0, 1, False)
    # target = 1 + 0.9 * max(2, 4) = 4.6; Q = 0 + 0.5 * 4.6
    assert delta == pytest.approx(4.6)
    assert agent.Q.row(0)[1] == pytest.approx(2.3)
    agent.update(0, 1, 1.0, 1, True)  # terminal: target = 1
    assert agent.Q.row(0)[1] == pytest.approx(2.3 + 0.5 * (1.0 - 2.3))


def test_sarsa_update_by_hand() -> None:
    agent = _agent(Sarsa)
    agent.Q.row(1)[:] = [2.0, 4.0]
    agent.update(0, 0, 1.0, 1, False, a2=0)
    # target = 1 + 0.9 * Q(1, 0) = 2.8
    assert agent.Q.row(0)[0] == pytest.approx(1.4)
    with pytest.raises(ValueError, match="next action"):
        agent.update(0, 0, 1.0, 1, False)


def test_expected_sarsa_update_by_hand() -> None:
    agent = _agent(ExpectedSarsa, explorer=EpsilonGreedy(Constant(0.2)))
    agent.Q.row(1)[:] = [2.0, 4.0]
    agent.update(0, 0, 1.0, 1, False)
    # pi(.|1) = [0.1, 0.9]; E[Q] = 0.2 + 3.6 = 3.8; target = 1 + 0.9 * 3.8 = 4.42
    assert agent.Q.row(0)[0] == pytest.approx(0.5 * 4.42)


def test_n_step_sarsa_by_hand() -> None:
    agent = NStepSarsa(4, 1, n=2, gamma=0.5, alpha=1.0, explorer=Greedy(), seed=0)
    agent.Q.row(3)[0] = 8.0
    agent.start_episode(0)
    agent.observe(1.0, 1, False, False)
    assert agent.Q.row(0)[0] == 0.0  # nothing is updated before n rewards are in
    agent.observe(2.0, 2, False, False)
    # G(0) = 1 + 0.5 * 2 + 0.25 * Q(2, 0) = 2
    assert agent.Q.row(0)[0] == pytest.approx(2.0)
    agent.observe(4.0, 3, True, False)
    # at the end: G(1) = 2 + 0.5 * 4 = 4; G(2) = 4 (no bootstrap after a terminal state)
    assert agent.Q.row(1)[0] == pytest.approx(4.0)
    assert agent.Q.row(2)[0] == pytest.approx(4.0)


def test_first_visit_monte_carlo_by_hand() -> None:
    agent = MonteCarloControl(3, 2, gamma=0.5, explorer=Greedy(), seed=0)
    # s0 a0 r1 -> s1 a1 r2 -> s0 a0 r4 (end)
    agent.learn_episode([0, 1, 0], [0, 1, 0], [1.0, 2.0, 4.0])
    # first visit of (0, 0) at t=0: G = 1 + 0.5 * 2 + 0.25 * 4 = 3; of (1, 1): 2 + 0.5 * 4 = 4
    assert agent.Q.row(0)[0] == pytest.approx(3.0)
    assert agent.Q.row(1)[1] == pytest.approx(4.0)
    agent.learn_episode([0], [0], [5.0])
    assert agent.Q.row(0)[0] == pytest.approx(4.0)  # sample average of 3 and 5


def test_weighted_importance_sampling_by_hand() -> None:
    # Two states, two actions; target pi always takes action 1; behaviour b is uniform.
    target = np.array([[0.0, 1.0], [0.0, 1.0]])
    behaviour = np.full((2, 2), 0.5)
    episodes = [([0, 1, 2], [1, 1], [1.0, 1.0]), ([0, 2], [0], [3.0]), ([0, 2], [1], [2.0])]
    v = off_policy_mc_prediction(episodes, target, behaviour, 3, weighted=True)
    # s0: rho = 4 (episode 1, G = 2), 0 (episode 2), 2 (episode 3, G = 2): (8 + 4) / 6 = 2
    assert v[0] == pytest.approx(2.0)
    assert v[1] == pytest.approx(1.0)
    ordinary = off_policy_mc_prediction(episodes, target, behaviour, 3, weighted=False)
    assert ordinary[0] == pytest.approx((8.0 + 0.0 + 4.0) / 3)


def test_off_policy_mc_control_by_hand() -> None:
    agent = OffPolicyMonteCarlo(2, 2, gamma=1.0, explorer=EpsilonGreedy(Constant(0.5)), seed=0)
    # s0 a1 r0 -> s1 a1 r1, with b(a|s) = 0.75 for greedy actions (ties at 0 -> a0 greedy...)
    agent.learn_episode([0, 1], [1, 1], [0.0, 1.0], [0.25, 0.25])
    # t=1: C = 1, Q(1,1) = 1; greedy at s1 is 1 -> W = 1 / 0.25 = 4
    # t=0: C = 4, Q(0,1) = 0 + 4/4 (1 - 0) = 1
    assert agent.Q.row(1)[1] == pytest.approx(1.0)
    assert agent.Q.row(0)[1] == pytest.approx(1.0)
    assert agent.C.row(0)[1] == pytest.approx(4.0)


def test_exploration_rules() -> None:
    rng = np.random.default_rng(0)
    q = np.array([1.0, 3.0, 3.0, 0.0])
    picks = {argmax_random(q, rng) for _ in range(50)}
    assert picks == {1, 2}  # ties at random
    eps = EpsilonGreedy(Constant(0.4))
    # epsilon / 4 each, and the greedy 0.6 split between the two tied actions
    np.testing.assert_allclose(eps.probabilities(q, None, 0), [0.1, 0.4, 0.4, 0.1])
    soft = Softmax(Constant(1.0))
    p = soft.probabilities(np.array([0.0, np.log(3.0)]), None, 0)
    np.testing.assert_allclose(p, [0.25, 0.75])
    ucb = UCB(2.0)
    assert ucb.select(np.zeros(3), np.array([1.0, 0.0, 1.0]), 5, rng) == 1  # untried first
    assert ucb.select(np.array([1.0, 0.0, 0.0]), np.array([9.0, 1.0, 9.0]), 10, rng) == 1
    assert Linear(1.0, 0.0, 10)(5) == pytest.approx(0.5) and Linear(1.0, 0.0, 10)(20) == 0.0
    assert Exponential(1.0, 0.1, 0.5)(2) == pytest.approx(0.1 + 0.9 * 0.25)


def _train(env, agent, episodes: int, seed: int = 0) -> None:
    env.reset(seed=seed)
    for _ in range(episodes):
        s, _ = env.reset()
        a = agent.start_episode(s)
        while a is not None:
            s, r, te, tr, _ = env.step(a)
            a = agent.observe(r, s, te, tr)


@pytest.mark.parametrize("cls", [QLearning, Sarsa, ExpectedSarsa, NStepSarsa, MonteCarloControl])
def test_control_converges_to_the_dp_optimal_policy(cls) -> None:
    env = gym.make("robolab/GridRoom-v0", layout=CORRIDOR, task="goal", observation="position")
    P, R, terminal = env.unwrapped.transition_model()
    _, optimal, _ = value_iteration(P, R, 0.95, terminal=terminal)
    explorer = EpsilonGreedy(Exponential(1.0, 0.05, 0.97))
    kwargs = {"n": 2} if cls is NStepSarsa else {}
    agent = cls(
        env.observation_space.n, 4, gamma=0.95, alpha=0.5, explorer=explorer, seed=1, **kwargs
    )
    _train(env, agent, 300)
    live = ~terminal
    np.testing.assert_array_equal(agent.greedy_policy()[live], optimal[live])


def test_td_and_mc_prediction_converge_to_dp_policy_evaluation() -> None:
    # Revisits cost what moves cost, so the reward is Markov in the position (as the model).
    env = gym.make(
        "robolab/GridRoom-v0",
        layout=CORRIDOR,
        task="goal",
        observation="position",
        reward_revisit=-0.05,
    )
    P, R, terminal = env.unwrapped.transition_model()
    n = env.observation_space.n
    pi = np.full((n, 4), 0.0)
    pi[:, 3], pi[:, 2] = 0.7, 0.3  # right with 0.7, left with 0.3
    v_true = policy_evaluation(P, R, pi, 1.0, terminal=terminal, method="exact")
    rng = np.random.default_rng(0)
    episodes = []
    env.reset(seed=0)
    for _ in range(3000):
        s, _ = env.reset()
        states, rewards, done = [s], [], False
        while not done:
            s, r, te, tr, _ = env.step(int(rng.choice(4, p=pi[s])))
            states.append(s)
            rewards.append(r)
            done = te or tr
        episodes.append((states, rewards))
    estimates = [mc_prediction(episodes, n, gamma=1.0)]
    for steps in (1, 3):
        # Repeated presentations with a shrinking step size (batch TD, Sutton and Barto 6.3).
        V = np.zeros(n)
        for alpha in (0.01, 0.005, 0.002, 0.001, 0.0005):
            V = td_prediction(episodes, n, n=steps, alpha=alpha, gamma=1.0, V=V)
        estimates.append(V)
    for estimate in estimates:
        np.testing.assert_allclose(estimate[~terminal], v_true[~terminal], atol=0.05)


def test_save_and_load_round_trip(tmp_path) -> None:
    agent = make_agent("n-step-sarsa", 10, 3, n=3, seed=0)
    agent.Q.row(4)[:] = [1.0, -2.0, 0.5]
    agent.save(tmp_path / "q.npz")
    loaded = TabularAgent.load(tmp_path / "q.npz")
    assert isinstance(loaded, NStepSarsa) and loaded.n == 3
    np.testing.assert_array_equal(loaded.Q.row(4), [1.0, -2.0, 0.5])
    sparse = make_agent("q-learning", 10**9, 4, seed=0)
    assert sparse.Q.sparse
    sparse.Q.row(123456789)[2] = 7.0
    sparse.save(tmp_path / "s.npz")
    back = TabularAgent.load(tmp_path / "s.npz")
    assert back.greedy(123456789) == 2 and back.Q.visited == 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gamma": 1.5}, "gamma"),
        ({"alpha": 0.0}, "alpha"),
        ({"step_size_rule": "fast"}, "step_size_rule"),
    ],
)
def test_bad_agent_settings(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        QLearning(5, 2, **kwargs)
    with pytest.raises(ValueError, match="n must be"):
        NStepSarsa(5, 2, n=0)
    with pytest.raises(ValueError, match="unknown tabular algorithm"):
        make_agent("dqn", 5, 2)


def test_save_keeps_every_table_and_the_random_state(tmp_path) -> None:
    agent = make_agent("mc-off-policy", 4, 2, seed=3)
    agent.C.row(2)[1] = 5.0
    agent.rng.random(7)  # the state has moved on from the seed
    agent.save(tmp_path / "q.npz")
    back = TabularAgent.load(tmp_path / "q.npz")
    assert isinstance(back, OffPolicyMonteCarlo)
    assert back.C.row(2)[1] == 5.0  # importance-sampling weights are learning too
    np.testing.assert_array_equal(back.rng.random(5), agent.rng.random(5))


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", None])
def test_load_of_a_damaged_table_is_one_clear_error(tmp_path, content) -> None:
    path = tmp_path / "q_table.npz"
    make_agent("q-learning", 50, 2, seed=0).save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if content is None else content)
    with pytest.raises(ValueError, match="is not a readable Q-table"):
        TabularAgent.load(path)


def test_save_on_a_full_disk_leaves_no_partial_file(tmp_path, monkeypatch) -> None:
    import errno

    from robolab.fileio import DiskFullError

    def full(file, *args, **kwargs):
        Path(file).write_bytes(b"PK")  # a few bytes made it before the disk filled up
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", full)
    with pytest.raises(DiskFullError, match="no space left on"):
        make_agent("q-learning", 5, 2).save(tmp_path / "q_table.npz")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gamma": float("nan")}, "gamma must be a number in"),
        ({"q_init": float("inf")}, "q_init must be a finite number"),
    ],
)
def test_non_finite_agent_settings(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        QLearning(5, 2, **kwargs)
