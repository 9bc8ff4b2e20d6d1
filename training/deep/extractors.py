"""Small features extractors for stable-baselines3's ``MultiInputPolicy`` on robolab's Dict observations.

:class:`MapsExtractor` encodes ``robolab/CleanerMaps-v0``'s ``{"maps", "vector"}`` observation: a
scale-grouped CNN on the maps (each scale's three channels convolved on their own first, as
the scale-grouped CNN of Jonnarth et al., ICML 2024) and the vector passed through as it is,
concatenated. It is sized for a 2-core CPU: on CleanerMaps-v0's 12 x 16 x 16 maps 0.27 M
multiply-adds a sample (0.06 M grouped convolution, 0.15 M second convolution, 0.07 M linear),
0.60 M on 12 x 24 x 24, against 1.36 M for SB3's NatureCNN on a 6 x 40 x 40 input.

Use it from a config as
``policy_kwargs: "dict(features_extractor_class='robolab.training.deep.extractors:MapsExtractor')"`` (a class
named by ``module:attr`` is resolved by :func:`resolve_class`), or in code::

    PPO("MultiInputPolicy", env, policy_kwargs={"features_extractor_class": MapsExtractor})
"""

from __future__ import annotations

import gymnasium as gym
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from robolab.training.wrappers import import_named

__all__ = ["MapsExtractor", "resolve_class"]


def resolve_class(name: str) -> type:
    """The class named ``"package.module:Class"`` (or ``"package.module.Class"``)."""
    return import_named(name, "features_extractor_class")


class MapsExtractor(BaseFeaturesExtractor):
    """CNN on ``observations["maps"]`` (C x m x m, C = 3 x scales) + the vector, concatenated.

    Layers: 3x3 stride-2 convolution grouped by scale (``per_scale`` channels out per scale),
    3x3 stride-2 convolution to ``channels``, flatten, linear to ``cnn_dim``, ReLU after each;
    the output is ``cnn_dim`` + the vector's length features.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        cnn_dim: int = 128,
        per_scale: int = 8,
        channels: int = 32,
    ) -> None:
        maps = observation_space["maps"]
        vector = observation_space["vector"]
        c, h, w = maps.shape
        if c % 3:
            raise ValueError(f"maps must have 3 channels per scale, got {c}")
        scales = c // 3
        vector_dim = int(vector.shape[0])
        super().__init__(observation_space, features_dim=cnn_dim + vector_dim)
        self.cnn = nn.Sequential(
            nn.Conv2d(c, per_scale * scales, 3, stride=2, padding=1, groups=scales),
            nn.ReLU(),
            nn.Conv2d(per_scale * scales, channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with th.no_grad():
            flat = self.cnn(th.zeros(1, c, h, w)).shape[1]
        self.linear = nn.Sequential(nn.Linear(flat, cnn_dim), nn.ReLU())

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        # SB3 has already scaled the uint8 maps to [0, 1].
        return th.cat((self.linear(self.cnn(observations["maps"])), observations["vector"]), dim=1)
