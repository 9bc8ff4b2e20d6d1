import gymnasium as gym
import pytest

import robolab
from robolab.envs.base import MujocoEnv

ENV_IDS = list(robolab.ENV_IDS)
# The envs simulated by MuJoCo (GridRoom is a tile grid without physics).
MUJOCO_IDS = [i for i in ENV_IDS if isinstance(gym.make(i).unwrapped, MujocoEnv)]


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(params=MUJOCO_IDS)
def mujoco_id(request: pytest.FixtureRequest) -> str:
    return request.param
