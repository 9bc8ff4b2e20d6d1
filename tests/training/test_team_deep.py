"""Parameter-shared PPO on the MuJoCo team (SuperSuit + stable-baselines3) into a run directory."""

from __future__ import annotations

import numpy as np
import pytest

from robolab.cli import run_json
from training import runs
from training.config import ConfigError
from training.deep import make_vec, resolve_deep, train_deep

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


def test_team_run_refuses_periodic_evaluation():
    config = resolve_deep(
        "robolab/TeamCleaner-v0", "ppo", n_timesteps=64, overrides={**TINY, "eval_freq": 100}
    )
    with pytest.raises(ConfigError, match="eval_freq=0"):
        train_deep(config, runs_root="/nonexistent", progress=False)
