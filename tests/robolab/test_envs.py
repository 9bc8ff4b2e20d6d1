"""One suite over every registered robolab id (dm_control's suite_test idea)."""

from __future__ import annotations

import copy
import inspect
import math
import pickle
import re
import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import robolab
from robolab.envs.base import MujocoEnv, ResetNeeded
from robolab.envs.cleaner import CleanerEnv
from robolab.envs.grid_room import GridRoomEnv
from tests.conftest import ENV_IDS

EXPECTED_WARNINGS = (
    # Gymnasium warns about any infinite Box bound; velocities are unbounded here on purpose,
    # as in Gymnasium's own MuJoCo environments.
    "observation space m",
    # SB3 about images under 36 x 36 for its default CNN: CleanerMaps-v0's maps are 24 x 24 for
    # the small CNN of training/deep/extractors.py.
    "minimal resolution for an image",
)


def _unexpected(caught: list[warnings.WarningMessage]) -> list[str]:
    return [
        str(w.message) for w in caught if not any(e in str(w.message) for e in EXPECTED_WARNINGS)
    ]


def _flat(env: gym.Env, obs) -> np.ndarray:
    """The observation as one vector (a Dict observation flattened in its space's order)."""
    return np.atleast_1d(gym.spaces.flatten(env.observation_space, obs))


def _rollout(env: gym.Env, seed: int, steps: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    trajectory = [_flat(env, obs)]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        trajectory.append(np.append(_flat(env, obs), reward))
        if terminated or truncated:
            obs, _ = env.reset()
            trajectory.append(_flat(env, obs))
    return np.concatenate([np.atleast_1d(t) for t in trajectory])


def test_gymnasium_check_env(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)  # also renders every listed render mode
    assert _unexpected(caught) == []
    env.close()


def test_sb3_check_env(env_id: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make(env_id), warn=True)
    assert _unexpected(caught) == []


def test_same_seed_same_trajectory(env_id: str) -> None:
    a = _rollout(gym.make(env_id), seed=7, steps=200)
    b = _rollout(gym.make(env_id), seed=7, steps=200)
    np.testing.assert_array_equal(a, b)


def test_reset_is_randomized(mujoco_id: str) -> None:
    env_id = mujoco_id
    env = gym.make(env_id)
    raw = env.unwrapped
    starts, states = [], []
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        starts.append(tuple(_flat(env, obs)))
        states.append(np.concatenate([raw.data.qpos, raw.data.qvel]))
    assert len(set(starts)) == 5
    assert len({tuple(s) for s in states}) == 5


def test_every_mjcf_object_is_named(mujoco_id: str) -> None:
    env_id = mujoco_id
    model = gym.make(env_id).unwrapped.model
    kinds = {
        "body": (model.nbody, model.body, 1),  # body 0 is MuJoCo's world body
        "joint": (model.njnt, model.joint, 0),
        "geom": (model.ngeom, model.geom, 0),
        "site": (model.nsite, model.site, 0),
        "camera": (model.ncam, model.camera, 0),
        "actuator": (model.nu, model.actuator, 0),
        "sensor": (model.nsensor, model.sensor, 0),
    }
    unnamed = [
        f"{kind} {i}"
        for kind, (n, get, first) in kinds.items()
        for i in range(first, n)
        if not get(i).name
    ]
    assert unnamed == []
    assert model.ncam >= 2


def test_one_second_of_random_control_raises_no_warning(mujoco_id: str) -> None:
    env_id = mujoco_id
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    raw = env.unwrapped
    for _ in range(math.ceil(1.0 / raw.dt)):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert "physics_warning" not in info
        assert raw.physics_warnings() == {}
        if terminated or truncated:
            env.reset()


def test_render_fps_matches_control_step(mujoco_id: str) -> None:
    env_id = mujoco_id
    env = gym.make(env_id)
    raw = env.unwrapped
    assert env.metadata["render_fps"] == round(1.0 / raw.dt)
    assert raw.dt == pytest.approx(raw.model.opt.timestep * raw.frame_skip)
    slow = gym.make(env_id, frame_skip=2 * raw.frame_skip)
    assert slow.unwrapped.dt == pytest.approx(2 * raw.dt)
    assert slow.metadata["render_fps"] == round(env.metadata["render_fps"] / 2)


def test_rendered_frame_is_not_blank(mujoco_id: str) -> None:
    env_id = mujoco_id
    env = gym.make(env_id, render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 20.0
    env.close()
    depth = gym.make(env_id, render_mode="depth_array", width=320, height=240)
    depth.reset(seed=0)
    image = depth.render()
    assert image.shape == (240, 320) and np.all(np.isfinite(image)) and image.std() > 0.01
    depth.close()


def test_bad_actions_raise_clear_errors(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        bad = [space.n, -1, 0.5, "left", None, np.array([0, 1])]
        for action in bad:
            with pytest.raises(ValueError, match="expected an integer action"):
                env.unwrapped.step(action)
    else:
        with pytest.raises(ValueError, match="shape"):
            env.unwrapped.step(np.zeros(space.shape[0] + 1))
        with pytest.raises(ValueError, match="finite"):
            env.unwrapped.step(np.full(space.shape, np.nan))
        with pytest.raises(ValueError, match="float action"):
            env.unwrapped.step("push")


CONTINUOUS_IDS = [i for i in ENV_IDS if isinstance(gym.make(i).action_space, gym.spaces.Box)]


@pytest.mark.parametrize("continuous_id", CONTINUOUS_IDS)
def test_continuous_actions_are_clipped(continuous_id: str) -> None:
    env = gym.make(continuous_id).unwrapped
    env.reset(seed=3)
    start = mujoco.MjData(env.model)
    mujoco.mj_copyData(start, env.model, env.data)
    env.step(np.full(env.action_space.shape, 7.5))
    clipped = np.concatenate([env.data.qpos, env.data.qvel])
    mujoco.mj_copyData(env.data, env.model, start)
    env.step(np.ones(env.action_space.shape))
    at_limit = np.concatenate([env.data.qpos, env.data.qvel])
    np.testing.assert_array_equal(clipped, at_limit)
    assert env.data.ctrl.max() == env.model.actuator_ctrlrange[:, 1].max()


def test_bad_constructor_arguments() -> None:
    env_id = "robolab/CartPole-v0"
    with pytest.raises(ValueError, match="frame_skip"):
        gym.make(env_id, frame_skip=0)
    with pytest.raises(ValueError, match="render_mode"):
        gym.make(env_id, render_mode="window")
    with pytest.raises(ValueError, match="camera"):
        gym.make(env_id, camera="nope")
    with pytest.raises(RuntimeError, match="display"):
        with pytest.MonkeyPatch.context() as mp:
            mp.delenv("DISPLAY", raising=False)
            mp.delenv("WAYLAND_DISPLAY", raising=False)
            gym.make(env_id, render_mode="human")


# -- copies ---------------------------------------------------------------------------------
def _copy(env: gym.Env, how: str) -> gym.Env:
    return pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)


def _steps(env: gym.Env, actions: list) -> list[tuple]:
    def flat(obs) -> list:  # Dict observations (CleanerMaps-v0) as one list
        return gym.spaces.flatten(env.observation_space, obs).tolist()

    out = []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        out.append((flat(obs), reward, terminated, truncated))
        if terminated or truncated:
            out.append(flat(env.reset()[0]))
    return out


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_steps_exactly_as_the_original(env_id: str, how: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=3)
    env.action_space.seed(3)
    for _ in range(5):
        env.step(env.action_space.sample())
    twin = _copy(env, how)
    # A macro-action runs up to 60 control steps: fewer of them cover as much.
    n = 10 if env_id == "robolab/CleanerDiscrete-v0" else 40
    actions = [env.action_space.sample() for _ in range(n)]
    # The copy's RNGs are copies too: the same resets and sensor noise follow.
    assert _steps(twin, actions) == _steps(env, actions)
    # And a new episode from a seeded reset of both (state a reset rebuilds, such as the
    # total variation's grid, must be the copy's own).
    space = env.observation_space
    first = gym.spaces.flatten(space, env.reset(seed=11)[0]).tolist()
    assert gym.spaces.flatten(space, twin.reset(seed=11)[0]).tolist() == first
    assert _steps(twin, actions[: n // 2]) == _steps(env, actions[: n // 2])
    raw, twin_raw = env.unwrapped, twin.unwrapped
    if isinstance(raw, MujocoEnv):
        assert twin_raw.data is not raw.data
        for name in type(raw)._DATA_VIEWS:  # the copy's cached views are into its own data
            view = getattr(twin_raw, name)
            assert not np.shares_memory(view, getattr(raw, name))
        np.testing.assert_array_equal(twin_raw.data.qpos, raw.data.qpos)
        assert twin_raw.data.time == raw.data.time


def test_a_rendered_env_pickles_and_its_copy_renders_the_same_frame(mujoco_id: str) -> None:
    env = gym.make(mujoco_id, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    twin = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(twin.render(), frame)
    env.close()
    twin.close()


def test_a_pickled_env_is_small(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    # The compiled model (11 MB with its skybox) is rebuilt on unpickling, not stored.
    # The map envs also carry their maps' state (about 0.2 MB of uint8 grids at 16 px x 4 scales).
    maps = env_id in ("robolab/CleanerMaps-v0", "robolab/CleanerTiles-v0")
    limit = 400_000 if maps else 20_000
    assert len(pickle.dumps(env)) < limit


# -- episode order --------------------------------------------------------------------------
def test_step_before_reset_raises(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    with pytest.raises(ResetNeeded, match=r"before reset\(\)") as caught:
        env.step(env.action_space.sample())
    # Gymnasium's own error (what its order-enforcing wrapper raises) and a RuntimeError.
    assert isinstance(caught.value, gym.error.ResetNeeded)
    assert isinstance(caught.value, RuntimeError)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # and after reset it steps


def test_step_after_termination_raises() -> None:
    cartpole = gym.make("robolab/CartPole-v0").unwrapped
    cartpole.reset(seed=0)
    cartpole.set_state([0.0, 0.5, 0.0, 0.0])  # beyond 12 degrees
    assert cartpole.step(0)[2]
    cleaner = gym.make("robolab/Cleaner-v0", coverage_goal=0.001).unwrapped
    cleaner.reset(seed=0)
    assert cleaner.step(np.zeros(2))[2]
    grid = gym.make("robolab/GridRoom-v0", layout="#...#\n#E###", task="coverage").unwrapped
    grid.reset(seed=0)
    for a in (0, 3, 3):  # up, right, right: every tile
        terminated = grid.step(a)[2]
    grid.step(2)  # left, left, down: back to the entrance
    grid.step(2)
    assert grid.step(1)[2]
    for env in (cartpole, cleaner, grid):
        with pytest.raises(ResetNeeded, match=r"after the episode ended \(terminated\)"):
            env.step(env.action_space.sample())
        env.reset(seed=1)
        env.step(env.action_space.sample())
    assert not terminated


# -- argument checks ------------------------------------------------------------------------
@pytest.mark.parametrize("continuous_id", CONTINUOUS_IDS)
def test_non_real_box_actions_are_refused(continuous_id: str) -> None:
    env = gym.make(continuous_id).unwrapped
    env.reset(seed=0)
    shape = env.action_space.shape
    for bad in (np.full(shape, 0.5 + 1j), np.ones(shape, dtype=bool), [None] * shape[0]):
        with pytest.raises(ValueError, match="expected a float action"):
            env.step(bad)
    env.step(np.full(shape, 1, dtype=np.int64))  # integers are real numbers


def test_frame_sizes_are_checked_at_construction(mujoco_id: str) -> None:
    for size in ({"width": 100_000}, {"height": 8}, {"width": 320.5}):
        with pytest.raises(ValueError, match="frame (width|height)"):
            gym.make(mujoco_id, render_mode="rgb_array", **size)


# -- the documented observation size --------------------------------------------------------
def _doc_section(cls: type, title: str) -> str:
    doc = inspect.getdoc(cls) or ""
    start = doc.index(f"## {title}")
    end = doc.find("\n## ", start + 1)
    return doc[start : end if end >= 0 else None]


def _table(section: str) -> list[list[str]]:
    """The rows (below the header) of the first Markdown table in ``section``, as cells."""
    rows = [line.strip() for line in section.splitlines() if line.strip().startswith("|")]
    return [[c.strip().strip("`") for c in r.strip("|").split("|")] for r in rows[2:]]


def _last_index(cell: str, names: dict[str, int]) -> int:
    """The largest index a "Num" cell names: "7", "0, 1", "7 .. 6+n", "-" (none: -1)."""
    parts = [p for p in re.split(r",|\.\.", cell) if p.strip() not in ("", "-")]
    return max((int(eval(p.replace("*", " * "), {}, names)) for p in parts), default=-1)


def _documented_size(env: gym.Env) -> int:
    """The observation size the class docstring states, read from its tables."""
    raw = env.unwrapped
    section = _doc_section(type(raw), "Observation Space")
    rows = _table(section)
    if isinstance(raw, GridRoomEnv):  # | mode | Discrete(n * K) | K | extra |
        space = {r[0].strip('"'): r[1] for r in rows}[raw.observation_mode]
        n = len(raw.layout.free_tiles)
        return eval(space.removeprefix("Discrete"), {}, {"n": n})
    if isinstance(raw, CleanerEnv):  # the last row's Num + 1, and the sentence and formula
        names = {"n": len(raw.range_sensor_names), "p": raw.patch_size}
        size = max(_last_index(r[0], names) for r in rows) + 1
        formula = re.search(r"Box\(-inf, inf, \((.+?),\)", section).group(1)
        assert eval(formula, {}, names) == size
        default = int(re.search(r"(\d+) by default", section).group(1))
        assert default == CleanerEnv().observation_space.shape[0]
        return size
    column = 0 if raw.task == "balance" else 1  # | Num (balance) | Num (swingup) | ...
    return max(_last_index(r[column], {}) for r in rows) + 1


def test_the_documented_observation_size_is_the_real_one(env_id: str) -> None:
    env = gym.make(env_id)
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict):  # CleanerMaps-v0: the maps' formula and the vector table
        raw = env.unwrapped
        section = _doc_section(type(raw), "Observation Space")
        formula = re.search(r'"maps"``: ``Box\(0, 255, \((.+?)\), uint8\)', section).group(1)
        names = {"map_size": raw.maps.size, "map_scales": raw.maps.scales}
        assert eval(f"({formula})", {}, names) == space["maps"].shape
        n = len(raw.range_sensor_names)
        t = int(raw.action_type == "tiles")  # tile moves add one entry
        p = 3 if raw.tile_pose else 0  # tile_pose adds three
        vector = re.search(r'"vector"``: ``Box\(-1, 1, \((.+?),\)', section).group(1)
        rows = _table(section[section.index('"vector"') :])
        rows = [r for r in rows if (t or "(t = 1)" not in r[1]) and (p or "(p = 3)" not in r[1])]
        size = eval(vector, {}, {"n": n, "t": t, "p": p})
        assert size == max(_last_index(r[0], {"n": n, "t": t}) for r in rows) + 1
        assert size == space["vector"].shape[0]
        return
    real = space.n if isinstance(space, gym.spaces.Discrete) else space.shape[0]
    assert _documented_size(env) == real


@pytest.mark.parametrize("kwargs", [{"rangefinders": 12, "patch_size": 5}, {"patch_size": 1}])
def test_the_cleaner_docs_hold_for_other_sizes(kwargs: dict) -> None:
    env = gym.make("robolab/Cleaner-v0", **kwargs)
    assert _documented_size(env) == env.observation_space.shape[0]


def test_the_readmes_table_lists_every_id() -> None:
    from robolab.team import TEAM_ENVS

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = readme[readme.index("## Environments") :]
    listed = re.findall(r"^\| `(robolab/[\w-]+)` \|", table, flags=re.M)
    assert listed == [*robolab.ENV_IDS, *(f"robolab/{name}" for name in TEAM_ENVS)]


def test_no_id_warns_when_made(env_id) -> None:
    # Gymnasium's "is out of date" (a DeprecationWarning) came from two envs under one name
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.simplefilter("error", FutureWarning)
        gym.make(env_id).close()


@pytest.mark.parametrize(("old", "new"), sorted(robolab.DEPRECATED_IDS.items()))
def test_a_deprecated_id_makes_its_env_and_says_what_to_use(old, new) -> None:
    with pytest.warns(FutureWarning, match=f"{old} is deprecated .*use {new}, the same env"):
        env = gym.make(old)
    made = gym.make(new)
    assert type(env.unwrapped) is type(made.unwrapped)
    assert env.spec.max_episode_steps == made.spec.max_episode_steps
    assert env.observation_space == made.observation_space
    assert env.action_space == made.action_space
    a, _ = env.reset(seed=3)
    b, _ = made.reset(seed=3)
    for key in a:
        assert np.array_equal(a[key], b[key])
    env.close()
    made.close()


def test_a_run_made_under_a_deprecated_id_reads_as_its_id_now(tmp_path) -> None:
    from robolab.training import runs

    (tmp_path / "config.yaml").write_text("env: robolab/CleanerTiles-v1\nalgo: ppo\n")
    assert runs.load_config(tmp_path)["env"] == "robolab/CleanerTiles-v0"
