"""PPO on the tile team (robolab/TeamCleanerTiles-v0), started from the shipped single cleaner."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robolab.assets import models_dir
from robolab.cli import run_json
from robolab.training.config import ConfigError
from robolab.training.deep.run import build_model, init_policy, make_vec, resolve_deep, train_deep
from robolab.training.policies import DeepPolicy

PRETRAINED = models_dir() / "pretrained" / "cleaner"
SMALL = "######\n#....#\n#....#\n#....#\n##E###"
TINY = {
    "env_kwargs": {"robots": 2, "layout": SMALL, "max_steps": 8},
    "train_env_kwargs": {"dynamics": "kinematic", "max_episode_steps": 8},
    "n_envs": 1,
    "n_steps": 16,
    "batch_size": 32,
    "n_epochs": 1,
}


def _tiny(**overrides):
    return resolve_deep(
        "robolab/TeamCleanerTiles-v0", "ppo", n_timesteps=64, overrides={**TINY, **overrides}
    )


def test_the_config_starts_from_the_shipped_cleaner():
    config = resolve_deep("robolab/TeamCleanerTiles-v0", "ppo")
    assert config.init_from == "models/pretrained/cleaner"
    assert config.env_kwargs["layout"] == "random"
    assert config.train_env_kwargs["dynamics"] == "kinematic"


def test_init_policy_loads_the_policy_parameters_only():
    config = _tiny()
    venv = make_vec(config, training=True)
    try:
        obs = venv.reset()
        assert venv.num_envs == 2 and obs["maps"].shape == (2, 12, 16, 16)
        model = build_model(config, venv)
        path = init_policy(model, config.init_from)
        assert path.resolve() == (PRETRAINED / "best_policy.json").resolve()
        shipped = DeepPolicy(PRETRAINED)
        ours = model.policy.state_dict()
        for name, value in shipped.policy.state_dict().items():
            assert torch.equal(ours[name], value), name
        # The same actions as the shipped policy on the team's observations.
        mode = model.predict(obs, deterministic=True)[0]
        assert np.array_equal(mode, shipped.source.predict(obs, deterministic=True))
        assert model.policy.optimizer.state_dict()["state"] == {}  # a fresh optimiser
    finally:
        venv.close()


def test_init_from_refuses_other_spaces_and_missing_models(tmp_path):
    config = resolve_deep(
        "robolab/TeamCleaner-v0",
        "ppo",
        overrides={"env_kwargs": {"robots": 2, "layout": SMALL, "max_steps": 8}, "n_envs": 1},
    )
    venv = make_vec(config, training=True)
    try:
        model = build_model(config, venv)
        with pytest.raises(ConfigError, match="observation space"):
            init_policy(model, PRETRAINED)
        with pytest.raises(ConfigError, match="neither a run directory nor a policy file"):
            init_policy(model, tmp_path / "nothing")
        with pytest.raises(ConfigError, match="has no best_policy.json or policy.json"):
            init_policy(model, tmp_path)
    finally:
        venv.close()


def test_a_tiny_run_from_the_shipped_cleaner_is_evaluated_in_mujoco(tmp_path):
    result = train_deep(_tiny(), runs_root=tmp_path, progress=False)
    assert (result.run / "model.zip").is_file()
    out = run_json("evaluate", str(result.run), "--episodes", "1", "--json")
    assert out["robots"] == 2 and out["episodes"] == 1
    assert 0.0 < out["mean_coverage"] <= 1.0
    # 8 team steps of tile moves (1.28 to 2.27 s each, or a refusal), by the team's clock.
    assert 8 * 0.3 <= out["mean_seconds"] <= 8 * 4.5
    assert isinstance(out["robot_collisions"], int)


def test_the_shipped_cleaner_drives_a_team_from_the_command_line():
    out = run_json(
        "evaluate",
        str(PRETRAINED),
        "--env",
        "robolab/TeamCleanerTiles-v0",
        "--layout",
        SMALL,
        "--episodes",
        "1",
    )
    assert out["env"] == "robolab/TeamCleanerTiles-v0" and out["robots"] == 2
    # 12 tiles for two robots: the shipped policy, zero-shot, cleans the small room.
    assert out["reached_95"] == 1 and out["mean_time_to_95"] < 40.0
    with pytest.raises(RuntimeError):  # a team whose robots do not act in its spaces
        run_json("evaluate", str(PRETRAINED), "--env", "robolab/TeamCleaner-v0")
