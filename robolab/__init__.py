"""robolab: MuJoCo robots as Gymnasium environments for robot-learning experiments.

``import robolab`` registers the environment ids below with Gymnasium::

    import gymnasium, robolab
    env = gymnasium.make("robolab/CartPole-v0", render_mode="rgb_array")
"""

from robolab._gl import select_gl_backend

# MuJoCo reads MUJOCO_GL when it is imported: choose before anything imports it.
select_gl_backend()

from gymnasium.envs.registration import register, registry  # noqa: E402

__version__ = "0.1.0"

# id -> (entry point, max_episode_steps, kwargs)
ENV_IDS: dict[str, tuple[str, int, dict]] = {
    "robolab/CartPole-v0": (
        "robolab.envs.cartpole:CartPoleEnv",
        500,
        {"task": "balance", "action_type": "discrete"},
    ),
    "robolab/CartPoleContinuous-v0": (
        "robolab.envs.cartpole:CartPoleEnv",
        500,
        {"task": "balance", "action_type": "continuous"},
    ),
    "robolab/CartPoleSwingup-v0": (
        "robolab.envs.cartpole:CartPoleEnv",
        1000,
        {"task": "swingup", "action_type": "continuous"},
    ),
    "robolab/Cleaner-v0": (
        "robolab.envs.cleaner:CleanerEnv",
        3000,
        {"action_type": "continuous"},
    ),
    # The learning cleaner: multi-scale egocentric maps (Dict) and a total-variation reward.
    "robolab/Cleaner-v1": ("robolab.envs.cleaner_maps:CleanerMapsEnv", 3000, {}),
    # The learning cleaner on tile moves (forward, left, right, back to a neighbour tile's
    # centre, driven in MuJoCo); a time limit in moves (about 1,300 s for the slowest moves).
    "robolab/CleanerTiles-v1": (
        "robolab.envs.cleaner_maps:CleanerMapsEnv",
        1000,
        {"action_type": "tiles"},
    ),
    "robolab/CleanerDiscrete-v0": (
        "robolab.envs.cleaner:CleanerEnv",
        500,
        {"action_type": "discrete"},
    ),
    "robolab/GridRoom-v0": ("robolab.envs.grid_room:GridRoomEnv", 1000, {}),
}

for _id, (_entry, _steps, _kwargs) in ENV_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=_steps, kwargs=_kwargs)



def make_team(env_id: str, **kwargs):
    """A team env (a ``pettingzoo.ParallelEnv``): ``robolab.make_team("TeamGrid-v0", robots=2)``.

    See :mod:`robolab.team`; imported here on first use, so ``import robolab`` stays free of
    PettingZoo.
    """
    from robolab.team import make_team as _make_team

    return _make_team(env_id, **kwargs)


__all__ = ["ENV_IDS", "__version__", "make_team"]
