"""Dyna-Q on GridRoom's visited mask: the learned map, planning, the coverage defaults."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import robolab  # noqa: F401  (registers robolab/GridRoom-v0)
from robolab import planning
from robolab.envs.grid_room import GridRoomEnv
from robolab.layouts import parse
from robolab.training.config import resolve
from robolab.training.evaluate import evaluate
from robolab.training.policies import load_policy
from robolab.training.tabular.discretize import make_run_env
from robolab.training.tabular.dyna import UNKNOWN, CoverageDynaQ, TileModel, tiles_of
from robolab.training.tabular.exploration import Constant, EpsilonGreedy
from robolab.training.tabular.loop import make_tabular_agent, run_episode, train_tabular

UP, DOWN, LEFT, RIGHT = range(4)
# A ring of 8 tiles round a wall, entered from below. Free tiles in reading order:
# 0 (1,1) 1 (1,2) 2 (1,3) 3 (2,1) 4 (2,3) 5 (3,1) 6 (3,2) 7 (3,3) 8 (4,2) = E.
RING = """
#####
#...#
#.#.#
#...#
##E##
"""
# The empty 3 x 3 room of the brief.
EMPTY_3X3 = """
#####
#...#
#...#
#...#
##E##
"""


def _mask(*tiles: int) -> int:
    return sum(1 << t for t in tiles)


def _learnt_model(layout: str) -> tuple[GridRoomEnv, TileModel]:
    """A model that has learnt ``layout`` from a seeded random walk of 3000 steps."""
    env = GridRoomEnv(layout=parse(layout), task="coverage", observation="visited")
    model = TileModel(len(env.layout.free_tiles), 4)
    model.start = env.layout.index[env.layout.entrance]
    rng = np.random.default_rng(0)
    s, _ = env.reset(seed=0)
    for _ in range(3000):
        a = int(rng.integers(4))
        s2, r, terminated, _, _ = env.step(a)
        model.learn(s, a, float(r), s2, terminated)
        s = env.reset()[0] if terminated else s2
    return env, model


def test_tiles_of_reads_the_visited_encoding() -> None:
    assert tiles_of(9 * 2**9) == 9
    with pytest.raises(ValueError, match="observation='visited'"):
        tiles_of(9 * 405)


@pytest.mark.parametrize(
    ("robot", "cleaned", "move"),
    [
        # Entered: up is wall, down the cleaned entrance, left (3,1) is dirty.
        (6, (8, 6), LEFT),
        # Only (1,3) dirty: 3 moves round the right (3,3) (2,3), 5 round the left.
        (6, (0, 1, 3, 4, 5, 6, 7, 8), RIGHT),
        # All clean: home from (1,1) is down (2,1) (3,1) (3,2) E, 4 moves; right is 6.
        (0, tuple(range(9)), DOWN),
    ],
)
def test_learnt_frontier_rule_matches_the_env_and_the_hand_worked_move(
    robot: int, cleaned: tuple[int, ...], move: int
) -> None:
    env, model = _learnt_model(RING)
    assert model.consistent
    assert model.reward == {"new": -0.05, "revisit": -0.25, "bump": -0.5, "complete": 1.0}
    assert all(UNKNOWN not in row for row in model.next)
    assert model.frontier_move(robot, _mask(*cleaned)) == move
    frontier = GridRoomEnv(layout=parse(RING), task="coverage", observation="frontier")
    mask = np.zeros(9, dtype=bool)
    mask[list(cleaned)] = True
    obs = frontier.encode_state(env.layout.free_tiles[robot], mask)
    assert obs % 5 == move + 1  # the env's frontier observation: 1 + the first move


def test_model_simulates_what_the_env_does() -> None:
    env, model = _learnt_model(RING)
    # From the entrance with only it cleaned: up cleans (3,2); down leaves the map (bump).
    assert model.simulate(8, _mask(8), UP) == (-0.05, 6, _mask(8, 6), False)
    assert model.simulate(8, _mask(8), DOWN) == (-0.5, 8, _mask(8), False)
    # Back onto the entrance with all the others clean completes the task.
    assert model.simulate(6, _mask(*range(9)), DOWN) == (1.0, 8, _mask(*range(9)), True)
    unknown = TileModel(9, 4)
    assert unknown.simulate(8, _mask(8), UP) is None


def _agent(layout: str, seed: int, **kwargs) -> tuple:
    config = resolve(
        "robolab/GridRoom-v0",
        "q-learning",
        overrides={"env_kwargs": {"layout": layout, "task": "coverage"}},
        seed=seed,
        **kwargs,
    )
    env = make_run_env(config.to_dict())
    env.reset(seed=seed)
    return config, env, make_tabular_agent(config, env.observation_space.n, 4)


def _greedy_moves(config, agent) -> tuple[int, float]:
    from robolab.training.tabular.agents import GreedyTabularPolicy

    result = evaluate(make_run_env(config.to_dict()), GreedyTabularPolicy(agent), 1)
    assert result["success_rate"] == 1.0
    return int(result["mean_length"]), result["mean_return"]


@pytest.mark.parametrize("layout", [EMPTY_3X3, RING])
def test_learns_the_exact_optimum_of_a_tiny_room_in_a_few_episodes(layout: str) -> None:
    optimum = planning.exact_coverage(parse(layout)).moves
    config, env, agent = _agent(layout, seed=0)
    assert isinstance(agent, CoverageDynaQ)
    for _ in range(5):
        run_episode(env, agent)
    moves, ret = _greedy_moves(config, agent)
    assert moves == optimum
    # Every value is the return of a walk: the start's value is the greedy walk's return.
    start = env.reset(seed=0)[0]
    assert agent.Q.peek(start).max() == pytest.approx(ret)


def test_ring_optimum_is_the_hand_count() -> None:
    # E, then round the ring (8 tiles), back over (3,2) to E: 1 + 7 + 1 + 1 moves.
    assert planning.exact_coverage(parse(RING)).moves == 10


def test_same_seed_same_table_other_seed_other_exploration() -> None:
    tables = []
    for seed in (3, 3, 4):
        _, env, agent = _agent(EMPTY_3X3, seed=seed)
        for _ in range(8):
            run_episode(env, agent)
        tables.append((agent.Q.to_arrays(), agent.N.to_arrays()))
    (q0, n0), (q1, n1), (_, n2) = tables
    for key in ("keys", "values"):
        np.testing.assert_array_equal(q0[key], q1[key])
        np.testing.assert_array_equal(n0[key], n1[key])
    assert not (
        n0["keys"].shape == n2["keys"].shape
        and (n0["keys"] == n2["keys"]).all()
        and (n0["values"] == n2["values"]).all()
    )


def test_run_directory_walks_the_optimum_through_load_policy(tmp_path) -> None:
    config, _, _ = _agent(RING, seed=0, episodes=10)
    result = train_tabular(config, runs_root=tmp_path, progress=False)
    env, policy = load_policy(result.run)  # a plain Q-learning table from here on
    walk = evaluate(env, policy, 1, seed=0)
    assert walk["success_rate"] == 1.0 and walk["mean_length"] == 10


def test_coverage_takes_its_own_defaults_and_overrides_still_win() -> None:
    cover = resolve(
        "robolab/GridRoom-v0",
        "q-learning",
        overrides={"env_kwargs": {"layout": "seed-room-b", "task": "coverage"}},
    )
    assert cover.planning == "dyna" and cover.q_init == -1000.0 and cover.alpha == 1.0
    assert cover.env_kwargs == {
        "layout": "seed-room-b",
        "task": "coverage",
        "observation": "visited",
    }
    goal = resolve("robolab/GridRoom-v0", "q-learning")
    assert goal.planning == "none"
    assert goal.env_kwargs == {"layout": "seed-maze", "task": "goal", "observation": "position"}
    mine = resolve(
        "robolab/GridRoom-v0",
        "q-learning",
        overrides={
            "env_kwargs": {"task": "coverage", "observation": "frontier"},
            "planning": "none",
        },
        episodes=7,
    )
    assert mine.env_kwargs["observation"] == "frontier" and mine.planning == "none"
    assert mine.episodes == 7 and mine.env_kwargs["layout"] == "seed-room-a"


def test_planning_refuses_other_observations_and_algorithms() -> None:
    config = resolve(
        "robolab/GridRoom-v0",
        "q-learning",
        overrides={"env_kwargs": {"task": "coverage", "observation": "frontier"}},
    )
    env = make_run_env(config.to_dict())
    with pytest.raises(ValueError, match="observation='visited'"):
        make_tabular_agent(config, env.observation_space.n, 4)
    # The coverage defaults plan for Q-learning only; asked of another algorithm, it refuses.
    sarsa = resolve("robolab/GridRoom-v0", "sarsa", overrides={"env_kwargs": {"task": "coverage"}})
    assert sarsa.planning == "none" and sarsa.env_kwargs["observation"] == "frontier"
    config.algo, config.planning = "sarsa", "dyna"
    with pytest.raises(ValueError, match="--algo q-learning"):
        make_tabular_agent(config, env.observation_space.n, 4)
    config.algo, config.planning = "q-learning", "dream"
    with pytest.raises(ValueError, match="planning must be one of none, dyna"):
        make_tabular_agent(config, env.observation_space.n, 4)


def test_push_tiles_switch_planning_off_and_learning_goes_on() -> None:
    windy = "####\n#..#\n#R.#\n#E##\n"  # the red tile at (2,1) pushes right half the time
    env = GridRoomEnv(layout=parse(windy), task="coverage", observation="visited")
    agent = CoverageDynaQ(
        env.observation_space.n, 4, alpha=1.0, explorer=EpsilonGreedy(Constant(0.2)), seed=0
    )
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(30):
            run_episode(env, agent)
    assert not agent.planning
    assert any("planning switched off" in str(w.message) for w in caught)
    assert agent.episode == 30 and agent.Q.visited > 0


def test_a_saved_and_loaded_planner_goes_on_exactly_as_the_original(tmp_path) -> None:
    # A resumed run loads its agent from a checkpoint: the learnt map and the planned states
    # must come back with the tables, or the resumed run learns without planning.
    from robolab.training.tabular.agents import TabularAgent
    from robolab.training.tabular.loop import make_explorer

    config, env, agent = _agent(RING, seed=2)
    for _ in range(3):
        run_episode(env, agent)
    agent.save(tmp_path / "agent.npz")
    copy = TabularAgent.load(tmp_path / "agent.npz", explorer=make_explorer(config))
    assert isinstance(copy, CoverageDynaQ) and copy.planning
    assert copy.model.next == agent.model.next and copy.model.reward == agent.model.reward
    _, env2, _ = _agent(RING, seed=2)
    env2.unwrapped.np_random.bit_generator.state = env.unwrapped.np_random.bit_generator.state
    for _ in range(3):
        assert run_episode(env, agent) == run_episode(env2, copy)
    for a, b in ((agent.Q, copy.Q), (agent.N, copy.N)):
        for key in ("keys", "values"):
            np.testing.assert_array_equal(a.to_arrays()[key], b.to_arrays()[key])
