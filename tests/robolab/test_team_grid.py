"""TeamGrid-v0: PettingZoo's API and seed tests, the conflict rule by hand, shared coverage."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import robolab
from robolab.envs.team_grid import TEAM_COLOURS, TeamGridEnv, resolve_moves
from robolab.team import TEAM_ENVS, aec, check_env_id, make_team, team_env_id, team_episode

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3

# Free tiles: row 1 (1,1) (1,2) (1,3); row 2 (2,1) (2,2) (2,3); the entrance (3,2).
ROOM = """
#####
#...#
#...#
##E##
"""
# Three tiles and the entrance below the middle one.
TINY = """
#####
#...#
##E##
"""


def _env(**kwargs):
    kwargs.setdefault("layout", ROOM)
    return TeamGridEnv(**kwargs)


@pytest.mark.parametrize("robots", [1, 2, 3, 4])
def test_pettingzoo_parallel_api_and_seed_tests(robots):
    obs_mode = "frontier" if robots % 2 else "visited"
    parallel_api_test(make_team("TeamGrid-v0", robots=robots, observation=obs_mode), num_cycles=200)
    parallel_seed_test(
        lambda: make_team("robolab/TeamGrid-v0", robots=robots, layout="seed-room-a"), num_cycles=50
    )


def test_aec_form_passes_pettingzoo_api_test():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "Observation is not a NumPy array"
        api_test(aec(make_team("TeamGrid-v0", robots=2, layout=ROOM)), num_cycles=100)


def test_make_team_ids_and_did_you_mean():
    assert set(TEAM_ENVS) == {"TeamGrid-v0", "TeamCleaner-v0", "TeamCleanerTiles-v0"}
    assert team_env_id("robolab/TeamGrid-v0") == "TeamGrid-v0"
    assert team_env_id("robolab/GridRoom-v0") is None
    env = robolab.make_team("robolab/TeamGrid-v0", robots=3, layout=ROOM)
    assert isinstance(env, TeamGridEnv) and env.possible_agents == ["robot_0", "robot_1", "robot_2"]
    with pytest.raises(ValueError, match="did you mean 'TeamGrid-v0'"):
        make_team("TeamGird-v0")


def test_check_env_id_tells_team_ids_from_gym_ids_with_did_you_mean_for_both():
    assert check_env_id("robolab/TeamCleaner-v0") == check_env_id("TeamGrid-v0") == "team"
    assert check_env_id("robolab/GridRoom-v0") == check_env_id("robolab/CartPole-v0") == "gym"
    with pytest.raises(ValueError, match="did you mean 'robolab/TeamGrid-v0'"):
        check_env_id("robolab/TeamGird-v0")
    with pytest.raises(ValueError, match="did you mean 'robolab/GridRoom-v0'"):
        check_env_id("robolab/GridRom-v0")
    with pytest.raises(ValueError, match="unknown env 7; robolab's envs are: .*TeamCleaner-v0"):
        check_env_id(7)


def test_team_episode_plays_a_scripted_team_to_the_end():
    script = iter(
        [
            {"robot_0": UP, "robot_1": UP},
            {"robot_0": LEFT, "robot_1": UP},
            {"robot_0": LEFT, "robot_1": RIGHT},
            {"robot_0": RIGHT, "robot_1": LEFT},
            {"robot_0": DOWN, "robot_1": LEFT},
            {"robot_1": DOWN},
        ]
    )
    frames = []
    env = TeamGridEnv(robots=2, layout=TINY, render_mode="rgb_array", tile_pixels=8)
    out = team_episode(
        env, lambda obs: next(script), seed=0, on_frame=lambda *a: frames.append(a[1:])
    )
    # The rewards of test_shared_coverage_counts_once_and_the_team_finishes_by_hand, summed.
    assert out == {
        "steps": 6,
        "coverage": 1.0,
        "steps_to_95": 3,
        "team_return": pytest.approx(-0.55 - 0.3 - 0.55 - 0.75 + 0.75 + 1.0),
        "finished": True,
        "walks": {
            "robot_0": [[2, 2], [1, 2], [1, 1], [1, 1], [1, 2], [2, 2]],
            "robot_1": [[2, 2], [2, 2], [1, 2], [1, 3], [1, 3], [1, 2], [2, 2]],
        },
    }
    assert [f[0] for f in frames] == [0, 1, 2, 3, 4, 5, 6]
    assert [f[2] for f in frames] == [0.25, 0.5, 0.75, 1.0, 1.0, 1.0, 1.0]


def test_import_robolab_does_not_import_pettingzoo():
    code = "import sys, robolab; assert callable(robolab.make_team); print('pettingzoo' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_swap_both_stay_and_are_blocked():
    env = _env(robots=2, starts=[(1, 1), (1, 2)])
    env.reset()
    _, rew, _, _, info = env.step({"robot_0": RIGHT, "robot_1": LEFT})
    assert env.positions() == {"robot_0": (1, 1), "robot_1": (1, 2)}
    assert info["robot_0"]["blocked"] and info["robot_1"]["blocked"]
    assert rew == {"robot_0": -0.5, "robot_1": -0.5}


def test_same_target_lowest_index_moves():
    env = _env(robots=2, starts=[(1, 3), (1, 1)])
    env.reset()
    _, rew, _, _, info = env.step({"robot_0": LEFT, "robot_1": RIGHT})
    assert env.positions() == {"robot_0": (1, 2), "robot_1": (1, 1)}
    assert not info["robot_0"]["blocked"] and info["robot_1"]["blocked"]
    assert rew == {"robot_0": -0.05, "robot_1": -0.5}
    assert info["robot_0"]["cleaned"] == 3  # the starts and (1, 2); the entrance is not yet


def test_cannot_enter_the_tile_of_a_robot_that_stays_but_may_follow_one_that_moves():
    env = _env(robots=2, starts=[(1, 1), (1, 2)])
    env.reset()
    _, _, _, _, info = env.step({"robot_0": RIGHT, "robot_1": UP})  # robot_1 bumps the wall
    assert env.positions() == {"robot_0": (1, 1), "robot_1": (1, 2)}
    assert info["robot_0"]["blocked"] and not info["robot_1"]["blocked"]
    assert info["robot_1"]["reward_bump"] == -0.5
    env.step({"robot_0": RIGHT, "robot_1": RIGHT})  # a chain: both move
    assert env.positions() == {"robot_0": (1, 2), "robot_1": (1, 3)}


def test_a_four_cycle_moves_together():
    starts = [(1, 1), (1, 2), (2, 2), (2, 1)]
    env = _env(robots=4, starts=starts)
    env.reset()
    env.step({"robot_0": RIGHT, "robot_1": DOWN, "robot_2": LEFT, "robot_3": UP})
    assert list(env.positions().values()) == [(1, 2), (2, 2), (2, 1), (1, 1)]
    assert resolve_moves([0, 1], [1, 0], shared=9) == [False, False]
    assert resolve_moves([0, 2, 3], [1, 1, 2], shared=9) == [True, False, False]


def test_the_entrance_holds_the_team_and_they_enter_one_after_another():
    env = _env(robots=3)
    obs, _ = env.reset()
    assert set(env.positions().values()) == {(3, 2)}
    _, _, _, _, info = env.step({a: UP for a in env.agents})
    assert env.positions() == {"robot_0": (2, 2), "robot_1": (3, 2), "robot_2": (3, 2)}
    assert [info[a]["blocked"] for a in env.possible_agents] == [False, True, True]
    env.step({"robot_0": UP, "robot_1": UP, "robot_2": UP})
    assert env.positions() == {"robot_0": (1, 2), "robot_1": (2, 2), "robot_2": (3, 2)}


def test_shared_coverage_counts_once_and_the_team_finishes_by_hand():
    env = TeamGridEnv(robots=2, layout=TINY)
    env.reset()
    script = [
        ({"robot_0": UP, "robot_1": UP}, {"robot_0": -0.05, "robot_1": -0.5}),
        ({"robot_0": LEFT, "robot_1": UP}, {"robot_0": -0.05, "robot_1": -0.25}),
        ({"robot_0": LEFT, "robot_1": RIGHT}, {"robot_0": -0.5, "robot_1": -0.05}),
        # both want (1, 2): robot_0 goes; robot_1 is refused
        ({"robot_0": RIGHT, "robot_1": LEFT}, {"robot_0": -0.25, "robot_1": -0.5}),
        ({"robot_0": DOWN, "robot_1": LEFT}, {"robot_0": 1.0, "robot_1": -0.25}),
    ]
    cleaned = []
    for actions, rewards in script:
        _, rew, term, trunc, info = env.step(actions)
        assert rew == pytest.approx(rewards)
        cleaned.append(info["robot_1"]["cleaned"])
    assert cleaned == [2, 3, 4, 4, 4]  # tiles cleaned twice (the entrance, (1, 2)) count once
    assert term == {"robot_0": True, "robot_1": False} and env.agents == ["robot_1"]
    _, rew, term, _, info = env.step({"robot_1": DOWN})
    assert rew == {"robot_1": 1.0} and term == {"robot_1": True}
    assert env.agents == [] and env.steps == 6 and info["robot_1"]["coverage"] == 1.0
    assert env.trails()["robot_0"] == ((2, 2), (1, 2), (1, 1), (1, 1), (1, 2), (2, 2))
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


def test_team_reward_gives_every_robot_the_total():
    env = TeamGridEnv(robots=2, layout=TINY, team_reward=True)
    env.reset()
    _, rew, _, _, info = env.step({"robot_0": UP, "robot_1": UP})
    assert rew == pytest.approx({"robot_0": -0.55, "robot_1": -0.55})
    assert info["robot_1"]["reward_bump"] == -0.5 and info["robot_0"]["reward_move"] == -0.05


def test_observation_holds_own_code_and_teammates_tiles():
    env = _env(robots=2, observation="position")
    n = env.free_tile_count
    obs, _ = env.reset()
    e = env.layout.index[env.layout.entrance]
    assert obs == {"robot_0": e * n + e, "robot_1": e * n + e}
    env.step({"robot_0": UP, "robot_1": UP})
    obs = env.step({"robot_0": LEFT, "robot_1": DOWN})[0]
    p0, p1 = env.layout.index[(2, 1)], env.layout.index[(3, 2)]
    assert obs == {"robot_0": p0 * n + p1, "robot_1": p1 * n + p0}
    solo = _env(robots=2, teammates=False)
    assert solo.observation_space("robot_0").n == n


def test_truncation_after_max_steps():
    env = _env(robots=2, max_steps=3)
    env.reset()
    for _ in range(3):
        _, _, term, trunc, _ = env.step({a: LEFT for a in env.agents})
    assert trunc == {"robot_0": True, "robot_1": True} and not any(term.values())
    assert env.agents == []


def test_render_draws_each_trail_in_its_colour():
    env = TeamGridEnv(robots=3, layout="seed-room-a", render_mode="rgb_array", tile_pixels=16)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        if not env.agents:
            break
        env.step({a: int(rng.integers(4)) for a in env.agents})
    frame = env.render()
    assert frame.shape == (8 * 16, 8 * 16, 3) and frame.dtype == np.uint8
    for colour in TEAM_COLOURS[:3]:
        assert (frame == colour).all(axis=2).sum() > 16
    assert not (frame == TEAM_COLOURS[3]).all(axis=2).any()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robots": 5}, "robots must be"),
        ({"robots": 2, "starts": [(1, 1), (1, 1)]}, "two robots on"),
        ({"robots": 2, "starts": [(1, 1)]}, "one .row, col. tile per robot"),
        ({"robots": 1, "starts": [(0, 0)]}, "not a free tile"),
        ({"observation": "map"}, "observation must be"),
        ({"layout": "random"}, "cannot draw a new room"),
    ],
)
def test_bad_arguments_are_refused(kwargs, match):
    kwargs.setdefault("layout", ROOM)
    with pytest.raises(ValueError, match=match):
        TeamGridEnv(**kwargs)


def test_bad_actions_are_refused():
    env = _env(robots=2)
    env.reset()
    with pytest.raises(ValueError, match="missing"):
        env.step({"robot_0": 0})
    with pytest.raises(ValueError, match="robot_1: expected an integer action"):
        env.step({"robot_0": 0, "robot_1": 7})
