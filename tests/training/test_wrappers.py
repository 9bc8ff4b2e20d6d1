"""`env_wrapper` specs (RL Zoo's format) resolved by importlib."""

from __future__ import annotations

import gymnasium as gym
import pytest
from gymnasium.wrappers import ClipReward, TimeAwareObservation

import robolab  # noqa: F401
from robolab.training.config import ConfigError, resolve
from robolab.training.wrappers import resolve_wrapper


def test_names_kwargs_and_lists_resolve_in_order() -> None:
    assert resolve_wrapper(None) is None
    for name in ("gymnasium.wrappers:ClipReward", "gymnasium.wrappers.ClipReward"):
        env = resolve_wrapper({name: {"min_reward": 0.0, "max_reward": 0.5}})(
            gym.make("robolab/CartPole-v0")
        )
        assert isinstance(env, ClipReward)
        env.reset(seed=0)
        assert env.step(0)[1] == 0.5  # the alive reward 1, clipped
    env = resolve_wrapper(
        ["gymnasium.wrappers:TimeAwareObservation", {"gymnasium.wrappers:ClipReward": None}]
    )
    with pytest.raises(ValueError, match="ClipReward"):  # ClipReward needs a bound
        env(gym.make("robolab/CartPole-v0"))
    wrapped = resolve_wrapper("gymnasium.wrappers:TimeAwareObservation")(
        gym.make("robolab/CartPole-v0")
    )
    assert isinstance(wrapped, TimeAwareObservation)
    assert wrapped.observation_space.shape == (5,)


@pytest.mark.parametrize(
    "spec, message",
    [
        ("nowhere_module:Thing", "cannot import 'nowhere_module'"),
        ("gymnasium.wrappers:NoSuchWrapper", "has no 'NoSuchWrapper'"),
        ("ClipReward", "must name a class as 'module:Class'"),
        ({"a:B": 1, "c:D": 2}, "must map one wrapper name"),
        ({"gymnasium.wrappers:ClipReward": [1]}, "must be a mapping"),
        (3, "must be a 'module:Class' name"),
    ],
)
def test_bad_specs_are_one_line(spec, message) -> None:
    with pytest.raises(ValueError, match=message):
        resolve_wrapper(spec)


def test_the_config_checks_the_spec_before_training() -> None:
    with pytest.raises(ConfigError, match="cannot import 'x.y'"):
        resolve("robolab/CartPole-v0", "q-learning", overrides={"env_wrapper": "x.y:Z"})
