"""Cleaner envs with ``layout="random"``: a new generated room at every reset."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import robolab  # noqa: F401
from robolab.envs.cleaner import CleanerEnv
from robolab.envs.cleaner_maps import CleanerMapsEnv
from robolab.envs.grid_room import GridRoomEnv
from robolab.generate import load_layout


def _rooms(env: gym.Env, seed: int, episodes: int) -> list[str]:
    names = [env.reset(seed=seed)[1]["layout"]]
    names += [env.reset()[1]["layout"] for _ in range(episodes - 1)]
    return names


@pytest.mark.parametrize("env_id", ["robolab/Cleaner-v0", "robolab/CleanerMaps-v0"])
def test_seed_fixes_the_sequence_of_rooms(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        a = gym.make(env_id, layout="random-6x6")
        b = gym.make(env_id, layout="random-6x6")
    first = _rooms(a, 7, 4)
    assert first == _rooms(b, 7, 4)
    assert len(set(first)) == 4  # a new room each episode
    assert _rooms(a, 8, 4) != first
    # Each room's name regenerates it, and the env runs in that room.
    env = a.unwrapped
    assert env.layout == load_layout(env.layout.name)
    assert env.layout.name.startswith("random-6x6@")
    assert (env.layout.width, env.layout.height) == (8, 8)
    assert env.coverage.free.shape == (8 * 4, 8 * 4)


def test_rooms_differ_in_model_and_coverage_grid() -> None:
    env = CleanerEnv(layout="random")
    env.reset(seed=0)
    first = (env.layout.rows, env.model.ngeom, env.coverage.free.sum())
    env.reset()
    second = (env.layout.rows, env.model.ngeom, env.coverage.free.sum())
    assert first[0] != second[0]
    assert first[1:] != second[1:]
    # The model is the new room's: the robot starts on its entrance and steps in it.
    assert env.robot_tile() == env.layout.entrance
    obs, *_ = env.step(np.array([1.0, 1.0]))
    assert env.observation_space.contains(obs)
    assert env.coverage.free.shape == (env.layout.height * 4, env.layout.width * 4)


def test_fixed_layouts_keep_their_room() -> None:
    env = CleanerEnv(layout="random-6x6@3")
    names = {env.reset(seed=s)[1]["layout"] for s in range(3)}
    assert names == {"random-6x6@3"}
    env = CleanerEnv()
    assert env.reset(seed=0)[1]["layout"] == "seed-room-a"
    model = env.model
    env.reset(seed=1)
    assert env.model is model  # no rebuild for a fixed room


def test_room_params_shape_the_generated_rooms() -> None:
    from robolab.generate import room_params

    env = CleanerMapsEnv(layout="random", room_params={"min_size": 14, "max_size": 16})
    sizes = set()
    for seed in range(4):
        env.reset(seed=seed)
        sizes.add((env.layout.width - 2, env.layout.height - 2))  # interior tiles
        # the room's name with the same parameters regenerates it
        assert env.layout == load_layout(
            env.layout.name, params=room_params({"min_size": 14, "max_size": 16})
        )
    assert all(14 <= w <= 16 and 14 <= h <= 16 for w, h in sizes)
    copy.deepcopy(env).reset(seed=9)  # a copy keeps the source and its parameters
    # a run trained on such rooms plays a built-in layout with its settings
    fixed = CleanerEnv(layout="seed-room-a", room_params={"max_size": 16})
    assert fixed.reset(seed=0)[1]["layout"] == "seed-room-a"
    with pytest.raises(ValueError, match=r"unknown room parameter\(s\) \['max_sise'\]"):
        CleanerEnv(layout="random", room_params={"max_sise": 16})


@pytest.mark.parametrize("cls", [CleanerEnv, CleanerMapsEnv])
def test_copies_carry_the_current_room(cls: type) -> None:
    env = cls(layout="random-6x6")
    env.reset(seed=2)
    env.reset()  # the second room, not the one the constructor builds
    assert env.layout != env.layout_source.default
    for _ in range(5):
        env.step(np.array([0.8, 0.4]))
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for other in copies:
        assert other.layout == env.layout
        assert other.model.ngeom == env.model.ngeom
    rng = np.random.default_rng(0)
    for _ in range(30):
        action = rng.uniform(-1, 1, 2)
        want = env.step(action)
        for other in copies:
            got = other.step(action)
            if isinstance(want[0], dict):
                for key in want[0]:
                    np.testing.assert_array_equal(got[0][key], want[0][key])
            else:
                np.testing.assert_array_equal(got[0], want[0])
            assert got[1:4] == want[1:4]
    # ... and the next room drawn by a copy is the original's next room.
    assert copies[0].reset()[1]["layout"] == env.reset()[1]["layout"]


def test_render_after_a_room_change() -> None:
    env = CleanerEnv(layout="random", render_mode="rgb_array", width=96, height=72)
    env.reset(seed=0)
    frame0 = env.render()
    renderer = env._renderer
    env.reset()
    assert env._renderer is None  # dropped with the old model
    frame1 = env.render()
    assert env._renderer is not None and env._renderer is not renderer
    assert frame1.shape == frame0.shape == (72, 96, 3)
    # The top camera sees a different room.
    assert np.abs(frame1.astype(int) - frame0.astype(int)).mean() > 1.0
    env.close()


@pytest.mark.parametrize("env_id", ["robolab/Cleaner-v0", "robolab/CleanerMaps-v0"])
def test_check_env_with_random_rooms(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id, layout="random", render_mode="rgb_array", width=64, height=48)
        check_env(env.unwrapped)


def test_grid_room_takes_fixed_generated_rooms_only() -> None:
    env = GridRoomEnv(layout="random-6x5@3")
    assert env.layout == load_layout("random-6x5@3")
    env.reset(seed=0)
    for spec in ("random", "random-6x5"):
        with pytest.raises(ValueError, match="observation size depends on the room"):
            GridRoomEnv(layout=spec)
