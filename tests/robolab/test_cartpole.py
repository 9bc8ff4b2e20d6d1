from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from robolab.controllers import LQRController, builtin_policy
from robolab.envs.base import ResetNeeded
from robolab.envs.cartpole import CartPoleEnv, wrap_angle

THRESHOLD = math.radians(12.0)


def _episode(env: gym.Env, policy, seed: int) -> tuple[float, int, dict]:
    obs, _ = env.reset(seed=seed)
    total, steps, done, info = 0.0, 0, False, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        steps += 1
        done = terminated or truncated
    return total, steps, info


def test_termination_thresholds_are_exact() -> None:
    env = gym.make("robolab/CartPole-v0").unwrapped
    eps = 1e-9
    assert not env.is_terminal(np.array([0.0, THRESHOLD - eps, 0, 0]))
    assert not env.is_terminal(np.array([0.0, -THRESHOLD + eps, 0, 0]))
    assert env.is_terminal(np.array([0.0, THRESHOLD + eps, 0, 0]))
    assert env.is_terminal(np.array([0.0, -THRESHOLD - eps, 0, 0]))
    assert not env.is_terminal(np.array([2.4 - eps, 0.0, 0, 0]))
    assert env.is_terminal(np.array([2.4 + eps, 0.0, 0, 0]))
    assert env.is_terminal(np.array([-2.4 - eps, 0.0, 0, 0]))


@pytest.mark.parametrize("index, limit", [(0, 2.4), (1, THRESHOLD)])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_step_terminates_exactly_past_each_limit(index: int, limit: float, sign: float) -> None:
    # Without gravity a state at rest stays where it is, so step() sees the state we set.
    env = gym.make("robolab/CartPoleContinuous-v0").unwrapped
    env.model.opt.gravity[:] = 0.0
    env.reset(seed=0)
    for offset, expected in ((-1e-9, False), (1e-9, True)):
        state = np.zeros(4)
        state[index] = sign * (limit + offset)
        env.set_state(state)
        _, reward, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        assert info["state"][index] == pytest.approx(state[index], abs=1e-12)
        assert terminated is expected
        assert reward == (0.0 if expected else 1.0)


@pytest.mark.parametrize("action", [0, 1])
def test_episode_ends_on_the_first_step_past_a_threshold(action: int) -> None:
    env = gym.make("robolab/CartPole-v0")
    obs, _ = env.reset(seed=1)
    history = [obs]
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(action)
        history.append(obs)
    assert terminated and not truncated
    assert reward == 0.0 and info["reward_alive"] == 0.0
    last, before = history[-1], history[-2]
    assert abs(last[1]) > THRESHOLD or abs(last[0]) > 2.4
    assert abs(before[1]) <= THRESHOLD and abs(before[0]) <= 2.4
    np.testing.assert_array_equal(info["state"], last)


def test_swingup_has_no_angle_termination_and_reward_terms_multiply() -> None:
    env = gym.make("robolab/CartPoleSwingup-v0")
    obs, info = env.reset(seed=0)
    assert obs.shape == (5,)
    assert abs(wrap_angle(info["state"][1])) > math.pi - 0.1  # hanging
    env.action_space.seed(0)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        terms = [info[k] for k in info if k.startswith("reward_")]
        assert len(terms) == 4 and all(0.0 <= t <= 1.0 for t in terms)
        assert reward == pytest.approx(math.prod(terms), abs=1e-12)
        x, theta, xd, thetad = info["state"]
        np.testing.assert_allclose(obs, [x, math.cos(theta), math.sin(theta), xd, thetad])


def test_swingup_reward_is_near_one_upright_and_still() -> None:
    env = gym.make("robolab/CartPoleSwingup-v0").unwrapped
    env.reset(seed=0)
    env.set_state(np.zeros(4))
    _, reward, *_ = env.step(np.zeros(1))
    assert reward > 0.99
    env.set_state(np.array([0.0, math.pi, 0.0, 0.0]))
    _, reward, *_ = env.step(np.zeros(1))
    assert reward < 0.01


def test_force_levels() -> None:
    env = gym.make("robolab/CartPole-v0", force_levels=11).unwrapped
    assert env.action_space.n == 11
    env.reset(seed=0)
    env.step(5)
    assert env.data.ctrl[0] == 0.0
    env.step(10)
    assert env.data.ctrl[0] == 1.0
    assert env.data.qfrc_actuator[0] == pytest.approx(10.0)  # newtons on the slider
    with pytest.raises(ValueError, match="force_levels"):
        gym.make("robolab/CartPole-v0", force_levels=1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task": "juggle"}, "task"),
        ({"action_type": "binary"}, "action_type"),
        ({"reset_noise_scale": -1.0}, "reset_noise_scale"),
        ({"angle_threshold": float("nan")}, "angle_threshold"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CartPoleEnv(**kwargs)


def test_unstable_simulation_truncates_with_a_warning_and_finite_obs(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    env = gym.make("robolab/CartPoleContinuous-v0")
    obs, info = env.reset(seed=0)
    before = info["state"]
    raw = env.unwrapped
    raw.data.qvel[1] = 1e30  # MuJoCo will flag this as a diverged state
    obs, reward, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
    assert truncated and not terminated
    assert "BADQVEL" in info["physics_warning"]
    assert np.all(np.isfinite(obs))
    assert reward == 0.0 and info["reward_alive"] == 0.0
    np.testing.assert_array_equal(info["state"], before)  # the last finite state, not qpos0
    env.reset(seed=1)
    assert raw.physics_warnings() == {}


@pytest.mark.parametrize("env_id", ["robolab/CartPole-v0", "robolab/CartPoleContinuous-v0"])
def test_lqr_balances_500_steps_on_20_seeds(env_id: str) -> None:
    env = gym.make(env_id)
    policy = LQRController(env)
    for seed in range(20):
        total, steps, _ = _episode(env, policy, seed)
        assert (total, steps) == (500.0, 500), f"seed {seed}"


def test_lqr_gain_stabilises_the_linear_model() -> None:
    policy = LQRController(gym.make("robolab/CartPoleContinuous-v0"))
    closed_loop = policy.A - policy.B @ policy.K
    assert max(abs(np.linalg.eigvals(policy.A))) > 1.0  # upright is unstable
    assert max(abs(np.linalg.eigvals(closed_loop))) < 1.0


def test_random_policy_falls_quickly() -> None:
    env = gym.make("robolab/CartPole-v0")
    lengths = [_episode(env, builtin_policy("random", env, seed=s), s)[1] for s in range(10)]
    assert max(lengths) < 100


def test_lqr_refuses_other_envs() -> None:
    class Other(gym.Env):
        pass

    with pytest.raises(ValueError, match="cart-pole"):
        LQRController(Other())
    with pytest.raises(ValueError, match="unknown policy"):
        builtin_policy("ppo", gym.make("robolab/CartPole-v0"))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"reset_noise_scale": 1e6}, r"reset_noise_scale must be a number in \[0, 0.20944\]"),
        ({"reset_noise_scale": 0.3}, "inside angle_threshold and position_threshold"),
        (
            {"position_threshold": 0.1, "angle_threshold": 1.0, "reset_noise_scale": 0.2},
            r"\[0, 0.1\]",
        ),
        (
            {"task": "swingup", "reset_noise_scale": 3.5},
            r"\[0, 3\], got 3.5 \(the cart must start on its rail",
        ),
        ({"angle_threshold": 0.0}, r"angle_threshold must be a number in \(0, 3.14159\]"),
        ({"position_threshold": float("inf")}, "position_threshold must be a number > 0"),
        ({"force_levels": 10**9}, r"force_levels must be an integer in \[2, 1001\]"),
        ({"force_levels": 3.0}, "force_levels must be an integer"),
        ({"reset_noise_scale": 0.1 + 0j}, "reset_noise_scale"),
    ],
)
def test_bad_arguments_are_refused_with_their_bounds(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CartPoleEnv(**kwargs)


def test_the_largest_reset_noise_never_starts_terminal() -> None:
    env = CartPoleEnv(reset_noise_scale=math.radians(12.0))
    for seed in range(50):
        _, info = env.reset(seed=seed)
        assert not env.is_terminal(info["state"])
    swing = CartPoleEnv(task="swingup", reset_noise_scale=3.0)  # the whole rail
    swing.reset(seed=0)


def test_a_physics_warning_ends_the_episode_until_reset(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to ./MUJOCO_LOG.TXT
    env = CartPoleEnv(action_type="continuous")
    env.reset(seed=0)
    env.data.qvel[1] = 1e30
    assert env.step(np.zeros(1))[3]
    with pytest.raises(ResetNeeded, match=r"ended \(truncated: physics warning\)"):
        env.step(np.zeros(1))
    env.reset(seed=0)
    assert not env.step(np.zeros(1))[3]


def test_the_step_wraps_the_angle_as_wrap_angle_does() -> None:
    env = CartPoleEnv(task="swingup", action_type="continuous")
    env.reset(seed=0)
    below = float(np.nextafter(-math.pi, -math.inf))
    for theta in (below, math.pi, -math.pi, 3 * math.pi, 0.1):
        env.set_state([0.0, theta, 0.0, 0.0])
        env.model.opt.gravity[:] = 0.0  # nothing moves: the step sees exactly this angle
        state = env.step(np.zeros(1))[4]["state"]
        assert state[1] == wrap_angle(theta) and -math.pi <= state[1] < math.pi
