"""Parameter-shared PPO on the MuJoCo team (SuperSuit + stable-baselines3) into a run directory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robolab.cli import run_json
from robolab.training import runs
from robolab.training.deep.run import make_vec, resolve_deep, train_deep

SMALL = "######\n#....#\n#....#\n#....#\n##E###"
TINY = {
    "env_kwargs": {"robots": 2, "layout": SMALL, "max_steps": 30},
    "n_envs": 1,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
}


def test_team_vec_env_has_a_slot_per_robot():
    config = resolve_deep("robolab/TeamCleaner-v0", "ppo", overrides=TINY)
    venv = make_vec(config, n_envs=2, training=True)
    try:
        obs = venv.reset()
        assert venv.num_envs == 4 and obs.shape == (4, 8 + 8 + 49 + 3)
        obs, rewards, dones, infos = venv.step(np.zeros((4, 2), dtype=np.float32))
        assert rewards.shape == (4,) and not dones.any()
        assert infos[0]["layout"] == "custom" and "robot_collisions" in infos[0]
    finally:
        venv.close()


def test_tiny_ppo_run_is_evaluated_by_evaluate(tmp_path):
    config = resolve_deep("robolab/TeamCleaner-v0", "ppo", n_timesteps=256, overrides=TINY)
    result = train_deep(config, runs_root=tmp_path, progress=False)
    run = result.run
    assert result.timesteps >= 256
    assert (run / "model.zip").is_file() and (run / "config.yaml").is_file()
    # 2 robots x 30 steps a team episode: the Monitor saw whole episodes of 30 steps.
    rows = runs.read_csv(run / runs.METRICS)
    assert rows and all(r["length"] == 30 for r in rows)
    out = run_json("evaluate", str(run), "--episodes", "1", "--json")
    assert out["robots"] == 2 and out["episodes"] == 1
    assert 0.0 < out["mean_coverage"] <= 1.0
    assert out["mean_seconds"] == pytest.approx(30 * 0.05)
    assert isinstance(out["robot_collisions"], int)


@pytest.mark.slow  # trains, renders and reports: several seconds
def test_train_with_settings_between_options_then_render_and_report(tmp_path, capsys):
    from robolab.cli import main
    from robolab.training.experiments.report import write_report

    room = tmp_path / "small.txt"
    room.write_text(SMALL)
    # key=value settings before and after --algo, as a user may type them
    argv = ["train", "--env", "robolab/TeamCleaner-v0", "env_kwargs.robots=2", "--algo", "ppo"]
    argv += ["n_timesteps=64", f"env_kwargs.layout={room}", "env_kwargs.max_steps=20"]
    argv += ["n_envs=1", "n_steps=32", "batch_size=32", "n_epochs=1"]
    argv += ["--runs", str(tmp_path / "runs"), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    run = Path(summary["run"])
    config = runs.load_config(run)
    assert config["env_kwargs"]["robots"] == 2 and config["n_timesteps"] == 64
    assert summary["timesteps"] == 64
    out = tmp_path / "team.mp4"
    argv = ["render", str(run), "--out", str(out), "--width", "160", "--height", "120", "--json"]
    assert main(argv) == 0
    video = json.loads(capsys.readouterr().out)
    assert video["frames"] == 21 and video["episodes"][0]["seconds"] == pytest.approx(1.0)
    assert out.stat().st_size > 0
    page = write_report(run, progress=lambda m: None)
    assert "<video" in page.read_text() and (run / "video.mp4").is_file()


@pytest.mark.slow  # trains, renders and reports: several seconds
def test_ctrl_c_keeps_a_checkpoint_and_resume_finishes_the_team_run(
    tmp_path, monkeypatch, ctrl_c_after_first_checkpoint
):
    import robolab.training.deep.run as deep

    saved = ctrl_c_after_first_checkpoint
    overrides = {**TINY, "checkpoint_freq": 64}
    config = resolve_deep("robolab/TeamCleaner-v0", "ppo", n_timesteps=256, overrides=overrides)
    result = train_deep(config, runs_root=tmp_path, progress=False)
    # 2 robots = 2 slots: 64 timesteps a rollout of 32 steps; stopped at the next step.
    assert result.interrupted and saved[0] == 64 and 64 <= result.timesteps < 256
    assert not (result.run / "model.zip").exists()
    monkeypatch.undo()
    resumed = deep.resume_deep(result.run, progress=False)
    assert resumed.resumed_from == saved[-1] == result.timesteps
    assert not resumed.interrupted and resumed.timesteps >= 256
    assert (result.run / "model.zip").is_file()
    # Episodes of 30 steps, each logged once (those after the checkpoint were dropped).
    rows = runs.read_csv(result.run / runs.METRICS)
    assert all(r["length"] == 30 for r in rows)
    assert [r["timesteps"] for r in rows] == sorted(r["timesteps"] for r in rows)
