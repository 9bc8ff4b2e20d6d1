"""Env step cost: robolab/CartPole-v0 against its bare physics and Gymnasium's InvertedPendulum-v5.

Prints one JSON object per measurement, all measured in this one process:

* ``make``: ``gymnasium.make("robolab/CartPole-v0")`` (all default wrappers), random actions;
* ``unwrapped``: the same env without wrappers, same actions;
* ``bare_physics``: ``mujoco.mj_step(model, data, nstep=frame_skip)`` on the same model with
  the same controls, reset (``mj_resetData``) at the same steps as the env's episodes ended;
* ``peer``: ``gymnasium.make("InvertedPendulum-v5")``, random actions;

then the ratios, with their targets: unwrapped / bare <= 1.5 and
make(robolab) / make(InvertedPendulum-v5) >= 2 in steps per second.

Each figure is the best of ``--repeats`` timed runs of ``--steps`` steps (the least-disturbed
run on a shared machine). Run: ``python benchmarks/env_step.py`` or ``make bench``.
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import mujoco
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401  (registers the ids)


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
    add_arguments(parser)
    args = parser.parse_args()
    steps, repeats = args.steps, args.repeats

    rng = np.random.default_rng(args.seed)
    actions = rng.integers(0, 2, size=steps)
    env = gym.make("robolab/CartPole-v0")
    raw = env.unwrapped
    frame_skip = raw.frame_skip

    # Where the env's episodes end under these actions, for the bare loop to reset there too.
    raw.reset(seed=args.seed)
    ends = np.zeros(steps, dtype=bool)
    for i, a in enumerate(actions):
        _, _, terminated, truncated, _ = raw.step(a)
        if terminated or truncated:
            ends[i] = True
            raw.reset()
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
    forces = [raw.force_levels[a] for a in actions]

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

    peer_ends = []
    peer.reset(seed=args.seed)
    for a in peer_actions:
        _, _, terminated, truncated, _ = peer.step(a)
        peer_ends.append(bool(terminated or truncated))
        if terminated or truncated:
            peer.reset()

    def run_peer() -> None:
        peer.reset(seed=args.seed)
        for a in peer_actions:
            _, _, terminated, truncated, _ = peer.step(a)
            if terminated or truncated:
                peer.reset()

    peer_raw = peer.unwrapped
    peer_model, peer_data = peer_raw.model, peer_raw.data
    peer_ctrl = peer_data.ctrl
    peer_controls = [float(a[0]) for a in peer_actions]

    def run_peer_bare() -> None:
        mujoco.mj_resetData(peer_model, peer_data)
        for u, end in zip(peer_controls, peer_ends, strict=True):
            peer_ctrl[0] = u
            mujoco.mj_step(peer_model, peer_data, nstep=peer_raw.frame_skip)
            if end:
                mujoco.mj_resetData(peer_model, peer_data)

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
        "peer_bare_physics": _best_rate(run_peer_bare, steps, repeats),
    }
    names = {
        "make": 'gymnasium.make("robolab/CartPole-v0")',
        "unwrapped": "robolab/CartPole-v0 unwrapped",
        "bare_physics": f"mujoco.mj_step(nstep={frame_skip}) on cartpole.xml",
        "peer": 'gymnasium.make("InvertedPendulum-v5")',
        "peer_bare_physics": f"mujoco.mj_step(nstep={peer_raw.frame_skip}) on inverted_pendulum.xml (RK4)",
    }
    dts = {"make": raw.dt, "unwrapped": raw.dt, "bare_physics": raw.dt}
    dts |= {"peer": peer_raw.dt, "peer_bare_physics": peer_raw.dt}
    lengths = {k: steps / max(1, int(ends.sum())) for k in ("make", "unwrapped", "bare_physics")}
    lengths |= {k: steps / max(1, sum(peer_ends)) for k in ("peer", "peer_bare_physics")}
    for key, rate in rates.items():
        record(
            "env_step",
            measurement=key,
            what=names[key],
            steps_per_second=round(rate),
            microseconds_per_step=round(1e6 / rate, 3),
            simulated_seconds_per_step=dts[key],
            simulated_seconds_per_wall_second=round(rate * dts[key]),
            mean_episode_length=round(lengths[key], 1),
            **common,
        )
    # The peer integrates with RK4 at 0.02 s (2 x 0.02 s per step) and robolab with
    # implicitfast at 0.01 s (2 x 0.01 s): compare the Python overheads too, not only the totals.
    for env_key, bare_key, name in (
        ("make", "bare_physics", "robolab/CartPole-v0"),
        ("peer", "peer_bare_physics", "InvertedPendulum-v5"),
    ):
        record(
            "env_step",
            measurement="overhead_above_bare_physics",
            env=name,
            microseconds_per_step=round(1e6 / rates[env_key] - 1e6 / rates[bare_key], 3),
        )
    cost_ratio = rates["bare_physics"] / rates["unwrapped"]
    speed_ratio = rates["make"] / rates["peer"]
    record(
        "env_step",
        measurement="unwrapped_cost_over_bare_physics",
        value=round(cost_ratio, 3),
        target="<= 1.5",
        met=cost_ratio <= 1.5,
    )
    record(
        "env_step",
        measurement="make_speed_over_InvertedPendulum-v5",
        value=round(speed_ratio, 3),
        target=">= 2.0",
        met=speed_ratio >= 2.0,
    )


if __name__ == "__main__":
    main()
