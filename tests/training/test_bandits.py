"""The K-armed testbed: the textbook's orderings of the agents, the update, seeds and the plot."""

from __future__ import annotations

import numpy as np
import pytest

from robolab.training.bandits import (
    DEFAULT_AGENTS,
    Agent,
    _argmax_random_ties,
    incremental_mean,
    incremental_update,
    plot_testbed,
    run_testbed,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def testbed() -> dict[str, dict[str, np.ndarray]]:
    """The five default agents, 1000 plays, 500 runs (a quarter of the textbook's 2000)."""
    return run_testbed(runs=500, seed=0)


def _last(result: dict, label: str, key: str, n: int = 100) -> float:
    return float(result[label][key][-n:].mean())


def test_default_agents_and_shapes(testbed: dict) -> None:
    assert list(testbed) == ["greedy", "epsilon=0.1", "epsilon=0.01", "UCB c=2", "Thompson"]
    for curves in testbed.values():
        assert set(curves) == {"average_reward", "optimal_action"}
        assert curves["average_reward"].shape == curves["optimal_action"].shape == (1000,)
        assert np.all((curves["optimal_action"] >= 0) & (curves["optimal_action"] <= 1))


def test_epsilon_greedy_beats_greedy_at_the_end(testbed: dict) -> None:
    greedy = _last(testbed, "greedy", "average_reward")
    explorer = _last(testbed, "epsilon=0.1", "average_reward")
    # The textbook's figure: about 1.0 for greedy, about 1.35 for epsilon = 0.1.
    assert 0.85 < greedy < 1.15
    assert explorer > greedy + 0.2


@pytest.mark.parametrize("label", ["UCB c=2", "Thompson", "epsilon=0.1"])
def test_directed_exploration_finds_the_best_arm_more_often_than_greedy(
    testbed: dict, label: str
) -> None:
    greedy = _last(testbed, "greedy", "optimal_action")
    assert greedy < 0.45  # greedy locks on an arm early and finds the best in about 1/3 of runs
    assert _last(testbed, label, "optimal_action") > greedy + 0.3


def test_ucb_tries_every_arm_once_first(testbed: dict) -> None:
    # Plays 1..10 play each of the 10 arms once (untried arms maximise), so exactly one of them
    # per run is the optimal arm: the fractions sum to 1.
    assert testbed["UCB c=2"]["optimal_action"][:10].sum() == pytest.approx(1.0, abs=1e-12)
    # Greedy and epsilon-greedy have no such schedule.
    assert testbed["greedy"]["optimal_action"][:10].sum() != pytest.approx(1.0, abs=1e-12)


def test_incremental_update_by_hand() -> None:
    assert incremental_update(2.0, 4.0, 0.25) == 2.5
    # Sample averages: 1, (1+3)/2, (1+3+2)/3, (1+3+2+6)/4.
    np.testing.assert_array_equal(incremental_mean([1.0, 3.0, 2.0, 6.0]), [1.0, 2.0, 2.0, 3.0])
    # Constant step 1/2 from Q0 = 0: 0.5, 0.5 + (3 - 0.5)/2, 1.75 + (2 - 1.75)/2, ...
    np.testing.assert_array_equal(
        incremental_mean([1.0, 3.0, 2.0, 6.0], alpha=0.5), [0.5, 1.75, 1.875, 3.9375]
    )
    # The sample average forgets Q0 at the first reward; a constant step size does not.
    assert incremental_mean([4.0], q0=10.0)[0] == 4.0
    assert incremental_mean([4.0], alpha=0.25, q0=10.0)[0] == 8.5


def test_ties_are_broken_at_random() -> None:
    rng = np.random.default_rng(0)
    values = np.zeros((4, 8000))
    values[3] = -1.0  # arm 3 is never among the largest
    counts = np.bincount(_argmax_random_ties(values, rng), minlength=4)
    assert counts[3] == 0
    np.testing.assert_allclose(counts[:3] / 8000, 1 / 3, atol=0.03)
    values[1, :] = 0.5  # a unique maximum: no randomness
    assert np.all(_argmax_random_ties(values, rng) == 1)


def test_seeded_runs_are_reproducible() -> None:
    a = run_testbed(plays=60, runs=40, seed=3)
    b = run_testbed(plays=60, runs=40, seed=3)
    c = run_testbed(plays=60, runs=40, seed=4)
    for label in a:
        for key in ("average_reward", "optimal_action"):
            np.testing.assert_array_equal(a[label][key], b[label][key])
    assert not np.array_equal(
        a["epsilon=0.1"]["average_reward"], c["epsilon=0.1"]["average_reward"]
    )
    # Each agent has its own random stream: leaving agents out does not change the others.
    alone = run_testbed(agents=[DEFAULT_AGENTS[1]], plays=60, runs=40, seed=3)
    np.testing.assert_array_equal(
        alone["epsilon=0.1"]["average_reward"], a["epsilon=0.1"]["average_reward"]
    )


def test_nonstationary_constant_step_size_beats_sample_averages() -> None:
    # The textbook's exercise: the true values start equal and take random walks.
    agents = [Agent(epsilon=0.1), Agent(epsilon=0.1, alpha=0.1)]
    result = run_testbed(agents, plays=2000, runs=300, seed=0, nonstationary=True, initial_std=0.0)
    sample, constant = "epsilon=0.1", "epsilon=0.1 alpha=0.1"
    assert (
        _last(result, constant, "average_reward", 400)
        > _last(result, sample, "average_reward", 400) + 0.05
    )
    assert (
        _last(result, constant, "optimal_action", 400)
        > _last(result, sample, "optimal_action", 400) + 0.1
    )


def test_plot_is_written_as_png(tmp_path, testbed: dict) -> None:
    path = tmp_path / "plots" / "testbed.png"
    assert plot_testbed(testbed, path, title="10-armed testbed") == path
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert path.stat().st_size > 10_000
    assert [p.name for p in path.parent.iterdir()] == ["testbed.png"]  # no temp file left
    with pytest.raises(ValueError, match=r"\.png"):
        plot_testbed(testbed, tmp_path / "testbed.jpg")
    with pytest.raises(ValueError, match="average_reward"):
        plot_testbed({"greedy": {"reward": np.zeros(3)}}, tmp_path / "bad.png")


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Agent(epsilon=1.5), "epsilon"),
        (lambda: Agent(method="softmax"), "method"),
        (lambda: Agent(alpha=0.0), "alpha"),
        (lambda: Agent(method="ucb", epsilon=0.1), "epsilon"),
        (lambda: Agent(method="thompson", alpha=0.1), "thompson"),
        (lambda: Agent(method="thompson", prior_var=0.0), "prior_var"),
        (lambda: run_testbed(k=1), "k must"),
        (lambda: run_testbed(plays=0), "plays"),
        (lambda: run_testbed(runs=2.5), "runs"),
        (lambda: run_testbed(agents=[]), "agents"),
        (lambda: run_testbed(agents=[Agent(), Agent(epsilon=0.0)]), "twice"),
        (lambda: run_testbed(walk_std=-0.01), "walk_std"),
        (lambda: incremental_mean([1.0], alpha=2.0), "alpha"),
    ],
)
def test_bad_arguments_raise(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()
