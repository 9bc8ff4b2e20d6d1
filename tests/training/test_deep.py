"""stable-baselines3 runs: every algorithm on every env it supports, resume, checkpoints."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import robolab
from robolab.cli import main
from robolab.training import runs
from robolab.training.config import ConfigError, DeepConfig
from robolab.training.deep.run import (
    DEEP_ALGOS,
    build_model,
    make_vec,
    resolve_deep,
    resume_deep,
    train_deep,
)
from robolab.training.policies import DeepPolicy
from tests.processes import default_sigint

REPO = Path(__file__).resolve().parents[2]


def intact_checkpoints(run: Path) -> list[tuple[dict, str | None]]:
    """The run's checkpoint manifests, newest first, each with its problem (None: intact)."""
    return [(manifest, problem) for _, manifest, problem in runs.intact_checkpoints(run)]


TINY = {
    "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
    "a2c": {"n_steps": 8},
    "dqn": {
        "learning_starts": 32,
        "batch_size": 16,
        "buffer_size": 1000,
        "train_freq": 8,
        "gradient_steps": 1,
    },
    "sac": {
        "learning_starts": 32,
        "batch_size": 16,
        "buffer_size": 1000,
        "train_freq": 8,
        "gradient_steps": 1,
    },
    "td3": {
        "learning_starts": 32,
        "batch_size": 16,
        "buffer_size": 1000,
        "train_freq": 8,
        "gradient_steps": 1,
    },
}


def _supported(algo: str, env_id: str) -> bool:
    env = gym.make(env_id)
    if isinstance(env.observation_space, gym.spaces.Dict):
        # robolab/CleanerMaps-v0's small maps need its own extractor (the tiny net_arch here
        # would put SB3's NatureCNN on them): test_cleaner_v1_trains_through_its_config.
        return False
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    return not (algo == "dqn" and not discrete) and not (algo in ("sac", "td3") and discrete)


PAIRS = [(a, e) for a in DEEP_ALGOS for e in robolab.ENV_IDS if _supported(a, e)]


def _tiny(env_id: str, algo: str, seed: int = 0, **extra):
    overrides = {
        "n_envs": 1,
        "eval_freq": 64,
        "eval_episodes": 1,
        "checkpoint_freq": 64,
        "max_episode_steps": 40,
        # Exercise VecNormalize too (Box observations only).
        "normalize": algo in ("ppo", "sac") and env_id != "robolab/GridRoom-v0",
        "policy_kwargs": {"net_arch": [16, 16]},
        **TINY[algo],
        **extra,
    }
    return resolve_deep(env_id, algo, overrides=overrides, seed=seed, n_timesteps=160)


def test_the_progress_bar_shows_the_steps_and_the_mean_return(tmp_path, capsys) -> None:
    train_deep(_tiny("robolab/CartPole-v0", "ppo"), runs_root=tmp_path, progress=True)
    err = capsys.readouterr().err
    assert "ppo robolab/CartPole-v0" in err and "160/160" in err and "mean_return=" in err
    train_deep(_tiny("robolab/CartPole-v0", "ppo", seed=1), runs_root=tmp_path, progress=False)
    assert capsys.readouterr().err == ""


def test_the_progress_bar_sets_its_mean_return_once_per_step_that_ends_episodes(
    tmp_path, monkeypatch
) -> None:
    from tqdm import tqdm

    real, shown = tqdm.set_postfix, []

    def set_postfix(bar, *args, **kwargs):
        shown.append(kwargs["mean_return"])
        return real(bar, *args, **kwargs)

    monkeypatch.setattr(tqdm, "set_postfix", set_postfix)
    run = train_deep(_tiny("robolab/CartPole-v0", "ppo"), runs_root=tmp_path, progress=True).run
    rows = runs.read_csv(run / runs.METRICS)
    ends = {r["timesteps"] for r in rows}  # one env: a step ends at most one episode
    assert len(shown) == len(ends) and 5 < len(ends) < 160  # not at every one of 160 steps
    mean = np.mean([r["return"] for r in rows][-100:])
    assert shown[-1] == f"{mean:.1f}"


@pytest.mark.parametrize("algo, env_id", PAIRS)
def test_every_algorithm_trains_on_every_env_it_supports(algo, env_id, tmp_path, capsys) -> None:
    result = train_deep(_tiny(env_id, algo), runs_root=tmp_path, progress=False)
    run = result.run
    assert result.timesteps >= 160 and not result.interrupted
    for name in ("config.yaml", "metrics.csv", "eval.csv", "model.zip", "learning_curve.png"):
        assert (run / name).is_file(), name
    assert any(run.glob("tb_*/events.out.tfevents.*"))
    assert intact_checkpoints(run) and all(
        problem is None for _, problem in intact_checkpoints(run)
    )
    assert main(["evaluate", str(run), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    video = tmp_path / "v.gif"
    assert (
        main(
            [
                "render",
                "--policy",
                str(run),
                "--out",
                str(video),
                "--max-steps",
                "5",
                "--width",
                "64",
                "--height",
                "48",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["frames"] == 6


def test_save_and_load_give_the_same_deterministic_actions(tmp_path) -> None:
    config = _tiny("robolab/CartPoleContinuous-v0", "ppo")
    venv = make_vec(config)
    model = build_model(config, venv, None)
    model.learn(200)
    path = tmp_path / "m.zip"
    model.save(path)
    from stable_baselines3 import PPO

    loaded = PPO.load(path, device="cpu")
    obs = np.random.default_rng(0).normal(size=(20, 4))
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    run = train_deep(config, runs_root=tmp_path, progress=False).run
    first, second = DeepPolicy(run), DeepPolicy(run)
    for o in obs:
        np.testing.assert_array_equal(first(o), second(o))


def _wait_for(predicate, seconds: float = 300.0) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)  # the run goes on meanwhile: look often
    raise AssertionError("timed out")


def test_sigint_then_resume_continues_at_the_saved_timestep(tmp_path) -> None:
    runs_root = tmp_path / "runs"
    cmd = [
        sys.executable,
        "-m",
        "robolab.cli",
        "train",
        "--env",
        "robolab/CartPole-v0",
        "--algo",
        "dqn",
        "--timesteps",
        "4000",
        "--runs",
        str(runs_root),
        "checkpoint_freq=500",
        "eval_freq=0",
        "learning_starts=100",
        "train_freq=16",
        "gradient_steps=1",
        "buffer_size=10000",
    ]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=default_sigint,
    )
    _wait_for(
        lambda: (
            any(runs_root.glob("*/checkpoints/*.json"))
            and len(next(runs_root.glob("*/metrics.csv")).read_text().splitlines()) > 10
        )
    )
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "resume with: robolab train --resume" in out
    run = next(runs_root.iterdir())
    newest, problem = intact_checkpoints(run)[0]
    assert problem is None and "replay_buffer" in newest["files"]
    saved = newest["timesteps"]
    before = runs.read_csv(run / runs.METRICS)
    assert before and before[-1]["timesteps"] <= saved < 4000
    result = subprocess.run(
        [sys.executable, "-m", "robolab.cli", "train", "--resume", str(run), "--json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["resumed_from"] == saved and summary["timesteps"] >= 4000
    after = runs.read_csv(run / runs.METRICS)
    assert after[: len(before)] == before  # every earlier row is kept
    assert after[-1]["timesteps"] > saved
    assert [r["episode"] for r in after] == list(range(1, len(after) + 1))


def test_a_corrupted_latest_checkpoint_falls_back_to_the_previous_one(tmp_path, capsys) -> None:
    config = _tiny("robolab/CartPole-v0", "dqn", checkpoint_freq=50)
    run = train_deep(config, runs_root=tmp_path, progress=False).run
    manifests = intact_checkpoints(run)
    assert len(manifests) >= 2
    newest, previous = manifests[0][0], manifests[1][0]
    (run / "checkpoints" / newest["files"]["model"]).write_bytes(b"half a zip")
    run_config = runs.load_config(run)
    run_config["n_timesteps"] = previous["timesteps"] + 64
    runs.save_config(run, run_config)
    result = resume_deep(run, progress=False)
    assert result.resumed_from == previous["timesteps"]
    assert "does not match its SHA-256" in capsys.readouterr().err


@pytest.mark.parametrize(
    "env_id, algo, message",
    [
        ("robolab/CartPoleContinuous-v0", "dqn", "DQN needs a discrete action space"),
        ("robolab/CartPole-v0", "sac", "SAC needs a continuous action space"),
        ("robolab/CartPole-v0", "td3", "use ppo, a2c or dqn"),
    ],
)
def test_unsupported_pairs_are_refused_with_a_suggestion(
    env_id, algo, message, tmp_path, capsys
) -> None:
    assert main(["train", "--env", env_id, "--algo", algo, "--runs", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_bad_settings_and_bad_resumes(tmp_path, capsys) -> None:
    with pytest.raises(
        ConfigError, match="PPO has no parameter 'n_step' \\(did you mean 'n_steps'\\?\\)"
    ):
        resolve_deep("robolab/CartPole-v0", "ppo", overrides={"n_step": 5})
    with pytest.raises(ConfigError, match="n_envs must be an integer >= 1"):
        resolve_deep("robolab/CartPole-v0", "ppo", overrides={"n_envs": 0})
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "is not a run directory" in capsys.readouterr().err
    run = train_deep(
        _tiny("robolab/CartPoleContinuous-v0", "ppo"), runs_root=tmp_path, progress=False
    ).run
    config = yaml.safe_load((run / "config.yaml").read_text())
    config["env_kwargs"] = {"task": "swingup"}  # a 5-dimensional observation now
    runs.save_config(run, config)
    assert main(["train", "--resume", str(run)]) == 2
    assert "no longer fits the env" in capsys.readouterr().err


# -- runs you can trust: settings checked, damaged files named ---------------------------------------------------------------------
def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    "override, message",
    [
        ("gamma=nan", "gamma must be a number in (0, 1], got 'nan'"),
        ("gamma=.nan", "gamma must be a number in (0, 1], got nan"),
        ("gamma=0", "gamma must be a number in (0, 1], got 0"),
        ("learning_rate=-0.1", "learning_rate must be a number > 0, got -0.1"),
        ("learning_rate=.inf", "learning_rate must be a number > 0, got inf"),
        ("learning_rate=lin_0", "learning_rate schedule 'lin_0' must be lin_X with X a number > 0"),
        ("learning_rate=lin_x", "learning_rate schedule 'lin_x' must be lin_X"),
        ("clip_range=lin_nan", "clip_range schedule 'lin_nan' must be lin_X"),
        ("n_steps=0", "n_steps must be an integer >= 1, got 0"),
        ("batch_size=1.5", "batch_size must be an integer >= 1, got 1.5"),
        ("gae_lambda=2", "gae_lambda must be a number in [0, 1], got 2"),
        ("eval_episodes=0", "eval_episodes must be an integer >= 1, got 0"),
        ("target_return=nan", "target_return must be a finite number, got 'nan'"),
        ("normalize=maybe", "normalize must be true, false or a mapping"),
        ("normalize.clip_obs=0", "normalize.clip_obs must be a number > 0, got 0"),
        ("policy=NoSuchPolicy", "policy 'NoSuchPolicy' is not one of PPO's: MlpPolicy,"),
        ("policy=MlpPolcy", "policy 'MlpPolcy' (did you mean 'MlpPolicy'?)"),
        # nested settings, each against what SB3 or the env hands them to
        ("normalize.norm_ob=true", "normalize (VecNormalize) has no argument 'norm_ob' (did you"),
        ("env_kwargs.tsk=x", "env_kwargs: robolab/CartPoleContinuous-v0 has no argument 'tsk'"),
        ("train_env_kwargs.tsk=x", "train_env_kwargs: robolab/CartPoleContinuous-v0 has no"),
        ("policy_kwargs.net_arc=[64]", "policy_kwargs has no argument 'net_arc' (did you mean"),
        ("policy_kwargs.net_arch.p=[64]", "policy_kwargs.net_arch has no network 'p' (did you"),
        (
            "policy_kwargs=dict(net_arch=dict(pi=[64], v=[64]))",
            "policy_kwargs.net_arch has no network 'v' (did you mean 'vf'?); it takes pi, vf",
        ),
        (
            "policy_kwargs=dict(optimizer_kwargs=dict(betta=3))",
            "policy_kwargs.optimizer_kwargs has no argument 'betta' (did you mean 'betas'?)",
        ),
        (
            "policy_kwargs={features_extractor_class: robolab.training.deep.extractors:MapsExtractor, "
            "features_extractor_kwargs: {feature_dim: 3}}",
            "policy_kwargs.features_extractor_kwargs has no argument 'feature_dim'",
        ),
        (
            "policy_kwargs=dict(net_arch=[",
            "policy_kwargs 'dict(net_arch=[' is not a dict(...) expression",
        ),
    ],
)
def test_bad_deep_settings_are_refused_before_anything_is_made(
    override, message, tmp_path, capsys
) -> None:
    argv = ["train", "--env", "robolab/CartPoleContinuous-v0", "--algo", "ppo"]
    err = _one_line_error(capsys, [*argv, "--runs", str(tmp_path), override])
    assert message in err
    assert not tmp_path.exists() or not any(tmp_path.iterdir())  # no empty run directory


def test_off_policy_settings_are_range_checked() -> None:
    for override, message in [
        ({"buffer_size": 0}, "buffer_size must be an integer >= 1, got 0"),
        ({"learning_starts": -1}, "learning_starts must be an integer >= 0, got -1"),
        ({"tau": 0}, "tau must be a number in (0, 1], got 0"),
        ({"train_freq": [4, "epoch"]}, "train_freq must be an integer >= 1 or [n, 'step'"),
        ({"gradient_steps": 0}, "gradient_steps must be an integer >= 1, got 0"),
        ({"ent_coef": "auto_0"}, "ent_coef schedule 'lin_0' must be lin_X"),
        ({"noise_std": -1}, "noise_std must be a number >= 0, got -1"),
        (
            {"replay_buffer_kwargs": {"handle_timeout": False}},
            "replay_buffer_kwargs has no argument 'handle_timeout' (did you mean "
            "'handle_timeout_termination'?)",
        ),
        ({"policy_kwargs": {"net_arch": {"pi": [8], "vf": [8]}}}, "has no network 'vf'"),
    ]:
        with pytest.raises(ConfigError) as info:
            resolve_deep("robolab/CartPoleContinuous-v0", "sac", overrides=override)
        assert message in str(info.value)
    # What SB3 itself accepts passes: -1 gradient steps, [1, "episode"], a learned ent_coef.
    config = resolve_deep(
        "robolab/CartPoleContinuous-v0",
        "sac",
        overrides={"gradient_steps": -1, "train_freq": [1, "episode"], "ent_coef": "auto_0.1"},
    )
    assert isinstance(config, DeepConfig) and config.algo_kwargs["gradient_steps"] == -1


def test_a_config_round_trips_through_its_run_directory(tmp_path) -> None:
    config = _tiny("robolab/CartPoleContinuous-v0", "ppo")
    run = train_deep(config, runs_root=tmp_path, progress=False).run
    assert DeepConfig.from_dict(runs.load_config(run)) == config
    saved = runs.load_config(run)
    saved["algo_kwargs"]["gamma"] = float("nan")  # an edited config.yaml
    runs.save_config(run, saved)
    err = _resume_error(run)
    assert "gamma must be a number in (0, 1], got nan" in err


def _resume_error(run: Path) -> str:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        assert main(["train", "--resume", str(run)]) == 2
    return buf.getvalue().strip()


def _disk_full_save(self, path, *args, **kwargs):
    import errno

    Path(path).write_bytes(b"PK\x03\x04 half a model")
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_leaves_no_part_files(tmp_path, monkeypatch, capsys) -> None:
    from stable_baselines3.common.base_class import BaseAlgorithm

    monkeypatch.setattr(BaseAlgorithm, "save", _disk_full_save)
    err = _one_line_error(
        capsys,
        [
            "train",
            "--env",
            "robolab/CartPole-v0",
            "--algo",
            "ppo",
            "--timesteps",
            "128",
            "--runs",
            str(tmp_path),
            "n_envs=1",
            "n_steps=32",
            "batch_size=32",
            "n_epochs=1",
            "eval_freq=64",
            "eval_episodes=1",
            "max_episode_steps=20",
            "--json",
        ],
    )
    assert "no space left on" in err and "best_model.zip" in err
    (run,) = tmp_path.iterdir()
    assert [p.name for p in run.rglob("*part*")] == []
    assert not (run / "best_model.zip").exists()


def _trained(tmp_path, algo="ppo", **extra) -> Path:
    config = _tiny("robolab/CartPoleContinuous-v0", algo, **extra)
    return train_deep(config, runs_root=tmp_path, progress=False).run


@pytest.mark.parametrize(
    "damage, message",
    [
        ("best_model.zip", "best_model.zip is not a readable PPO model (truncated or corrupted"),
        ("model.zip", "model.zip is not a readable PPO model (truncated or corrupted"),
        ("best_vecnormalize.pkl", "best_vecnormalize.pkl is not readable normalisation statistics"),
        ("vecnormalize.pkl", "vecnormalize.pkl is not readable normalisation statistics"),
    ],
)
def test_damaged_policy_files_give_one_line(damage, message, tmp_path, capsys) -> None:
    run = _trained(tmp_path)
    for safe in run.glob("*policy*"):  # SB3's own files, read when trusted and alone
        safe.unlink()
    target = run / damage
    if damage.endswith(".zip"):
        target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])  # truncated
    else:
        target.write_bytes(b"garbage, not a pickle")
    argv = ["evaluate", str(run), "--episodes", "1", "--trust-pickles"]
    if damage in ("model.zip", "vecnormalize.pkl"):
        (run / "best_model.zip").unlink()  # the final model is what evaluate falls back to
        (run / "best_vecnormalize.pkl").unlink()
    assert message in _one_line_error(capsys, argv)


@pytest.mark.parametrize(
    "damage, message",
    [
        ("best_policy.safetensors", "best_policy.safetensors does not match its SHA-256"),
        ("best_policy_normalize.npz", "best_policy_normalize.npz does not match its SHA-256"),
        ("best_policy.json", "best_policy.json is not a readable robolab policy"),
        ("policy.safetensors", "policy.safetensors does not match its SHA-256"),
    ],
)
def test_damaged_code_free_files_give_one_line(damage, message, tmp_path, capsys) -> None:
    run = _trained(tmp_path)
    target = run / damage
    target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])  # truncated
    argv = ["evaluate", str(run), "--episodes", "1"]
    if damage.startswith("policy"):
        argv.append("--final")
    assert message in _one_line_error(capsys, argv)


def test_resume_uses_the_runs_torch_threads(tmp_path) -> None:
    import torch

    run = _trained(tmp_path, algo="sac")
    config = runs.load_config(run)
    config["n_timesteps"] = 224
    runs.save_config(run, config)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)  # what torch picks by itself on the 2-core machines
        assert resume_deep(run, progress=False).timesteps >= 224
        assert torch.get_num_threads() == config["torch_threads"] == 1
    finally:
        torch.set_num_threads(threads)


def test_deep_policy_normalizes_only_what_vecnormalize_did(tmp_path) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    obs = np.array([50.0, -0.1, 2.0, -30.0])  # beyond the clip of 10 once normalised
    run = _trained(tmp_path / "a", normalize={"norm_obs": False, "norm_reward": True})
    np.testing.assert_array_equal(DeepPolicy(run).normalize(obs), obs)
    run = _trained(tmp_path / "b")
    policy = DeepPolicy(run)
    with (run / "best_vecnormalize.pkl").open("rb") as f:
        vecnorm: VecNormalize = __import__("pickle").load(f)
    np.testing.assert_allclose(policy.normalize(obs), vecnorm.normalize_obs(obs))
    assert np.abs(policy.normalize(obs)).max() <= vecnorm.clip_obs


def test_a_run_is_locked_while_a_process_writes_it(tmp_path) -> None:
    from robolab.fileio import DirectoryLock

    run = _trained(tmp_path)
    with DirectoryLock(run, "run"):
        err = _resume_error(run)
    assert "is in use by another robolab process" in err
    assert f"(pid {os.getpid()})" in err


def test_evaluations_best_model_and_their_schedule_across_a_resume(tmp_path) -> None:
    config = _tiny(
        "robolab/CartPole-v0", "ppo", checkpoint_freq=32, eval_freq=32, keep_checkpoints=10
    )
    run = train_deep(config, runs_root=tmp_path, progress=False).run
    header = (run / runs.EVAL).read_text().splitlines()[0]
    assert header == "episode,timesteps,mean_return,std_return,success_rate,mean_coverage,wall_time"
    evals = runs.read_csv(run / runs.EVAL)
    assert [e["timesteps"] for e in evals] == [32, 64, 96, 128, 160]
    assert all(e["std_return"] >= 0 and e["wall_time"] > 0 for e in evals)
    assert [p.name for p in run.rglob("*part*")] == []
    # The best model is the model of the (first) evaluation with the highest mean.
    best = max(evals, key=lambda e: e["mean_return"])
    checkpoints = {m["timesteps"]: m for m, _ in intact_checkpoints(run)}
    from stable_baselines3 import PPO

    at_best = PPO.load(run / "checkpoints" / checkpoints[best["timesteps"]]["files"]["model"])
    for name, value in at_best.policy.state_dict().items():
        np.testing.assert_array_equal(DeepPolicy(run).policy.state_dict()[name], value)
    # Resume from 96 (later checkpoints gone): evaluations go on at multiples of eval_freq.
    for step in (128, 160):
        (run / "checkpoints" / f"{step:010d}.json").unlink()
    saved = runs.load_config(run)
    saved["n_timesteps"] = 224
    runs.save_config(run, saved)
    assert resume_deep(run, progress=False).resumed_from == 96
    assert [e["timesteps"] for e in runs.read_csv(run / runs.EVAL)] == [
        32,
        64,
        96,
        128,
        160,
        192,
        224,
    ]


def test_cleaner_v1_trains_through_its_config(tmp_path, capsys) -> None:
    # ppo.yaml names the features extractor as a string; deep.py must import it, and the
    # run's Dict-observation policy must evaluate and load back.
    config = resolve_deep(
        "robolab/CleanerMaps-v0",
        "ppo",
        overrides={
            "n_envs": 1,
            "n_steps": 32,
            "batch_size": 32,
            "n_epochs": 1,
            "eval_freq": 32,
            "eval_episodes": 1,
            "max_episode_steps": 32,
        },
        n_timesteps=64,
    )
    result = train_deep(config, runs_root=tmp_path, progress=False)
    policy = DeepPolicy(result.run)
    assert type(policy.policy.features_extractor).__name__ == "MapsExtractor"
    assert main(["evaluate", str(result.run), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


def test_the_tile_cleaner_trains_in_its_twin_and_is_chosen_in_mujoco(tmp_path, monkeypatch) -> None:
    # train_env_kwargs reach the training envs only; the evaluation env is MuJoCo's.
    import robolab.training.deep.run as deep

    made = []
    real = deep.make_vec

    def spy(config, n_envs=None, seed_offset=0, training=False):
        venv = real(config, n_envs=n_envs, seed_offset=seed_offset, training=training)
        made.append((training, venv.get_attr("unwrapped")[0]._kinematic))
        return venv

    monkeypatch.setattr(deep, "make_vec", spy)
    config = resolve_deep(
        "robolab/CleanerTiles-v0",
        "ppo",
        overrides={
            "n_envs": 1,
            "n_steps": 32,
            "batch_size": 32,
            "n_epochs": 1,
            "eval_freq": 32,
            "eval_episodes": 1,
            "max_episode_steps": 8,
            "env_kwargs": {"layout": "empty-6x6"},
        },
        n_timesteps=64,
    )
    assert config.train_env_kwargs == {"dynamics": "kinematic", "max_episode_steps": 500}
    assert config.deterministic is False
    result = train_deep(config, runs_root=tmp_path, progress=False)
    assert sorted(made) == [(False, False), (True, True)]
    assert len(runs.read_csv(result.run / runs.EVAL)) == 2
    # A sampling policy: repeatable for a seed, and it does sample.
    env = gym.make("robolab/CleanerTiles-v0", layout="empty-6x6")
    obs, _ = env.reset(seed=0)
    first = [int(DeepPolicy(result.run, seed=s)(obs)) for s in (1, 1)]
    assert first[0] == first[1]
    policy = DeepPolicy(result.run, seed=2)
    assert len({int(policy(obs)) for _ in range(40)}) > 1


def test_deterministic_must_be_a_bool() -> None:
    with pytest.raises(ConfigError, match="deterministic must be true or false, got 'no'"):
        resolve_deep("robolab/CartPole-v0", "ppo", overrides={"deterministic": "no"})
    with pytest.raises(ConfigError, match="eval_same_episodes must be true or false, got 1"):
        resolve_deep("robolab/CartPole-v0", "ppo", overrides={"eval_same_episodes": 1})


def test_a_bad_extractor_name_is_refused_before_training(tmp_path) -> None:
    with pytest.raises(ConfigError, match="features_extractor_class .* has no 'Nope'"):
        resolve_deep(
            "robolab/CleanerMaps-v0",
            "ppo",
            overrides={
                "policy_kwargs": {
                    "features_extractor_class": "robolab.training.deep.extractors:Nope"
                }
            },
        )


def test_a_deep_run_applies_its_env_wrapper_in_training_and_evaluation(tmp_path) -> None:
    from robolab.training.policies import load_policy

    config = _tiny(
        "robolab/CartPoleContinuous-v0",
        "ppo",
        env_wrapper="robolab.estimation.observe:KalmanObservation",
    )
    venv = make_vec(config)
    assert type(venv.envs[0]).__name__ == "KalmanObservation"  # SB3 wraps its Monitor
    venv.close()
    run = train_deep(config, runs_root=tmp_path, progress=False).run
    env, _ = load_policy(run)
    assert type(env).__name__ == "KalmanObservation"
    assert yaml.safe_load((run / "config.yaml").read_text())["env_wrapper"] == (
        "robolab.estimation.observe:KalmanObservation"
    )


@pytest.mark.parametrize("same", [True, False])
def test_eval_same_episodes_plays_the_same_episodes_at_every_evaluation(
    tmp_path, monkeypatch, same
) -> None:
    # Record the first observation of every evaluation episode (each eval env's reset).
    from stable_baselines3.common.vec_env import VecEnvWrapper

    import robolab.training.deep.run as deep

    starts: list[np.ndarray] = []

    class Record(VecEnvWrapper):
        def reset(self):
            obs = self.venv.reset()
            starts.append(np.array(obs))
            return obs

        def step_wait(self):
            return self.venv.step_wait()

    make = deep.make_vec

    def make_recorded(config, n_envs=None, seed_offset=0, training=False):
        venv = make(config, n_envs, seed_offset, training)
        return venv if training else Record(venv)

    monkeypatch.setattr(deep, "make_vec", make_recorded)
    config = _tiny(
        "robolab/CartPole-v0",
        "ppo",
        eval_freq=32,
        eval_episodes=3,
        eval_same_episodes=same,
        normalize=False,
    )
    run = train_deep(config, runs_root=tmp_path, progress=False).run
    evals = runs.read_csv(run / runs.EVAL)
    assert len(evals) == len(starts) == 5  # one reset of the eval envs per evaluation
    assert all(e["std_return"] >= 0 for e in evals)
    if same:
        # Three envs, one episode each, from the same three starts every time.
        assert starts[0].shape[0] == 3
        assert len({tuple(row) for row in starts[0]}) == 3
        for later in starts[1:]:
            np.testing.assert_array_equal(later, starts[0])
    else:
        assert starts[0].shape[0] == 1
        assert not np.array_equal(starts[1], starts[0])
