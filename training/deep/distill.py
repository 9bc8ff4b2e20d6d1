"""A wheel-speed cleaner distilled from a tile-move cleaner (DAgger), into a PPO run directory.

The teacher is a tile-move policy (a ``robolab/CleanerTiles-v0`` run, e.g. the shipped
``pretrained:cleaner``) driving ``robolab/CleanerMaps-v0``'s wheels through the tile-move
controller (:class:`robolab.controllers.TileMoveDriver`): at a tile centre it asks the tile
policy for a move, from the same maps the wheel env observes, then commands the wheel speeds
the controller would, one 50 ms control step at a time, until the move ends. Its state
follows whoever drives: when the student strays onto another tile the move is dropped and
the teacher decides again from where the robot is.

The student is the actor-critic of PPO's ``MultiInputPolicy`` on ``robolab/CleanerMaps-v0``
(the scale-grouped CNN of :mod:`robolab.training.deep.extractors`), trained by DAgger (Ross,
Gordon and Bagnell, AISTATS 2011): round 0 lets the teacher drive; in round ``i`` the
student drives each step with probability ``1 - beta**i`` and the teacher labels every step
it saw. All rounds' data are kept; after each round the student takes ``updates`` Adam steps
on it: the squared error of its mean command against the teacher's plus the critic's squared
error against the discounted return that followed (scaled by the returns' variance); its
Gaussian's standard deviation is then set to the mean's RMS error, a start for PPO's
exploration. (The negative log-likelihood under the Gaussian, from SB3's initial standard
deviation of 1, with PPO's gradient clipping at 0.5 and a rate of 3e-4, hardly moved the
mean: held-out error 0.34 against 0.12 with this loss, on the same 6 teacher episodes.) The
student sees its pose within the tile grid (``tile_pose``): without it the same fit's
held-out error was 0.135. After each round the student's mean plays the same
``eval_episodes`` generated rooms in MuJoCo; the best by mean return is the run's
``best_policy.*``. SIGINT or SIGTERM stops after the episode under way, keeping the run's
files.

The run directory is a PPO run of ``robolab/CleanerMaps-v0`` (``config.yaml`` as
``robolab train`` resolves it, ``metrics.csv`` per collected episode, ``eval.csv`` per round,
the code-free policies, ``learning_curve.png``) plus ``distill.json`` (the teacher and every
DAgger setting), so ``robolab evaluate RUN --layout L`` measures it and ``robolab train --env
robolab/CleanerMaps-v0 --algo ppo init_from=RUN`` fine-tunes it.

Run: ``python -m robolab.training.deep.distill --teacher pretrained:cleaner --runs runs``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.controllers import TileMoveDriver
from robolab.fileio import atomic_write_text
from robolab.training import runs
from robolab.training.config import ConfigError, parse_overrides, resolve_deep
from robolab.training.deep.run import (
    BEST_POLICY,
    EVAL_SEED_OFFSET,
    POLICY,
    build_model,
    named_policy_file,
)
from robolab.training.deep.safe_policy import read_policy, write_policy

__all__ = ["DaggerSettings", "build_parser", "distill", "main", "tile_teacher"]

ENV = "robolab/CleanerMaps-v0"
TILES = "robolab/CleanerTiles-v0"
DISTILL = "distill.json"


def tile_teacher(
    env: gym.Env, source: str | Path, *, deterministic: bool = True, seed: int = 0
) -> TileMoveDriver:
    """The tile-move policy of the run ``source`` names (a run directory or
    ``pretrained:NAME``; its best policy, read in the code-free format) driving ``env``'s
    wheels: a :class:`robolab.controllers.TileMoveDriver`. ``deterministic`` takes the tile
    policy's most likely move, else a sample seeded with ``seed``. A run of another env, or
    one whose maps differ from ``env``'s (``obstacles``), is a ConfigError."""
    path = runs.policy_path(source)
    if not (path / runs.CONFIG).is_file():
        raise ConfigError(f"teacher={str(source)!r} is not a run directory (no {runs.CONFIG})")
    config = runs.load_config(path)
    if config["env"] != TILES:
        raise ConfigError(
            f"teacher={str(source)!r} is a run of {config['env']}; the teacher is a {TILES} run"
        )
    raw = env.unwrapped
    theirs = (config.get("env_kwargs") or {}).get("obstacles", "known")
    if theirs != getattr(raw, "obstacle_mode", theirs):
        raise ConfigError(
            f"teacher={str(source)!r} was trained with obstacles={theirs!r}, the env has "
            f"obstacles={raw.obstacle_mode!r}: the maps would differ"
        )
    policy = read_policy(named_policy_file(path, setting="teacher"))
    if not deterministic:
        policy.set_random_seed(seed)

    def move(obs: dict[str, np.ndarray]) -> Any:
        return policy.predict(policy.normalize(obs), deterministic=deterministic)

    return TileMoveDriver(env, move)


@dataclass
class DaggerSettings:
    """Every setting of a distillation (saved as the run's ``distill.json``)."""

    teacher: str  # the tile-move run (its best policy), or pretrained:NAME
    teacher_deterministic: bool = True  # the tile policy's mode (a sample: labels disagree)
    seed: int = 0
    rounds: int = 10  # DAgger rounds; round 0 is the teacher's alone
    episodes: int = 12  # collected episodes per round
    beta: float = 0.5  # the teacher drives a step with probability beta**round
    max_episode_steps: int = 6000  # per collected episode (300 s)
    keep_every: int = 2  # keep every k-th step of an episode (neighbours are near copies)
    updates: int = 2000  # Adam steps after each round
    batch_size: int = 256
    learning_rate: float = 1e-3
    value_coef: float = 0.5  # on the variance-scaled critic error
    gamma: float = 0.995  # of the critic's returns (the PPO config's for CleanerMaps-v0)
    eval_episodes: int = 5  # generated rooms played after every round (the same each time)
    layout: str = "random"  # the training rooms (never a built-in)
    tile_pose: bool = True  # the student sees its pose within the tile grid (CleanerMapsEnv)
    run_max_episode_steps: int = 12000  # the run's episode (600 s): evaluate and fine-tune

    def check(self) -> None:
        """Counts at least 1 (``keep_every`` too), ``beta`` in [0, 1], rates positive."""
        from robolab.checks import check_number

        counts = ("rounds", "episodes", "max_episode_steps", "keep_every", "updates")
        for name in (*counts, "batch_size", "eval_episodes", "run_max_episode_steps"):
            check_number(name, getattr(self, name), 1, integer=True)
        check_number("seed", self.seed, 0, integer=True)
        check_number("beta", self.beta, 0.0, 1.0)
        check_number("gamma", self.gamma, 0.0, 1.0)
        check_number("learning_rate", self.learning_rate, 0.0, low_open=True)
        check_number("value_coef", self.value_coef, 0.0)


class _Buffer:
    """The aggregated data: maps (uint8), vectors, teacher commands and returns."""

    def __init__(self) -> None:
        self.maps: list[np.ndarray] = []
        self.vector: list[np.ndarray] = []
        self.action: list[np.ndarray] = []
        self.ret: list[np.ndarray] = []

    def add(self, maps, vector, action, ret) -> None:
        self.maps.append(np.asarray(maps, dtype=np.uint8))
        self.vector.append(np.asarray(vector, dtype=np.float32))
        self.action.append(np.asarray(action, dtype=np.float32))
        self.ret.append(np.asarray(ret, dtype=np.float32))

    def arrays(self) -> tuple[np.ndarray, ...]:
        return tuple(np.concatenate(x) for x in (self.maps, self.vector, self.action, self.ret))

    def __len__(self) -> int:
        return sum(len(a) for a in self.action)


def _returns(rewards: list[float], gamma: float) -> np.ndarray:
    out = np.empty(len(rewards), dtype=np.float64)
    acc = 0.0
    for i in range(len(rewards) - 1, -1, -1):
        acc = rewards[i] + gamma * acc
        out[i] = acc
    return out


def _student_action(policy: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
    action, _ = policy.predict(obs, deterministic=True)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def _collect(env, teacher, student, beta_now: float, rng, seed: int, s: DaggerSettings):
    """One episode: the teacher labels every step, the student drives with prob 1 - beta_now."""
    obs, _ = env.reset(seed=seed)
    teacher.reset()
    maps, vector, labels, rewards = [], [], [], []
    total, info = 0.0, {}
    for _ in range(s.max_episode_steps):
        label = teacher(obs)
        act = label if rng.random() < beta_now else _student_action(student, obs)
        maps.append(obs["maps"])
        vector.append(obs["vector"])
        labels.append(label)
        obs, reward, terminated, truncated, info = env.step(act)
        rewards.append(float(reward))
        total += float(reward)
        if terminated or truncated:
            break
    keep = slice(None, None, s.keep_every)
    ret = _returns(rewards, s.gamma)
    data = (np.stack(maps)[keep], np.stack(vector)[keep], np.stack(labels)[keep], ret[keep])
    return data, total, len(rewards), float(info.get("coverage", 0.0))


def _evaluate(env, student, s: DaggerSettings) -> dict[str, float]:
    returns, coverage = [], []
    for i in range(s.eval_episodes):
        obs, _ = env.reset(seed=s.seed + EVAL_SEED_OFFSET + i)
        total, info = 0.0, {}
        while True:
            obs, reward, terminated, truncated, info = env.step(_student_action(student, obs))
            total += float(reward)
            if terminated or truncated:
                break
        returns.append(total)
        coverage.append(float(info["coverage"]))
    return {
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_coverage": float(np.mean(coverage)),
    }


def _batch(maps: np.ndarray, vector: np.ndarray, idx: np.ndarray) -> dict[str, Any]:
    import torch as th

    # uint8 maps as floats: the policy's preprocessing scales them by 1/255, as SB3's rollouts
    return {"maps": th.as_tensor(maps[idx]).float(), "vector": th.as_tensor(vector[idx])}


def _fit(model, buffer: _Buffer, s: DaggerSettings, rng: np.random.Generator) -> dict[str, Any]:
    """``updates`` Adam steps on the buffer: the squared error of the student's mean command
    against the teacher's plus the critic's squared error against the returns (scaled by
    their variance); then the Gaussian's standard deviation set to the mean's RMS error."""
    import torch as th

    policy = model.policy
    maps, vector, action, ret = buffer.arrays()
    scale = 1.0 / max(float(np.var(ret)), 1e-6)
    optimizer = th.optim.Adam(policy.parameters(), lr=s.learning_rate)
    policy.set_training_mode(True)
    mse_sum = value_sum = 0.0
    for _ in range(s.updates):
        idx = rng.integers(0, len(action), size=min(s.batch_size, len(action)))
        obs = _batch(maps, vector, idx)
        mean = policy.get_distribution(obs).distribution.mean
        mse = th.mean((mean - th.as_tensor(action[idx])) ** 2)
        value_loss = scale * th.mean(
            (policy.predict_values(obs).flatten() - th.as_tensor(ret[idx])) ** 2
        )
        optimizer.zero_grad()
        (mse + s.value_coef * value_loss).backward()
        optimizer.step()
        mse_sum += mse.item()
        value_sum += value_loss.item()
    policy.set_training_mode(False)
    # PPO's exploration starts at the student's own error, not at SB3's initial std of 1.
    idx = rng.choice(len(action), size=min(4096, len(action)), replace=False)
    with th.no_grad():
        mean = policy.get_distribution(_batch(maps, vector, idx)).distribution.mean
        rms = th.sqrt(th.mean((mean.clamp(-1, 1) - th.as_tensor(action[idx])) ** 2, dim=0))
        policy.log_std.copy_(th.log(rms.clamp(min=0.05)))
    return {"mse": mse_sum / s.updates, "value_loss": value_sum / s.updates, "rms": rms.tolist()}


def _run_config(s: DaggerSettings, overrides: dict[str, Any]):
    """The run's resolved PPO config: ``robolab train``'s for the env, the student's rooms and
    ``tile_pose``, the run's step limit, and ``overrides`` over them."""
    settings = {
        "max_episode_steps": s.run_max_episode_steps,
        **overrides,
        "env_kwargs": {
            "layout": s.layout,
            "tile_pose": s.tile_pose,
            **(overrides.get("env_kwargs") or {}),
        },
    }
    config = resolve_deep(ENV, "ppo", overrides=settings, seed=s.seed)
    config.validate()
    return config


def _student(config):
    """The PPO model whose policy is the student."""
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(ENV, n_envs=1, seed=config.seed, env_kwargs=dict(config.env_kwargs))
    return build_model(config, venv)


def distill(
    s: DaggerSettings,
    runs_root: str | Path = "runs",
    overrides: dict[str, Any] | None = None,
    *,
    progress: bool = True,
) -> Path:
    """Distil ``s.teacher`` into a wheel policy by DAgger (see the module docstring); the run
    directory. ``overrides`` are PPO settings of the run (``robolab train``'s key=value)."""
    import torch as th

    s.check()
    config = _run_config(s, dict(overrides or {}))
    env_kwargs = dict(config.env_kwargs)
    env = gym.make(ENV, max_episode_steps=s.max_episode_steps, **env_kwargs)
    eval_env = gym.make(ENV, max_episode_steps=s.run_max_episode_steps, **env_kwargs)
    try:
        teacher = tile_teacher(env, s.teacher, deterministic=s.teacher_deterministic, seed=s.seed)
        th.manual_seed(s.seed)
        model = _student(config)
    except BaseException:
        env.close()
        eval_env.close()
        raise
    rng = np.random.default_rng(s.seed)
    buffer = _Buffer()
    start = time.perf_counter()
    with (
        runs.open_new_run(runs_root, None, ENV, "ppo", s.seed, config.to_dict()) as run,
        runs.StopSignals() as stop,
    ):
        atomic_write_text(run / DISTILL, json.dumps(asdict(s), indent=1) + "\n")
        metrics = runs.CsvLog(run / runs.METRICS, runs.METRIC_COLUMNS)
        evals = runs.CsvLog(run / runs.EVAL, runs.EVAL_COLUMNS)
        best, episode, steps = -math.inf, 0, 0
        try:
            for round_ in range(s.rounds):
                beta_now = s.beta**round_
                for _ in range(s.episodes):
                    if stop.requested is not None:
                        break
                    data, total, length, _ = _collect(
                        env, teacher, model.policy, beta_now, rng, s.seed * 100_000 + episode, s
                    )
                    buffer.add(*data)
                    episode += 1
                    steps += length
                    metrics.write(
                        {
                            "episode": episode,
                            "return": total,
                            "length": length,
                            "epsilon": beta_now,
                            "wall_time": round(time.perf_counter() - start, 3),
                            "timesteps": steps,
                        }
                    )
                if stop.requested is not None:
                    break
                losses = _fit(model, buffer, s, rng)
                model.num_timesteps = steps
                result = _evaluate(eval_env, model.policy, s)
                evals.write(
                    {
                        "episode": episode,
                        "timesteps": steps,
                        "mean_return": result["mean_return"],
                        "std_return": result["std_return"],
                        "success_rate": "",
                        "mean_coverage": result["mean_coverage"],
                        "wall_time": round(time.perf_counter() - start, 3),
                    }
                )
                if result["mean_return"] > best:
                    best = result["mean_return"]
                    write_policy(model, run, BEST_POLICY, None, deterministic=True)
                if progress:
                    print(
                        f"distill: round {round_} beta {beta_now:.3f} data {len(buffer)} "
                        f"mse {losses['mse']:.4f} value {losses['value_loss']:.3f} eval return "
                        f"{result['mean_return']:.1f} coverage {result['mean_coverage']:.3f}",
                        file=sys.stderr,
                        flush=True,
                    )
            write_policy(model, run, POLICY, None, deterministic=True)
        finally:
            metrics.close()
            evals.close()
            env.close()
            eval_env.close()
        name = Path(str(s.teacher)).name
        runs.plot_learning_curve(run, f"DAgger from {name} on {ENV}", x="timesteps")
    return run


def _flag(text: str) -> bool:
    if text.lower() in ("1", "true", "yes"):
        return True
    if text.lower() in ("0", "false", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m robolab.training.deep.distill``: ``--teacher``,
    ``--runs``, ``--json``, a ``--name`` for every other :class:`DaggerSettings` field, and
    ``key=value`` PPO settings of the run."""
    parser = argparse.ArgumentParser(
        prog="python -m robolab.training.deep.distill", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--teacher", required=True, help=f"a {TILES} run, or pretrained:NAME")
    parser.add_argument("--runs", default="runs", help="where the run directory goes")
    parser.add_argument("--json", action="store_true", help="print one JSON object at the end")
    for f in fields(DaggerSettings):
        if f.name != "teacher":
            kind: Callable[[str], Any] = _flag if f.type in (bool, "bool") else type(f.default)
            parser.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default)
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="PPO settings of the run")
    return parser


def main(argv: list[str] | None = None) -> int:
    """One distillation (:func:`build_parser`); bad settings end with one line on stderr and
    exit status 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    settings = DaggerSettings(**{f.name: getattr(args, f.name) for f in fields(DaggerSettings)})
    start_cpu = time.process_time()
    try:
        settings.check()
        overrides = parse_overrides(args.overrides)
        run = distill(settings, args.runs, overrides, progress=not args.json)
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"{parser.prog}: error: {' '.join(str(err).split())}\n")
    out = {"run": str(run), "cpu_seconds": round(time.process_time() - start_cpu, 1)}
    print(json.dumps(out) if args.json else f"wrote {run}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
