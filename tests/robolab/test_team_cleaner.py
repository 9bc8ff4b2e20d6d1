"""The team of MuJoCo cleaners (robolab.envs.team_cleaner) and its team walk follower."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from robolab.controllers import TeamWalkFollower, TileWalkFollower, team_walks
from robolab.envs.team_cleaner import TeamCleanerEnv
from robolab.layouts import parse

# A one-tile corridor (row 1, columns 1..5) with the entrance below its west end.
CORRIDOR = parse("#######\n#.....#\n#E#####", "corridor")
# A 4 x 3 room, entrance in the south wall.
SMALL = parse("######\n#....#\n#....#\n#....#\n##E###", "small")
STOP = np.zeros(2, dtype=np.float32)


def test_parallel_api():
    parallel_api_test(TeamCleanerEnv(robots=2, layout=SMALL, max_steps=40), num_cycles=50)


def test_parallel_seed():
    parallel_seed_test(lambda: TeamCleanerEnv(robots=2, layout=SMALL, max_steps=30), num_cycles=40)


def test_spaces_are_the_same_for_every_agent():
    env = TeamCleanerEnv(robots=3, layout=SMALL)
    dims = {env.observation_space(a).shape for a in env.possible_agents}
    # Cleaner-v0's 8 + 8 rangefinders + 7 x 7 patch, and 3 numbers per teammate.
    assert dims == {(8 + 8 + 49 + 3 * 2,)}
    assert len({env.action_space(a).shape for a in env.possible_agents}) == 1


def test_the_team_steps_as_a_single_cleaner():
    # One control step of 50 ms (5 physics steps of 10 ms), the same as Cleaner-v0's.
    from robolab.envs.cleaner import CleanerEnv

    team, single = TeamCleanerEnv(robots=2, layout=SMALL), CleanerEnv(layout=SMALL)
    assert team.dt == single.dt == pytest.approx(0.05)
    assert team.model.opt.timestep == single.model.opt.timestep == pytest.approx(0.01)


def test_robots_enter_one_after_another():
    env = TeamCleanerEnv(robots=2, layout=SMALL, sensor_noise=0.0)
    obs, info = env.reset(seed=0)
    assert info["robot_0"]["in_room"] and not info["robot_1"]["in_room"]
    assert info["robot_0"]["tile"] == SMALL.entrance
    assert obs["robot_0"][-1] == 0.0  # robot 1 is not in the room yet
    entered_at = None
    for step in range(100):
        obs, _, _, _, info = env.step({"robot_0": np.ones(2), "robot_1": np.ones(2)})
        if info["robot_1"]["in_room"]:
            entered_at = step
            break
    assert entered_at is not None and entered_at > 5  # robot 0 first drove off the entrance
    assert info["robot_1"]["tile"] == SMALL.entrance
    x0, y0 = env.robot_position(0)
    x1, y1 = env.robot_position(1)
    assert np.hypot(x1 - x0, y1 - y0) >= 0.45
    # Robot 1 sees robot 0 ahead of it (both face north, into the room).
    ahead, left, present = obs["robot_1"][-3:]
    assert present == 1.0 and ahead > 0.4 and abs(left) < 0.1


def test_collision_by_hand_is_reported_for_both():
    env = TeamCleanerEnv(
        robots=2, layout=CORRIDOR, starts=[(1, 1), (1, 4)], sensor_noise=0.0, reset_noise_scale=0.0
    )
    obs, info = env.reset(seed=0)
    driver = TileWalkFollower(env, [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5)])
    first_range = None
    touched = []
    for _ in range(200):
        a = driver(obs["robot_0"])
        obs, rewards, _, _, info = env.step({"robot_0": a, "robot_1": STOP})
        heading = np.arctan2(obs["robot_0"][3], obs["robot_0"][2])
        if first_range is None and abs(heading) < 0.05:
            # Facing east: range_0 sees robot 1 (its shell at 1.5 m from robot 0's centre less
            # its radius), not the east wall at 2.5 m.
            first_range = obs["robot_0"][8]
        if info["robot_0"]["touching"]:
            touched.append(info)
            if len(touched) > 5:
                break
    assert first_range is not None and first_range < 1.5
    assert touched, "robot 0 never reached robot 1"
    last = touched[-1]
    assert last["robot_0"]["touching"] == ["robot_1"]
    assert last["robot_1"]["touching"] == ["robot_0"]
    assert last["robot_0"]["robot_collisions"] == 1 and last["robot_1"]["robot_collisions"] == 1
    assert last["robot_0"]["collisions"] == 1 and last["robot_1"]["collisions"] == 1
    assert last["robot_0"]["reward_collision"] == pytest.approx(-0.1)
    assert last["robot_1"]["reward_collision"] == pytest.approx(-0.1)
    # The team's counts: one robot-robot contact (not one per robot), two contacts in all.
    assert env.collision_counts() == (1, 2) and env.robot_collisions("robot_1") == 1


def _run_corridor(first_cleans: bool) -> tuple[float, float, int, int]:
    """Robot 0 cleans (1, 2)-(1, 3) and back (or stands), then robot 1 drives over (1, 3)."""
    env = TeamCleanerEnv(robots=2, layout=CORRIDOR, starts=[(1, 1), (1, 5)], sensor_noise=0.0)
    obs, _ = env.reset(seed=0)
    start_count = env.coverage.count
    first = TileWalkFollower(env, [(1, 1), (1, 2), (1, 3), (1, 2), (1, 1)])
    second = TileWalkFollower(env, [(1, 5), (1, 4), (1, 3)])
    cleaned = [0.0, 0.0]
    for _ in range(600):
        if first_cleans and not first.finished:
            actions = {"robot_0": first(obs["robot_0"]), "robot_1": STOP}
        else:
            actions = {"robot_0": STOP, "robot_1": second(obs["robot_1"])}
            if second.finished:
                break
        obs, _, _, _, info = env.step(actions)
        cleaned[0] += info["robot_0"]["reward_clean"]
        cleaned[1] += info["robot_1"]["reward_clean"]
    return cleaned[0], cleaned[1], env.coverage.count - start_count, env.coverage.total


def test_shared_coverage_is_counted_once():
    alone0, alone1, _, _ = _run_corridor(first_cleans=False)
    c0, c1, new_cells, total = _run_corridor(first_cleans=True)
    assert alone0 == 0.0 and alone1 > 1.5  # robot 1 alone cleans about two tiles
    # After robot 0 cleaned tile (1, 3), robot 1 is not rewarded for it again (measured:
    # 1.81 tiles alone, 1.19 after robot 0).
    assert c1 < alone1 - 0.5
    # The rewards (tiles of 4 x 4 cells) add up to the cells the team grid counted: once.
    assert (c0 + c1) * 16 == pytest.approx(new_cells)
    assert new_cells < total


def test_follower_cleans_a_small_room_without_robot_collisions():
    env = TeamCleanerEnv(robots=2, layout=SMALL, coverage_goal=1.0, max_steps=1500)
    walks = team_walks(SMALL, 2)
    for walk in walks:
        assert walk[0] == walk[-1] == SMALL.entrance
    follower = TeamWalkFollower(env, walks)
    obs, _ = env.reset(seed=0)
    worst_gap = np.inf
    while env.agents:
        obs, _, _, _, info = env.step(follower(obs))
        if env.in_room("robot_0") and env.in_room("robot_1"):
            (x0, y0), (x1, y1) = env.robot_position(0), env.robot_position(1)
            worst_gap = min(worst_gap, float(np.hypot(x1 - x0, y1 - y0)))
    assert env.collision_counts() == (0, 0)  # robot-robot, and all contacts
    assert env.coverage.fraction > 0.95
    # both came back and left through the entrance
    assert env.has_left("robot_0") and env.has_left("robot_1")
    assert worst_gap > 0.34  # never closer than two robot radii


def test_team_reward_gives_everyone_the_total():
    kwargs = dict(robots=2, layout=SMALL, sensor_noise=0.0)
    own, team = TeamCleanerEnv(**kwargs), TeamCleanerEnv(team_reward=True, **kwargs)
    obs_o, _ = own.reset(seed=3)
    team.reset(seed=3)
    actions = {"robot_0": np.ones(2), "robot_1": np.ones(2)}
    for _ in range(10):
        _, r_own, _, _, _ = own.step(actions)
        _, r_team, _, _, _ = team.step(actions)
    total = r_own["robot_0"] + r_own["robot_1"]
    assert r_team["robot_0"] == pytest.approx(total) == pytest.approx(r_team["robot_1"])


def test_render_and_pickle():
    env = TeamCleanerEnv(robots=2, layout=SMALL, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.std() > 0
    copy = pickle.loads(pickle.dumps(env))
    assert copy.possible_agents == env.possible_agents and copy.layout == env.layout
    env.close()


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"robots": 5}, "robots"),
        ({"robots": 2, "starts": [(1, 1)]}, "one tile per robot"),
        ({"robots": 2, "starts": [(1, 1), (1, 1)]}, "different"),
        ({"robots": 2, "starts": [(0, 0), (1, 1)]}, "not a free tile"),
        ({"render_mode": "human"}, "rgb_array"),
    ],
)
def test_bad_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        TeamCleanerEnv(layout=SMALL, **kwargs)


def test_leave_from_the_entrance_only():
    env = TeamCleanerEnv(robots=2, layout=SMALL, starts=[(2, 2), (4, 2)], sensor_noise=0.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="leaves from the entrance"):
        env.leave("robot_0")
    env.leave("robot_1")  # it starts on the entrance (4, 2)
    _, _, terminations, truncations, info = env.step({"robot_0": STOP, "robot_1": STOP})
    assert terminations == {"robot_0": False, "robot_1": True}
    assert not info["robot_1"]["in_room"] and env.agents == ["robot_0"]
    assert info["robot_0"]["coverage"] > 0


def test_aec_form_from_pettingzoo_conversion():
    from pettingzoo.test import api_test
    from pettingzoo.utils.conversions import parallel_to_aec

    api_test(parallel_to_aec(TeamCleanerEnv(robots=2, layout=SMALL, max_steps=20)), num_cycles=30)


def test_cli_takes_team_settings_anywhere_on_the_line(capsys):
    from robolab.cli import main

    argv = ["evaluate", "random", "--env", "robolab/TeamCleaner-v0", "env_kwargs.robots=3"]
    argv += ["--episodes", "1", "env_kwargs.max_steps=5", "--json", "env_kwargs.sensor_noise=0"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robots"] == 3 and out["mean_seconds"] == pytest.approx(5 * 0.05)
    with pytest.raises(SystemExit):  # anything else unknown is still argparse's error
        main(["evaluate", "random", "--env", "robolab/TeamCleaner-v0", "--bogus"])
    assert "unrecognized arguments: --bogus" in capsys.readouterr().err
