"""The team on tile moves with the maps observation (robolab.envs.team_tiles)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import robolab  # noqa: F401  (registers CleanerTiles-v0)
from robolab.envs.team_tiles import TeamCleanerTilesEnv
from robolab.layouts import parse
from robolab.team import make_team

# A 4 x 3 room, entrance in the south wall (row 4, column 2).
SMALL = parse("######\n#....#\n#....#\n#....#\n##E###", "small")
# A one-tile corridor (row 1, columns 1..5) with the entrance below its west end.
CORRIDOR = parse("#######\n#.....#\n#E#####", "corridor")
_STEP = {(0, 1): 0, (-1, 0): 1, (0, -1): 2, (1, 0): 3}  # (d_row, d_col) -> cardinal heading


def toward(env: TeamCleanerTilesEnv, agent: str, tile: tuple[int, int]) -> int:
    """The tile move (0 forward, 1 left, 2 right, 3 back) that takes ``agent`` to the
    neighbour ``tile``."""
    r, c = env.move_tile(agent)
    heading = _STEP[(tile[0] - r, tile[1] - c)]
    return {0: 0, 1: 1, 3: 2, 2: 3}[(heading - env.move_heading(agent)) % 4]


def quiet(**kwargs) -> TeamCleanerTilesEnv:
    return TeamCleanerTilesEnv(sensor_noise=0.0, reset_noise_scale=0.0, **kwargs)


@pytest.mark.parametrize("dynamics", ["kinematic", "mujoco"])
def test_parallel_api(dynamics):
    env = TeamCleanerTilesEnv(robots=2, layout=SMALL, max_steps=12, dynamics=dynamics)
    parallel_api_test(env, num_cycles=14)


def test_parallel_seed():
    parallel_seed_test(
        lambda: TeamCleanerTilesEnv(robots=2, layout="random", max_steps=20, dynamics="kinematic"),
        num_cycles=25,
    )


def test_made_by_make_team_with_cleaner_tiles_spaces():
    env = make_team("robolab/TeamCleanerTiles-v0", robots=3, layout=SMALL)
    single = gym.make("robolab/CleanerTiles-v0", layout=SMALL)
    for agent in env.possible_agents:
        assert env.observation_space(agent) == single.observation_space
        assert env.action_space(agent) == single.action_space
    obs, _ = env.reset(seed=0)
    for agent in env.possible_agents:
        assert env.observation_space(agent).contains(obs[agent])


@pytest.mark.parametrize("dynamics", ["kinematic", "mujoco"])
def test_a_contested_tile_goes_to_the_lower_index(dynamics):
    env = quiet(robots=2, layout=SMALL, starts=[(1, 1), (1, 3)], dynamics=dynamics)
    env.reset(seed=0)
    actions = {a: toward(env, a, (1, 2)) for a in env.possible_agents}
    _, _, _, _, info = env.step(actions)
    assert env.move_tile("robot_0") == (1, 2) and env.move_tile("robot_1") == (1, 3)
    assert not info["robot_0"]["refused"] and info["robot_1"]["refused"]
    assert info["robot_1"]["blocked"] and not info["robot_0"]["blocked"]
    assert env.robot_tile(0) == (1, 2) and env.robot_tile(1) == (1, 3)
    assert env.collision_counts() == (0, 0)
    # The step's clock is the slower move: robot 0's (a quarter turn and on, 1.77 s), not
    # the refusal (turn to face the tile, stand 0.25 s: 1.2 s).
    assert info["robot_0"]["seconds"] == pytest.approx(1.77, abs=0.1)


@pytest.mark.parametrize("dynamics", ["kinematic", "mujoco"])
def test_a_swap_and_a_follow_are_refused(dynamics):
    env = quiet(robots=2, layout=CORRIDOR, starts=[(1, 2), (1, 3)], dynamics=dynamics)
    env.reset(seed=0)
    swap = {"robot_0": toward(env, "robot_0", (1, 3)), "robot_1": toward(env, "robot_1", (1, 2))}
    _, _, _, _, info = env.step(swap)
    assert info["robot_0"]["refused"] and info["robot_1"]["refused"]
    assert (env.move_tile("robot_0"), env.move_tile("robot_1")) == ((1, 2), (1, 3))
    # Into the tile a teammate leaves: refused (its move may take longer); the leader goes.
    follow = {"robot_0": toward(env, "robot_0", (1, 3)), "robot_1": toward(env, "robot_1", (1, 4))}
    _, _, _, _, info = env.step(follow)
    assert info["robot_0"]["refused"] and not info["robot_1"]["refused"]
    assert (env.move_tile("robot_0"), env.move_tile("robot_1")) == ((1, 2), (1, 4))
    assert env.collision_counts()[0] == 0


def test_shared_coverage_is_counted_once_and_the_terms_add_up():
    env = TeamCleanerTilesEnv(robots=3, layout="seed-room-a", dynamics="kinematic")
    _, info = env.reset(seed=1)
    start = info["robot_0"]["coverage"]
    rng = np.random.default_rng(0)
    clean = 0.0
    for _ in range(150):
        if not env.agents:
            break
        _, rewards, _, _, info = env.step({a: int(rng.integers(4)) for a in env.agents})
        for agent, i in info.items():
            terms = sum(v for k, v in i.items() if k.startswith("reward_"))
            assert rewards[agent] == pytest.approx(terms)
            clean += i["reward_clean"]
    free_tiles = env.coverage.free.sum() / env.coverage.k**2
    # Every cell is rewarded once, to one robot: the team's reward is the area cleaned.
    assert clean == pytest.approx((env.coverage.fraction - start) * free_tiles)
    assert env.coverage.fraction > 0.5


def test_teammates_are_obstacles_in_the_maps_and_seen_by_the_rangefinders():
    env = quiet(robots=2, layout=CORRIDOR, starts=[(1, 4), (1, 2)], dynamics="kinematic")
    obs, _ = env.reset(seed=0)
    alone = quiet(robots=1, layout=CORRIDOR, starts=[(1, 4)], dynamics="kinematic")
    obs1, _ = alone.reset(seed=0)
    # Robot 0 faces west along the corridor: robot 1's body 1 m ahead, the wall 1.75 m.
    assert env.move_heading("robot_0") == 2
    assert obs["robot_0"]["vector"][0] * 5 == pytest.approx(1.0 - 0.17 - 0.171, abs=0.03)
    assert obs1["robot_0"]["vector"][0] * 5 == pytest.approx(1.75 - 0.171, abs=0.03)
    # Scale 1 (0.25 m pixels) obstacles: the teammate's footprint 4 pixels ahead, nothing else.
    diff = obs["robot_0"]["maps"][4].astype(int) - obs1["robot_0"]["maps"][4]
    rows, cols = np.nonzero(diff)
    assert diff.min() == 0 and len(rows) >= 2
    assert rows.max() < 7 and rows.min() >= 2 and set(cols) <= {6, 7, 8, 9}
    assert np.array_equal(env.maps.obstacle, alone.maps.obstacle)  # drawn for the view only


def test_kinematic_clock_is_mujocos_on_a_two_robot_walk():
    walks = {
        "robot_0": [(3, 2), (2, 2), (1, 2), (1, 1), (2, 1), (3, 1)],
        "robot_1": [(3, 3), (2, 3), (1, 3), (1, 4), (2, 4), (3, 4)],
    }
    ends, clocks = {}, {}
    for dynamics in ("kinematic", "mujoco"):
        env = quiet(robots=2, layout=SMALL, starts=[(3, 2), (3, 3)], dynamics=dynamics)
        env.reset(seed=0)
        for t in range(1, 6):
            actions = {a: toward(env, a, walks[a][t]) for a in env.possible_agents}
            _, _, _, _, info = env.step(actions)
            assert not any(i["refused"] or i["blocked"] for i in info.values())
        ends[dynamics] = [env.move_tile(a) for a in env.possible_agents]
        clocks[dynamics] = env.clock
        assert env.collision_counts() == (0, 0)
    assert ends["kinematic"] == ends["mujoco"] == [(3, 1), (3, 4)]
    assert clocks["kinematic"] == pytest.approx(clocks["mujoco"], rel=0.05)


def test_robots_enter_one_after_another():
    env = TeamCleanerTilesEnv(robots=2, layout=SMALL, dynamics="kinematic")
    _, info = env.reset(seed=0)
    assert info["robot_0"]["in_room"] and not info["robot_1"]["in_room"]
    assert env.move_tile("robot_0") == SMALL.entrance
    # Back out through the entrance is refused: robot 0 stays, robot 1 keeps waiting.
    _, _, _, _, info = env.step({"robot_0": 3, "robot_1": 0})
    assert env.move_tile("robot_0") == SMALL.entrance and not info["robot_1"]["in_room"]
    _, _, _, _, info = env.step({"robot_0": 3, "robot_1": 0})  # faces south: back is north
    assert env.move_tile("robot_0") == (3, 2) and info["robot_1"]["in_room"]
    assert env.move_tile("robot_1") == SMALL.entrance


def test_random_rooms_change_at_reset_and_pickle():
    env = TeamCleanerTilesEnv(robots=2, layout="random", dynamics="kinematic")
    env.reset(seed=0)
    first = env.layout.name
    env.reset()
    assert env.layout.name != first
    copy = pickle.loads(pickle.dumps(env))
    copy.reset(seed=0)
    assert copy.layout.name == first and copy.dynamics == "kinematic"


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"dynamics": "fast"}, "dynamics"),
        ({"rewards": {"tvv": 1.0}}, "unknown reward"),
        ({"layout": "random", "starts": [(1, 1), (1, 2)]}, "starts"),
    ],
)
def test_bad_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        TeamCleanerTilesEnv(**kwargs)
