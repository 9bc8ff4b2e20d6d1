"""Cleaning evaluation (training/cleaning.py) and ``robolab evaluate/render --layout``.

Figures measured (seed 0, Cleaner-v0 physics of issue 11: 5 steps of 10 ms a control step):
on WIDE (4 x 3 free tiles) the exact-walk follower reaches 95 % at 20.35 s (407 control steps
of 0.05 s), the boustrophedon follower at 25.85 s; on SQUARE (3 x 3) the exact walk reaches it
at 19.75 s and boustrophedon's walk ends at 93.75 %.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import robolab  # noqa: F401  (registers the ids)
from robolab.cli import main
from robolab.generate import load_layout
from robolab.layouts import get_layout
from robolab.training.cleaning import (
    CleaningEpisode,
    check_layout_policy,
    evaluate_cleaning,
    follower_episode,
    format_cleaning,
    is_cleaner_env,
    make_cleaning_env,
    run_episode,
)

ROOM = get_layout("empty-6x6")
WIDE = "######\n#....#\n#....#\n#....#\n##E###"
SQUARE = "#####\n#...#\n#...#\n#...#\n##E##"


def test_a_follower_episode_rises_to_the_goal_and_times_it_by_the_clock() -> None:
    episode = follower_episode("exact", get_layout(WIDE), 0)
    assert episode.terminated and episode.reached_goal
    assert np.all(np.diff(episode.coverage) >= 0)  # cleaned floor stays cleaned
    crossed = int(np.argmax(episode.coverage >= 0.95))
    assert episode.coverage[crossed - 1] < 0.95 <= episode.coverage[crossed]
    assert episode.time_to_goal == episode.times[crossed] == episode.seconds
    # Cleaner-v0: one step is one control step of 0.05 s, so here the clock is steps x dt
    assert episode.time_to_goal == pytest.approx(episode.steps * 0.05)
    assert episode.time_to_goal == pytest.approx(20.0, abs=1.0)
    assert episode.total_collisions == 0 and episode.collisions_per_minute == 0.0
    assert follower_episode("exact", get_layout(WIDE), 0) is episode  # one run per process


def test_tile_moves_are_timed_by_the_clock_and_collisions_per_minute_counted() -> None:
    # Straight ahead from the entrance: 6 moves of 1.3 s to the far wall, then 2 bumps of
    # 0.4 s into it (the kinematic twin's table), each a collision.
    env = gym.make(
        "robolab/CleanerTiles-v0", layout=ROOM, dynamics="kinematic", max_episode_steps=8
    )
    episode = run_episode(env, lambda obs: 0, seed=0)
    assert episode.steps == 8 and episode.truncated and not episode.reached_goal
    assert np.allclose(np.diff(episode.times), [1.3] * 6 + [0.4] * 2)
    assert list(episode.collisions) == [0] * 7 + [1, 2]
    assert episode.seconds == pytest.approx(8.6)  # not 8 steps x 0.05 s
    assert episode.collisions_per_minute == pytest.approx(2 / (8.6 / 60))
    assert episode.time_to_goal is None


def test_a_robot_that_cleans_nothing_new_is_stopped_as_stalled() -> None:
    env = gym.make("robolab/Cleaner-v0", layout=ROOM, max_episode_steps=1000)
    still = run_episode(env, lambda obs: np.zeros(2, np.float32), seed=0, stall_seconds=2.0)
    assert still.extra["stalled"] and still.truncated and still.metrics()["stalled"]
    assert still.seconds == pytest.approx(2.0, abs=0.06) and still.steps < 50
    moving = run_episode(env, lambda obs: np.ones(2, np.float32), seed=0, max_seconds=1.0)
    assert not moving.extra["stalled"] and moving.seconds == pytest.approx(1.0)


def test_metrics_of_a_hand_made_trace() -> None:
    episode = CleaningEpisode(
        seed=3,
        goal=0.95,
        times=np.array([0.0, 30.0, 60.0, 90.0]),
        coverage=np.array([0.1, 0.5, 0.96, 0.97]),
        collisions=np.array([0, 1, 2, 3]),
        episode_return=1.0,
        terminated=False,
        truncated=True,
    )
    m = episode.metrics()
    assert m["time_to_goal"] == 60.0 and m["reached_goal"]
    assert m["collisions"] == 3 and m["collisions_per_minute"] == pytest.approx(2.0)
    assert m["steps"] == 3 and m["seconds"] == 90.0 and m["coverage"] == 0.97


def test_ratios_against_the_followers() -> None:
    exact = evaluate_cleaning("exact", WIDE, episodes=1, seed=0)
    assert exact["time_over_exact"] == 1.0 and exact["notes"] == []
    t_exact = exact["followers"]["exact"]["mean_time_to_goal"]
    t_sweep = exact["followers"]["boustrophedon"]["mean_time_to_goal"]
    assert exact["mean_time_to_goal"] == t_exact == pytest.approx(20.0, abs=1.0)
    assert t_sweep == pytest.approx(25.55, abs=1.0)
    assert exact["time_over_boustrophedon"] == pytest.approx(t_exact / t_sweep)
    assert exact["reached_fraction"] == 1.0
    assert "1.00x the exact follower" in format_cleaning(exact)
    # A follower that misses the goal: its ratio is None, and the notes say why.
    square = evaluate_cleaning("exact", SQUARE, episodes=1, seed=0)
    assert square["time_over_exact"] == 1.0 and square["time_over_boustrophedon"] is None
    assert square["followers"]["boustrophedon"]["mean_coverage"] < 0.95
    assert square["notes"] == [
        "the boustrophedon follower reached 95% coverage in 0% of the episodes: no ratio against it"
    ]


def test_which_envs_and_policies_take_another_layout(tmp_path) -> None:
    assert is_cleaner_env("robolab/CleanerTiles-v0") and is_cleaner_env("robolab/Cleaner-v0")
    assert not is_cleaner_env("robolab/GridRoom-v0") and not is_cleaner_env("robolab/Nope-v0")
    with pytest.raises(ValueError, match="robolab/CartPole-v0 is not one: drop --layout"):
        check_layout_policy("random", "robolab/CartPole-v0")
    run = tmp_path / "tabular"
    run.mkdir()
    (run / "config.yaml").write_text(
        yaml.safe_dump({"env": "robolab/CleanerDiscrete-v0", "algo": "q-learning", "seed": 0})
    )
    with pytest.raises(ValueError, match="tabular q-learning run: its states are the tiles"):
        check_layout_policy(str(run), "robolab/CleanerDiscrete-v0")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A few hundred timesteps of PPO on the tile cleaner, trained kinematic on empty-6x6."""
    import contextlib
    import io

    root = tmp_path_factory.mktemp("runs")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(
            [
                "train",
                "--env",
                "robolab/CleanerTiles-v0",
                "--algo",
                "ppo",
                "--timesteps",
                "128",
                "--runs",
                str(root),
                "--json",
                "env_kwargs.layout=empty-6x6",
                "train_env_kwargs.dynamics=kinematic",
                "eval_freq=0",
                "checkpoint_freq=0",
                "n_envs=1",
                "n_steps=64",
                "batch_size=64",
                "n_epochs=1",
                "max_episode_steps=6",
            ]
        )
    assert code == 0
    return Path(json.loads(out.getvalue())["run"])


@pytest.mark.slow
def test_evaluate_a_run_on_another_layout_in_mujoco(tiny_run, capsys) -> None:
    env, _, env_id = make_cleaning_env(tiny_run, load_layout("random-6x6@3"))
    assert env_id == "robolab/CleanerTiles-v0"
    assert env.unwrapped.layout.name == "random-6x6@3"
    # evaluated in MuJoCo: the run's train_env_kwargs (kinematic) are not used
    assert env.spec.kwargs.get("dynamics", "mujoco") == "mujoco"
    env.close()

    argv = ["evaluate", str(tiny_run), "--layout", WIDE, "--episodes", "1"]
    assert main([*argv, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["layout"] == "custom" and result["env"] == "robolab/CleanerTiles-v0"
    assert result["episodes"] == 1 and result["mean_steps"] <= 6  # the run's own step limit
    (m,) = result["episode_metrics"]
    assert 0 < m["coverage"] < 0.95 and m["seconds"] > 6 * 0.05  # moves, by the clock
    # a tiny policy does not clean the room: no time to goal, no ratios, and a note
    assert result["mean_time_to_goal"] is None and result["time_over_exact"] is None
    assert result["followers"]["exact"]["reached_fraction"] == 1.0
    assert result["notes"] == ["the policy never reached 95% coverage: no time ratios"]
    assert main(argv) == 0
    table = capsys.readouterr().out
    assert "layout custom" in table and "boustrophedon follower" in table


@pytest.mark.slow
def test_render_a_run_on_another_layout(tiny_run, tmp_path, capsys) -> None:
    out = tmp_path / "clean.gif"
    argv = ["render", "--policy", str(tiny_run), "--layout", "empty-6x6", "--max-steps", "2"]
    argv += ["--width", "64", "--height", "64", "--out", str(out), "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["frames"] > 1 and out.is_file()


def test_layout_on_a_non_cleaner_env_is_one_line(capsys) -> None:
    argv = ["evaluate", "random", "--env", "robolab/CartPole-v0", "--layout", "seed-room-a"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "robolab/CartPole-v0 takes no layout" in err
