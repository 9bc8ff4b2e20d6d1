"""The tile policy on the wheels (robolab.controllers.TileMoveDriver) and DAgger into a PPO run
directory (robolab.training.deep.distill)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import robolab  # noqa: F401  (registers the ids)
from robolab.assets import models_dir
from robolab.cli import main, run_json
from robolab.controllers import TileMoveDriver
from robolab.training.cleaning import run_episode
from robolab.training.config import ConfigError
from robolab.training.deep.distill import DaggerSettings, distill, tile_teacher
from robolab.training.deep.distill import main as distill_main

PRETRAINED = models_dir() / "pretrained" / "cleaner"


def test_the_tile_policy_on_wheels_cleans_as_it_does_on_tile_moves() -> None:
    # The shipped cleaner's mode on seed-room-a, seed 0: 95 % at 61.8 s on tile moves in
    # MuJoCo (tests/training/test_pretrained.py); driven here one 50 ms wheel command at a
    # time (measured: 60.8 s, 42 moves; the rangefinders' noise is drawn every control step
    # here, once a move there, so the two runs part a little).
    env = gym.make("robolab/CleanerMaps-v0", layout="seed-room-a", max_episode_steps=3000)
    teacher = tile_teacher(env, "pretrained:cleaner", deterministic=True)
    episode = run_episode(env, teacher, seed=0)
    assert episode.reached_goal and episode.time_to_goal == pytest.approx(61.8, abs=2.0)
    assert 35 <= teacher.decisions <= 50  # one decision a tile move, not one a control step
    assert episode.collisions_per_minute <= 1.0


def test_the_driver_asks_its_tile_policy_once_a_move() -> None:
    # Forward only, in an empty room: each call of the tile policy is one tile ahead.
    env = gym.make("robolab/CleanerMaps-v0", layout="empty-6x6", reset_noise_scale=0.0)
    seen: list[int] = []

    def forward(obs):
        seen.append(obs["vector"].shape[0])
        return 0

    driver = TileMoveDriver(env, forward)
    obs, _ = env.reset(seed=0)
    driver.reset()
    for _ in range(100):
        obs, *_ = env.step(driver(obs))
    # 5 s at 0.4 m/s is about four 0.5 m tiles; the tile policy's vector is the tile env's
    assert 2 <= driver.decisions <= 6 and set(seen) == {8 + 4 + 1}
    assert np.all(np.abs(driver(obs)) <= 1.0)


def test_the_teacher_needs_the_wheels_and_the_maps_it_was_trained_on() -> None:
    tiles = gym.make("robolab/CleanerTiles-v0", layout="seed-room-a")
    with pytest.raises(ValueError, match="drives the continuous maps cleaner"):
        tile_teacher(tiles, PRETRAINED)
    flat = gym.make("robolab/CleanerMaps-v0", observation="flat")
    with pytest.raises(ValueError, match="needs the maps observation"):
        TileMoveDriver(flat, lambda obs: 0)
    seen = gym.make("robolab/CleanerMaps-v0", layout="seed-room-a", obstacles="seen")
    with pytest.raises(ConfigError, match="trained with obstacles='known'"):
        tile_teacher(seen, PRETRAINED)


def test_bad_distillation_settings_are_one_line(tmp_path, capsys) -> None:
    for argv, words in (
        (["--teacher", "pretrained:cleanr"], "unknown shipped policy 'pretrained:cleanr'"),
        (["--teacher", "pretrained:cleaner", "--rounds", "0"], "rounds must be an integer >= 1"),
        (["--teacher", str(tmp_path)], "is not a run directory"),
        (["--teacher", "pretrained:cleaner", "--beta", "2"], "beta must be a number in [0, 1]"),
    ):
        with pytest.raises(SystemExit) as stop:
            distill_main([*argv, "--runs", str(tmp_path / "runs")])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err
    assert not (tmp_path / "runs").exists()  # refused before any run directory


@pytest.mark.slow
def test_a_tiny_distillation_is_a_run_that_evaluate_and_init_from_take(tmp_path, capsys) -> None:
    settings = DaggerSettings(
        teacher="pretrained:cleaner",
        rounds=2,
        episodes=1,
        max_episode_steps=60,
        updates=3,
        eval_episodes=1,
        run_max_episode_steps=40,
    )
    run = distill(settings, tmp_path / "runs", progress=False)
    assert json.loads((run / "distill.json").read_text())["rounds"] == 2
    rows = (run / "eval.csv").read_text().splitlines()
    assert len(rows) == 3  # a header and a row per round
    assert (run / "best_policy.json").is_file() and (run / "policy.json").is_file()
    result = run_json("evaluate", str(run), "--layout", "seed-room-a", "--episodes", "1")
    assert result["env"] == "robolab/CleanerMaps-v0" and result["mean_steps"] == 40
    argv = ["train", "--env", "robolab/CleanerMaps-v0", "--algo", "ppo", "--runs", str(tmp_path)]
    argv += [
        f"init_from={run}",
        "env_kwargs.tile_pose=true",
        "n_timesteps=64",
        "n_envs=1",
        "n_steps=64",
        "batch_size=64",
    ]
    argv += ["n_epochs=1", "eval_freq=0", "checkpoint_freq=0", "max_episode_steps=30", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["timesteps"] == 64
