"""Copies (pickle, deepcopy) of every team env step exactly as the original, mid-episode and
after a seeded reset, as the single-robot envs' copies do (tests/robolab/test_envs.py)."""

import copy
import pickle

import numpy as np
import pytest

from robolab.team import TEAM_ENVS, make_team

# Per env id, the variants a copy must survive: the default room, a team of three with fixed
# starts, and (the physics teams) a generated room per reset, where the model itself changes.
VARIANTS = {
    "TeamGrid-v0": [{}, {"robots": 3, "observation": "frontier"}],
    "TeamCleaner-v0": [{}, {"robots": 3, "starts": [(1, 1), (1, 3), (2, 4)]}, {"layout": "random"}],
    "TeamCleanerTiles-v0": [
        {},
        {"robots": 3, "starts": [(1, 1), (1, 3), (2, 4)], "dynamics": "kinematic"},
        {"layout": "random"},
    ],
}
CASES = [(env_id, kwargs) for env_id in TEAM_ENVS for kwargs in VARIANTS[env_id]]


def test_every_team_env_has_variants() -> None:
    assert set(VARIANTS) == set(TEAM_ENVS)


def _plain(value):
    """Observations, rewards and infos as plain Python, for exact comparison."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [value.dtype.str, value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _play(env, actions: list[dict], reset_seed: int) -> list:
    """Step ``env`` through ``actions`` (each robot's of those still playing), resetting with
    ``reset_seed`` when every robot is done; every result as plain Python."""
    out = []
    for step in actions:
        if not env.agents:
            out.append(("reset", _plain(env.reset(seed=reset_seed))))
        result = env.step({a: step[a] for a in env.agents})
        out.append(_plain(result) + [list(env.agents)])
    return out


def _copy(env, how: str):
    return pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize(("env_id", "kwargs"), CASES, ids=[f"{e}-{k}" for e, k in CASES])
def test_a_team_copy_steps_exactly_as_the_original(env_id: str, kwargs: dict, how: str) -> None:
    env = make_team(env_id, **kwargs)
    env.reset(seed=3)
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    for i, space in enumerate(spaces.values()):
        space.seed(10 + i)

    def draw() -> dict:
        return {a: space.sample() for a, space in spaces.items()}

    for _ in range(4):
        env.step({a: action for a, action in draw().items() if a in env.agents})
    twin = _copy(env, how)
    assert twin.agents == env.agents and twin.agents
    actions = [draw() for _ in range(25)]
    # The copy's RNGs (resets, sensor noise) are copies too: the same numbers follow.
    assert _play(twin, actions, reset_seed=5) == _play(env, actions, reset_seed=5)
    # And after a seeded reset of both.
    after = [draw() for _ in range(10)]
    first = _plain(env.reset(seed=8)), _play(env, after, reset_seed=9)
    assert (_plain(twin.reset(seed=8)), _play(twin, after, reset_seed=9)) == first
    if hasattr(env, "data"):  # a MuJoCo team: the copy simulates on its own data
        assert twin.data is not env.data and twin.model is not env.model
        np.testing.assert_array_equal(twin.data.qpos, env.data.qpos)
        assert twin.layout == env.layout


@pytest.mark.parametrize("env_id", ["TeamCleaner-v0", "TeamCleanerTiles-v0"])
def test_a_copy_of_a_rendered_team_draws_the_same_frame(env_id: str) -> None:
    env = make_team(env_id, render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    for a in env.possible_agents:
        env.action_space(a).seed(0)
    for _ in range(3):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    frame = env.render()
    twin = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(twin.render(), frame)
    env.close()
    twin.close()


def test_a_copy_does_not_share_the_originals_state() -> None:
    env = make_team("TeamCleaner-v0")
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    before = twin.coverage.cleaned.copy()
    for _ in range(20):
        env.step({a: np.ones(2) for a in env.agents})
    assert env.coverage.count > 0
    np.testing.assert_array_equal(twin.coverage.cleaned, before)
