"""``robolab train``'s own CPU cost over a plain stable-baselines3 script of the same run.

Each measurement is one fresh process, its CPU time (user + system, its children's included:
``resource.getrusage(RUSAGE_CHILDREN)`` before and after) and its wall time:

* ``robolab``: ``robolab train --env robolab/CartPole-v0 --algo ppo --timesteps 20000 --json
  --runs TMP`` (``python -m robolab.cli``), the config of ``training/configs/deep/ppo.yaml``;
* ``sb3``: :data:`PEER`, what a user writes by hand for the same run: ``make_vec_env`` of
  ``gymnasium.make("robolab/CartPole-v0")`` with the same ``n_envs`` and seed, PPO with the
  same hyperparameters (the ``lin_`` schedules as callables), one torch thread, TensorBoard
  events, SB3's ``EvalCallback`` (the same evaluations: every ``eval_freq`` timesteps,
  ``eval_episodes`` episodes on an env seeded ``seed + 10000``, the best model saved) and
  ``CheckpointCallback`` (every ``checkpoint_freq`` timesteps), ``model.learn``,
  ``model.save``.

The two alternate (robolab, sb3, robolab, sb3, ...: ``--pairs``, default 5) so that a shared
machine's load falls on both alike; each pair gives a ratio of CPU times, and the summary is
the median ratio, its range, and the median ratio of wall times. Before measuring, the peer's
settings are checked against robolab's resolved config, so the two cannot drift apart.
Target: the median CPU ratio <= 1.05.

Run: ``python benchmarks/train_overhead.py`` (``--pairs 7``, ``--timesteps 20000``).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _record import add_arguments, record

ENV, ALGO, SEED = "robolab/CartPole-v0", "ppo", 0
TARGET = 1.05

# The peer: argv[1] is the output directory, argv[2] the timesteps.
PEER = """
import sys
from pathlib import Path

import gymnasium
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env

import robolab  # registers robolab/CartPole-v0

out, timesteps = Path(sys.argv[1]), int(sys.argv[2])
torch.set_num_threads(1)
n_envs, seed = 8, 0
venv = make_vec_env(lambda: gymnasium.make("robolab/CartPole-v0"), n_envs=n_envs, seed=seed)
eval_env = make_vec_env(lambda: gymnasium.make("robolab/CartPole-v0"), n_envs=1, seed=seed + 10000)
model = PPO(
    "MlpPolicy",
    venv,
    n_steps=32,
    batch_size=256,
    gae_lambda=0.8,
    gamma=0.98,
    n_epochs=20,
    ent_coef=0.0,
    learning_rate=lambda progress: progress * 0.001,
    clip_range=lambda progress: progress * 0.2,
    seed=seed,
    device="cpu",
    tensorboard_log=str(out),
    verbose=0,
)
evaluation = EvalCallback(
    eval_env,
    n_eval_episodes=10,
    eval_freq=5000 // n_envs,
    best_model_save_path=str(out),
    log_path=str(out),
    deterministic=True,
    verbose=0,
)
checkpoints = CheckpointCallback(save_freq=10000 // n_envs, save_path=str(out / "checkpoints"))
model.learn(timesteps, callback=[evaluation, checkpoints], tb_log_name="tb")
model.save(out / "model.zip")
venv.close()
eval_env.close()
"""

# What PEER hard-codes, as robolab's resolved config names it.
PEER_SETTINGS = {
    "seed": SEED,
    "n_envs": 8,
    "policy": "MlpPolicy",
    "normalize": False,
    "env_kwargs": {},
    "train_env_kwargs": {},
    "max_episode_steps": None,
    "vec_env": "dummy",
    "eval_freq": 5000,
    "eval_episodes": 10,
    "eval_same_episodes": False,
    "deterministic": True,
    "checkpoint_freq": 10000,
    "torch_threads": 1,
    "env_wrapper": None,
    "target_return": None,
    "init_from": None,
    "algo_kwargs": {
        "n_steps": 32,
        "batch_size": 256,
        "gae_lambda": 0.8,
        "gamma": 0.98,
        "n_epochs": 20,
        "ent_coef": 0.0,
        "learning_rate": "lin_0.001",
        "clip_range": "lin_0.2",
    },
}


def check_peer(timesteps: int) -> None:
    """Refuse to measure if robolab's config of the run is not what PEER does."""
    from robolab.training.config import resolve_deep

    config = resolve_deep(ENV, ALGO, n_timesteps=timesteps).to_dict()
    differ = {k: (config.get(k), v) for k, v in PEER_SETTINGS.items() if config.get(k) != v}
    if differ:
        raise SystemExit(f"the peer no longer matches the config (robolab's, peer's): {differ}")


def commands(out: Path, timesteps: int) -> dict[str, list[str]]:
    return {
        "robolab": [
            sys.executable,
            "-m",
            "robolab.cli",
            "train",
            "--env",
            ENV,
            "--algo",
            ALGO,
            "--timesteps",
            str(timesteps),
            "--json",
            "--runs",
            str(out),
        ],
        "sb3": [sys.executable, "-c", PEER, str(out), str(timesteps)],
    }


def measure(argv: list[str]) -> dict[str, float]:
    """CPU seconds (user, system: the process and everything it waited for) and wall seconds."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{argv[:4]} exited with {done.returncode}:\n{done.stderr[-2000:]}")
    user, system = after.ru_utime - before.ru_utime, after.ru_stime - before.ru_stime
    return {
        "cpu_s": round(user + system, 3),
        "user_s": round(user, 3),
        "sys_s": round(system, 3),
        "wall_s": round(wall, 3),
    }


def _spread(values: list[float]) -> dict[str, float]:
    return {
        "median": round(statistics.median(values), 4),
        "min": round(min(values), 4),
        "max": round(max(values), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5, help="robolab/sb3 pairs (default 5)")
    parser.add_argument("--timesteps", type=int, default=20_000)
    add_arguments(parser)
    args = parser.parse_args()
    check_peer(args.timesteps)
    shown = commands(Path("TMP"), args.timesteps)
    shown_robolab = "robolab " + " ".join(shown["robolab"][3:])
    cpu: dict[str, list[float]] = {"robolab": [], "sb3": []}
    wall: dict[str, list[float]] = {"robolab": [], "sb3": []}
    for pair in range(args.pairs):
        for who in ("robolab", "sb3"):
            with tempfile.TemporaryDirectory(prefix=f"train_overhead_{who}_") as tmp:
                figures = measure(commands(Path(tmp), args.timesteps)[who])
            cpu[who].append(figures["cpu_s"])
            wall[who].append(figures["wall_s"])
            record(
                "train_overhead",
                measurement=who,
                pair=pair,
                timesteps=args.timesteps,
                run_command=shown_robolab if who == "robolab" else "python -c PEER TMP",
                **figures,
            )
    ratios = [r / s for r, s in zip(cpu["robolab"], cpu["sb3"], strict=True)]
    wall_ratios = [r / s for r, s in zip(wall["robolab"], wall["sb3"], strict=True)]
    summary: dict[str, Any] = {
        "measurement": "summary",
        "pairs": args.pairs,
        "timesteps": args.timesteps,
        "run_command": shown_robolab,
        "cpu_ratio": _spread(ratios),
        "wall_ratio": _spread(wall_ratios),
        "robolab_cpu_s": _spread(cpu["robolab"]),
        "sb3_cpu_s": _spread(cpu["sb3"]),
        "target": f"median cpu_ratio <= {TARGET}",
        "met": statistics.median(ratios) <= TARGET,
    }
    record("train_overhead", **summary)


if __name__ == "__main__":
    main()
