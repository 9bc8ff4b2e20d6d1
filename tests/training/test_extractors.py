from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import robolab  # noqa: F401
from robolab.training.deep.extractors import MapsExtractor, resolve_class


def _space(scales: int = 4, size: int = 24) -> gym.spaces.Dict:
    return gym.spaces.Dict(
        {
            "maps": gym.spaces.Box(0, 255, (3 * scales, size, size), np.uint8),
            "vector": gym.spaces.Box(-1, 1, (12,), np.float32),
        }
    )


def test_output_is_cnn_features_then_the_vector() -> None:
    torch.manual_seed(0)
    extractor = MapsExtractor(_space(), cnn_dim=64)
    assert extractor.features_dim == 64 + 12
    obs = {"maps": torch.rand(5, 12, 24, 24), "vector": torch.rand(5, 12) * 2 - 1}
    out = extractor(obs)
    assert out.shape == (5, 76)
    torch.testing.assert_close(out[:, 64:], obs["vector"])


def test_first_layer_is_grouped_by_scale() -> None:
    torch.manual_seed(0)
    extractor = MapsExtractor(_space(scales=4), per_scale=8)
    first = extractor.cnn[0]
    maps = torch.rand(1, 12, 24, 24)
    before = first(maps)
    changed = maps.clone()
    changed[:, 3:6] = torch.rand(1, 3, 24, 24)  # scale 1 only
    after = first(changed)
    # Only scale 1's eight feature maps see its channels.
    torch.testing.assert_close(after[:, :8], before[:, :8])
    torch.testing.assert_close(after[:, 16:], before[:, 16:])
    assert not torch.allclose(after[:, 8:16], before[:, 8:16])


def test_resolve_class_by_name() -> None:
    assert resolve_class("robolab.training.deep.extractors:MapsExtractor") is MapsExtractor
    assert resolve_class("robolab.training.deep.extractors.MapsExtractor") is MapsExtractor
    with pytest.raises(ValueError, match="features_extractor_class .* has no 'NoSuchThing'"):
        resolve_class("robolab.training.deep.extractors:NoSuchThing")
    with pytest.raises(ValueError, match="name a class as 'module:Class'"):
        resolve_class("MapsExtractor")


def test_ppo_multi_input_policy_trains_on_cleaner_v1() -> None:
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gym.make("robolab/CleanerMaps-v0", max_episode_steps=64)
    model = PPO(
        "MultiInputPolicy",
        env,
        n_steps=64,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"features_extractor_class": MapsExtractor, "net_arch": [32]},
    )
    model.learn(128)
    assert model.num_timesteps == 128
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
