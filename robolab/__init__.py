"""robolab: MuJoCo robots as Gymnasium environments for robot-learning experiments.

``import robolab`` registers the environment ids below with Gymnasium::

    import gymnasium, robolab
    env = gymnasium.make("robolab/CartPole-v0", render_mode="rgb_array")
"""

from robolab._gl import select_gl_backend

# MuJoCo reads MUJOCO_GL when it is imported: choose before anything imports it.
select_gl_backend()

from importlib.metadata import PackageNotFoundError, version  # noqa: E402

from robolab.registry import DEPRECATED_IDS, ENV_IDS, register_envs  # noqa: E402

try:  # the version is pyproject.toml's, as the installed metadata carries it
    __version__ = version("robolab")
except PackageNotFoundError:  # a source tree used without installing it
    __version__ = "0+unknown"

register_envs()


def make_team(env_id: str, **kwargs):
    """A team env (a ``pettingzoo.ParallelEnv``): ``robolab.make_team("TeamGrid-v0", robots=2)``.

    See :mod:`robolab.team`; imported here on first use, so ``import robolab`` stays free of
    PettingZoo.
    """
    from robolab.team import make_team as _make_team

    return _make_team(env_id, **kwargs)


__all__ = ["DEPRECATED_IDS", "ENV_IDS", "__version__", "make_team"]
