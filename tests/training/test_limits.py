"""The counts a run's settings give have upper bounds, refused with the bound before anything
is built: tabular and deep settings, SB3's sizes, and what a sweep's trials would be given."""

from __future__ import annotations

import pytest

from robolab.training.config import (
    _UPPER,
    MAX_BINS,
    ConfigError,
    resolve,
    resolve_deep,
)
from robolab.training.experiments.spec import SpecError
from robolab.training.experiments.sweep import parse_spec, run_sweep

CARTPOLE = "robolab/CartPole-v0"
TABULAR = [
    "episodes",
    "epsilon_episodes",
    "eval_every",
    "checkpoint_every",
    "eval_episodes",
    "keep_checkpoints",
    "n",
    "action_levels",
    "max_episode_steps",
]
DEEP = [
    "n_envs",
    "n_timesteps",
    "eval_freq",
    "checkpoint_freq",
    "eval_episodes",
    "keep_checkpoints",
    "torch_threads",
    "max_episode_steps",
]


def test_every_bounded_setting_is_listed_here():
    assert set(_UPPER) == set(TABULAR) | set(DEEP)


@pytest.mark.parametrize(
    ("kind", "name"), [("tabular", n) for n in TABULAR] + [("deep", n) for n in DEEP]
)
def test_counts_past_their_bound_are_refused(kind, name):
    high, what = _UPPER[name]
    if kind == "tabular":
        make = lambda value: resolve(CARTPOLE, "n-step-sarsa", overrides={name: value})  # noqa: E731
    else:
        make = lambda value: resolve_deep(CARTPOLE, "ppo", overrides={name: value})  # noqa: E731
    with pytest.raises(ConfigError) as err:
        make(high + 1)
    assert str(err.value) == f"{name} must be at most {high} ({what}), got {high + 1}"
    make(high)  # the bound itself is a valid setting


@pytest.mark.parametrize(
    ("algo", "name", "value", "bound"),
    [
        ("dqn", "buffer_size", 10**12, 100_000_000),
        ("ppo", "n_steps", 10**9, 10_000_000),
        ("ppo", "batch_size", 10**9, 10_000_000),
        ("ppo", "n_epochs", 10**6, 10_000),
        ("td3", "policy_delay", 10**6, 10_000),
        ("sac", "gradient_steps", 10**7, 100_000),
        ("dqn", "train_freq", 10**11, 10_000_000_000),
        ("dqn", "train_freq", [10**11, "step"], 10_000_000_000),
    ],
)
def test_sb3_sizes_past_their_bound_are_refused(algo, name, value, bound):
    # SB3 allocates a rollout or replay buffer of these sizes up front
    env = CARTPOLE if algo in ("dqn", "ppo") else "robolab/CartPoleContinuous-v0"
    with pytest.raises(ConfigError, match=rf"{name} must be at most {bound} \("):
        resolve_deep(env, algo, overrides={name: value})


def test_a_discretised_table_past_its_bound_is_refused():
    bins = {"low": [-1, -1, -1, -1], "high": [1, 1, 1, 1], "bins": [1000, 1000, 1000, 1000]}
    with pytest.raises(
        ConfigError, match=f"make {1000**4} states, and a table has at most {MAX_BINS}"
    ):
        resolve(CARTPOLE, "q-learning", overrides={"bins": bins})


def test_a_sweep_refuses_a_trial_past_a_bound_before_any_runs(tmp_path):
    spec = parse_spec(
        {
            "env": CARTPOLE,
            "algo": "q-learning",
            "overrides": {"episodes": 20, "env_kwargs.frame_skip": [2, 10**9]},
        }
    )
    with pytest.raises(SpecError, match="frame_skip must be at most 1000"):
        run_sweep(spec, tmp_path / "out", log=lambda m: None)
    assert not (tmp_path / "out").exists()


def test_an_estimator_sweep_checks_its_largest_trial_against_memory(tmp_path):
    spec = parse_spec({"estimate": {"runs": [10, 10**7], "steps": 10**6}, "seeds": 1})
    with pytest.raises(SpecError, match="more than this machine's") as err:
        run_sweep(spec, tmp_path / "out", log=lambda m: None)
    assert "10000000 runs x 1000000 steps" in str(err.value)
    assert not (tmp_path / "out").exists()
