import os

import pytest

import robolab

ENV_IDS = list(robolab.ENV_IDS)


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    return request.param


def pytest_configure(config: pytest.Config) -> None:
    # Tests render offscreen; robolab chooses EGL itself when there is no display.
    os.environ.setdefault("IMAGEIO_FFMPEG_NO_PREVENT_SIGINT", "")
