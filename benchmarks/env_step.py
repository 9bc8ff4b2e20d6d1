"""Env step cost: robolab/CartPole-v0 against its bare physics and Gymnasium's InvertedPendulum-v5.

Prints one JSON object per measurement, all measured in this one process:

* ``make``: ``gymnasium.make("robolab/CartPole-v0")`` (all default wrappers), random actions;
* ``unwrapped``: the same env without wrappers, same actions;
* ``bare_physics``: ``mujoco.mj_step(model, data, nstep=frame_skip)`` on the same model with
  the same controls, reset (``mj_resetData``) at the same steps as the env's episodes ended;
* ``peer``: ``gymnasium.make("InvertedPendulum-v5")``, random actions;

then the ratios, with the targets of issue 2: unwrapped / bare <= 1.5 and
make(robolab) / make(InvertedPendulum-v5) >= 2 in steps per second.

Each figure is the best of ``--repeats`` timed runs of ``--steps`` steps (the least-disturbed
run on a shared machine). Run: ``python benchmarks/env_step.py`` or ``make bench``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium as gym
import mujoco
import numpy as np

import robolab  # noqa: F401  (registers the ids)


def _emit(**record: object) -> None:
    print(json.dumps(record), flush=True)


def _best_rate(run, steps: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return steps / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="env steps per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs; the best is kept")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    steps, repeats = args.steps, args.repeats

    rng = np.random.default_rng(args.seed)
    actions = rng.integers(0, 2, size=steps)
    env = gym.make("robolab/CartPole-v0")
    raw = env.unwrapped
    frame_skip = raw._frame_skip

    # Where the env's episodes end under these actions, for the bare loop to reset there too.
    raw.reset(seed=args.seed)
    ends = np.zeros(steps, dtype=bool)
    for i, a in enumerate(actions):
        _, _, terminated, truncated, _ = raw.step(a)
        if terminated or truncated:
            ends[i] = True
            raw.reset()
    mean_length = steps / max(1, int(ends.sum()))
    action_list = [np.int64(a) for a in actions]  # what action_space.sample() gives an agent
    end_list = ends.tolist()

    def run_env(e) -> None:
        e.reset(seed=args.seed)
        for a in action_list:
            _, _, terminated, truncated, _ = e.step(a)
            if terminated or truncated:
                e.reset()

    model, data = raw.model, raw.data
    ctrl = data.ctrl
    forces = [raw._levels[a] for a in actions]

    def run_bare() -> None:
        mujoco.mj_resetData(model, data)
        for u, end in zip(forces, end_list, strict=True):
            ctrl[0] = u
            mujoco.mj_step(model, data, nstep=frame_skip)
            if end:
                mujoco.mj_resetData(model, data)

    peer = gym.make("InvertedPendulum-v5")
    peer.action_space.seed(args.seed)
    peer_actions = [peer.action_space.sample() for _ in range(steps)]

    def run_peer() -> None:
        peer.reset(seed=args.seed)
        for a in peer_actions:
            _, _, terminated, truncated, _ = peer.step(a)
            if terminated or truncated:
                peer.reset()

    common = {
        "steps": steps,
        "repeats": repeats,
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "gymnasium": gym.__version__,
    }
    rates = {
        "make": _best_rate(lambda: run_env(env), steps, repeats),
        "unwrapped": _best_rate(lambda: run_env(raw), steps, repeats),
        "bare_physics": _best_rate(run_bare, steps, repeats),
        "peer": _best_rate(run_peer, steps, repeats),
    }
    names = {
        "make": 'gymnasium.make("robolab/CartPole-v0")',
        "unwrapped": "robolab/CartPole-v0 unwrapped",
        "bare_physics": f"mujoco.mj_step(nstep={frame_skip}) on cartpole.xml",
        "peer": 'gymnasium.make("InvertedPendulum-v5")',
    }
    for key, rate in rates.items():
        _emit(
            benchmark="env_step",
            measurement=key,
            what=names[key],
            steps_per_second=round(rate),
            microseconds_per_step=round(1e6 / rate, 3),
            mean_episode_length=round(mean_length, 1) if key != "peer" else None,
            **common,
        )
    cost_ratio = rates["bare_physics"] / rates["unwrapped"]
    speed_ratio = rates["make"] / rates["peer"]
    _emit(
        benchmark="env_step",
        measurement="unwrapped_cost_over_bare_physics",
        value=round(cost_ratio, 3),
        target="<= 1.5",
        met=cost_ratio <= 1.5,
    )
    _emit(
        benchmark="env_step",
        measurement="make_speed_over_InvertedPendulum-v5",
        value=round(speed_ratio, 3),
        target=">= 2.0",
        met=speed_ratio >= 2.0,
    )


if __name__ == "__main__":
    main()
