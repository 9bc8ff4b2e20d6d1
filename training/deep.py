"""Deep RL with stable-baselines3 (PPO, A2C, DQN, SAC, TD3) from YAML configs, into run directories.

Hyperparameters live in ``training/configs/deep/<algo>.yaml`` by env id (RL Zoo's format:
``n_envs``, ``n_timesteps``, ``policy``, ``normalize``, ``policy_kwargs``, schedules like
``lin_0.001``); ``key=value`` overrides are checked against the algorithm's real arguments.

A run keeps ``config.yaml``, ``metrics.csv`` (one row per finished episode), ``eval.csv``
(periodic deterministic evaluations), TensorBoard events in ``tb/``, ``checkpoints/`` (model,
replay buffer for off-policy algorithms, normalisation statistics, and a manifest with their
SHA-256 written last, so a checkpoint is used only if complete and intact), ``best_model.zip``,
the final ``model.zip`` and ``vecnormalize.pkl``, and ``learning_curve.png``. Ctrl-C or
SIGTERM stops at the next step, saves a checkpoint and exits normally; ``resume`` continues
from the newest intact checkpoint with the same timestep count, replay buffer and statistics.
"""

from __future__ import annotations

import difflib
import hashlib
import inspect
import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from training import runs
from training.config import CONFIG_DIR, ConfigError, _merge

DEEP_DIR = CONFIG_DIR / "deep"
DEEP_ALGOS = ("ppo", "a2c", "dqn", "sac", "td3")
# Settings of the run, not of the algorithm: defaults.
RUN_SETTINGS: dict[str, Any] = {
    "n_envs": 1,
    "n_timesteps": 100_000,
    "policy": "MlpPolicy",
    "normalize": False,
    "env_kwargs": {},
    "max_episode_steps": None,
    "vec_env": "dummy",
    "eval_freq": 5000,
    "eval_episodes": 10,
    "checkpoint_freq": 10_000,
    "keep_checkpoints": 3,
    "target_return": None,
    "noise_type": None,
    "noise_std": 0.1,
    # Threads for torch. On the 2-core machines here one thread ran SAC 30x faster than two
    # (6 s against 185 s for 1,000 steps of a 128x128 network): small networks gain nothing
    # from more threads and lose much to their contention.
    "torch_threads": 1,
}
DISCRETE_ONLY, CONTINUOUS_ONLY = {"dqn"}, {"sac", "td3"}
_NOT_SETTABLE = {
    "self",
    "policy",
    "env",
    "tensorboard_log",
    "verbose",
    "seed",
    "device",
    "_init_setup_model",
    "action_noise",
}


def algo_class(algo: str):
    from stable_baselines3 import A2C, DQN, PPO, SAC, TD3

    classes = {"ppo": PPO, "a2c": A2C, "dqn": DQN, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ConfigError(f"unknown deep algorithm {algo!r}; use one of {', '.join(DEEP_ALGOS)}")
    return classes[algo]


def algo_parameters(algo: str) -> set[str]:
    """The keyword arguments the stable-baselines3 class really takes (that a config may set)."""
    return set(inspect.signature(algo_class(algo).__init__).parameters) - _NOT_SETTABLE


def check_pair(algo: str, action_space: gym.Space, env_id: str) -> None:
    """Refuse an algorithm that cannot act in this action space, with a suggestion."""
    discrete = isinstance(action_space, gym.spaces.Discrete)
    if algo in DISCRETE_ONLY and not discrete:
        raise ConfigError(
            f"{algo.upper()} needs a discrete action space but {env_id} has {action_space}; "
            "use ppo, a2c, sac or td3, or the env's discrete variant (e.g. robolab/CartPole-v0)"
        )
    if algo in CONTINUOUS_ONLY and discrete:
        raise ConfigError(
            f"{algo.upper()} needs a continuous action space but {env_id} has {action_space}; "
            "use ppo, a2c or dqn, or the env's continuous variant (e.g. robolab/CartPoleContinuous-v0)"
        )


def resolve_deep(
    env: str,
    algo: str,
    *,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    seed: int | None = None,
    n_timesteps: int | None = None,
) -> dict[str, Any]:
    """The full, checked settings of a deep run: run settings plus ``algo_kwargs``."""
    algo_class(algo)
    defaults = yaml.safe_load((DEEP_DIR / f"{algo}.yaml").read_text()) or {}
    layers = [
        ("defaults", RUN_SETTINGS),
        (f"training/configs/deep/{algo}.yaml", defaults.get(env, {})),
    ]
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"config file {str(path)!r} does not exist")
        layers.append((str(path), yaml.safe_load(path.read_text()) or {}))
    layers.append(("key=value overrides", overrides or {}))
    allowed = algo_parameters(algo)
    settings: dict[str, Any] = {}
    for where, layer in layers:
        for key in layer:
            if key not in RUN_SETTINGS and key not in allowed:
                close = difflib.get_close_matches(key, [*RUN_SETTINGS, *allowed], n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ConfigError(
                    f"{where}: {algo.upper()} has no parameter {key!r}{hint}; it takes {', '.join(sorted(allowed))}, and the run settings {', '.join(RUN_SETTINGS)}"
                )
        settings = _merge(settings, layer)
    config = {k: settings.pop(k) for k in RUN_SETTINGS}
    config |= {"env": env, "algo": algo, "seed": 0 if seed is None else seed}
    if n_timesteps is not None:
        config["n_timesteps"] = n_timesteps
    config["algo_kwargs"] = settings
    for name in (
        "n_envs",
        "n_timesteps",
        "eval_freq",
        "eval_episodes",
        "checkpoint_freq",
        "keep_checkpoints",
        "torch_threads",
    ):
        value = config[name]
        if (
            isinstance(value, bool)
            or not isinstance(value, int)
            or value < (0 if name.endswith("freq") else 1)
        ):
            raise ConfigError(
                f"{name} must be an integer >= {0 if name.endswith('freq') else 1}, got {value!r}"
            )
    if config["vec_env"] not in ("dummy", "subproc"):
        raise ConfigError(f"vec_env must be 'dummy' or 'subproc', got {config['vec_env']!r}")
    if config["noise_type"] not in (None, "normal"):
        raise ConfigError(f"noise_type must be null or 'normal', got {config['noise_type']!r}")
    return config


def _schedule(value: Any) -> Any:
    """``"lin_0.001"`` -> a function of SB3's progress_remaining (1 -> 0) falling from 0.001 to 0."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return value


def _policy_kwargs(value: Any) -> dict[str, Any] | None:
    if value is None or isinstance(value, dict):
        return value
    if isinstance(value, str) and value.startswith("dict("):
        import torch.nn as nn

        # RL Zoo writes policy_kwargs as a Python expression; evaluate it with nothing but dict and nn.
        return eval(value, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307
    raise ConfigError(f"policy_kwargs must be a mapping or 'dict(...)', got {value!r}")


def make_vec(config: dict[str, Any], n_envs: int | None = None, seed_offset: int = 0):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    env_kwargs = dict(config.get("env_kwargs") or {})
    if config.get("max_episode_steps"):
        env_kwargs["max_episode_steps"] = config["max_episode_steps"]
    return make_vec_env(
        config["env"],
        n_envs=n_envs or config["n_envs"],
        seed=config["seed"] + seed_offset,
        env_kwargs=env_kwargs,
        vec_env_cls=SubprocVecEnv if config["vec_env"] == "subproc" else DummyVecEnv,
    )


def _normalize_kwargs(config: dict[str, Any]) -> dict[str, Any] | None:
    norm = config.get("normalize")
    if not norm:
        return None
    kwargs = dict(norm) if isinstance(norm, dict) else {}
    kwargs.setdefault("gamma", config["algo_kwargs"].get("gamma", 0.99))
    return kwargs


def build_model(config: dict[str, Any], venv, tensorboard_log: str | None):
    import copy

    import torch

    torch.set_num_threads(int(config.get("torch_threads") or 1))
    cls = algo_class(config["algo"])
    # A copy: stable-baselines3 adds to policy_kwargs, and the config is saved as it was given.
    kwargs = {k: _schedule(v) for k, v in copy.deepcopy(config["algo_kwargs"]).items()}
    kwargs["policy_kwargs"] = _policy_kwargs(kwargs.get("policy_kwargs"))
    if config["noise_type"] == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        n = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), config["noise_std"] * np.ones(n))
    try:
        return cls(
            config["policy"],
            venv,
            seed=config["seed"],
            tensorboard_log=tensorboard_log,
            verbose=0,
            device="cpu",
            **kwargs,
        )
    except (TypeError, ValueError, AssertionError) as err:
        raise ConfigError(f"{config['algo'].upper()} refused the settings: {err}") from err


# -- checkpoints ---------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def save_checkpoint(run: Path, model, venv, keep: int) -> Path:
    """Model (+ replay buffer, + normalisation) under checkpoints/, then a manifest with hashes."""
    folder = run / "checkpoints"
    folder.mkdir(exist_ok=True)
    step = int(model.num_timesteps)
    name = f"{step:010d}"
    files = {"model": f"{name}_model.zip"}
    model.save(folder / f".{name}_model.part.zip")
    os.replace(folder / f".{name}_model.part.zip", folder / files["model"])
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        files["replay_buffer"] = f"{name}_replay.pkl"
        model.save_replay_buffer(folder / f".{name}_replay.part.pkl")
        os.replace(folder / f".{name}_replay.part.pkl", folder / files["replay_buffer"])
    from stable_baselines3.common.vec_env import VecNormalize

    if isinstance(venv, VecNormalize):
        files["vecnormalize"] = f"{name}_vecnormalize.pkl"
        venv.save(str(folder / f".{name}_vecnormalize.part.pkl"))
        os.replace(folder / f".{name}_vecnormalize.part.pkl", folder / files["vecnormalize"])
    manifest = {
        "timesteps": step,
        "files": files,
        "sha256": {k: _sha256(folder / v) for k, v in files.items()},
    }
    runs.atomic_write_text(folder / f"{name}.json", json.dumps(manifest, indent=1))
    for old in sorted(folder.glob("*.json"))[:-keep]:
        for f in json.loads(old.read_text())["files"].values():
            (folder / f).unlink(missing_ok=True)
        old.unlink()
    return folder / f"{name}.json"


def intact_checkpoints(run: Path) -> list[tuple[dict[str, Any], str | None]]:
    """Manifests newest first, each with None if intact or the reason it is not."""
    out = []
    for manifest_path in sorted((run / "checkpoints").glob("*.json"), reverse=True):
        try:
            manifest = json.loads(manifest_path.read_text())
            problem = None
            for key, name in manifest["files"].items():
                path = run / "checkpoints" / name
                if not path.is_file():
                    problem = f"{name} is missing"
                elif _sha256(path) != manifest["sha256"][key]:
                    problem = f"{name} does not match its SHA-256 (corrupted or half-written)"
                if problem:
                    break
        except (json.JSONDecodeError, KeyError) as err:
            manifest, problem = (
                {"timesteps": -1, "files": {}},
                f"{manifest_path.name} is unreadable ({err})",
            )
        out.append((manifest, problem))
    return out


# -- training --------------------------------------------------------------------------------------
class _Stop:
    """SIGINT / SIGTERM ask training to stop at the next step (a second SIGINT interrupts)."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Stop:
        def handler(signum, frame):
            if self.requested and signum == signal.SIGINT:
                raise KeyboardInterrupt
            self.requested = True

        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _run_callback(
    config,
    run: Path,
    eval_env,
    stop: _Stop,
    start_timesteps: int,
    progress: bool,
    wall_offset: float,
):
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization
    from tqdm import tqdm

    class RunCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.metrics = runs.CsvLog(
                run / runs.METRICS,
                ("episode", "return", "length", "epsilon", "wall_time", "timesteps"),
            )
            self.evals = runs.CsvLog(
                run / runs.EVAL,
                (
                    "episode",
                    "timesteps",
                    "mean_return",
                    "std_return",
                    "success_rate",
                    "mean_coverage",
                    "wall_time",
                ),
            )
            self.episode = len(runs.read_csv(run / runs.METRICS))
            self.recent: list[float] = []
            self.start = time.perf_counter() - wall_offset
            self.next_eval = (
                (start_timesteps // config["eval_freq"] + 1) * config["eval_freq"]
                if config["eval_freq"]
                else None
            )
            self.next_ckpt = (
                (start_timesteps // config["checkpoint_freq"] + 1) * config["checkpoint_freq"]
                if config["checkpoint_freq"]
                else None
            )
            self.best = max(
                (r["mean_return"] for r in runs.read_csv(run / runs.EVAL)), default=-np.inf
            )
            self.reached_target_at: int | None = None
            self.bar = tqdm(
                total=config["n_timesteps"],
                initial=start_timesteps,
                desc=f"{config['algo']} {config['env']}",
                unit="step",
                disable=not progress,
                file=sys.stderr,
                mininterval=0.5,
                smoothing=0.1,
            )

        def _on_step(self) -> bool:
            wall = round(time.perf_counter() - self.start, 3)
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.episode += 1
                    r, length = float(info["episode"]["r"]), int(info["episode"]["l"])
                    self.recent = (self.recent + [r])[-100:]
                    self.metrics.write(
                        {
                            "episode": self.episode,
                            "return": r,
                            "length": length,
                            "epsilon": getattr(self.model, "exploration_rate", float("nan")),
                            "wall_time": wall,
                            "timesteps": self.num_timesteps,
                        }
                    )
                    self.logger.record("charts/episodic_return", r)
                    self.logger.record("charts/episodic_length", length)
            self.bar.update(self.num_timesteps - self.bar.n)
            if self.recent:
                self.bar.set_postfix(mean_return=f"{np.mean(self.recent):.1f}", refresh=False)
            if self.next_ckpt is not None and self.num_timesteps >= self.next_ckpt:
                save_checkpoint(run, self.model, self.training_env, config["keep_checkpoints"])
                self.next_ckpt += config["checkpoint_freq"]
            if self.next_eval is not None and self.num_timesteps >= self.next_eval:
                self.next_eval += config["eval_freq"]
                if isinstance(self.training_env, VecNormalize):
                    sync_envs_normalization(self.training_env, eval_env)
                returns, lengths = evaluate_policy(
                    self.model,
                    eval_env,
                    n_eval_episodes=config["eval_episodes"],
                    deterministic=True,
                    return_episode_rewards=True,
                    warn=False,
                )
                mean = float(np.mean(returns))
                self.evals.write(
                    {
                        "episode": self.episode,
                        "timesteps": self.num_timesteps,
                        "mean_return": mean,
                        "std_return": float(np.std(returns)),
                        "success_rate": "",
                        "mean_coverage": "",
                        "wall_time": wall,
                    }
                )
                self.logger.record("eval/mean_reward", mean)
                if mean > self.best:
                    self.best = mean
                    self.model.save(run / ".best_model.part.zip")
                    os.replace(run / ".best_model.part.zip", run / "best_model.zip")
                if config["target_return"] is not None and mean >= config["target_return"]:
                    self.reached_target_at = self.num_timesteps
                    return False
            return not stop.requested

        def _on_training_end(self) -> None:
            self.bar.close()

        def close(self) -> None:
            self.metrics.close()
            self.evals.close()

    return RunCallback()


@dataclass
class DeepResult:
    run: Path
    timesteps: int
    seconds: float
    interrupted: bool
    reached_target_at: int | None
    resumed_from: int | None


def _eval_env(config: dict[str, Any], norm: dict[str, Any] | None):
    from stable_baselines3.common.vec_env import VecNormalize

    env = make_vec(config, n_envs=1, seed_offset=10_000)
    if norm is not None:
        env = VecNormalize(env, training=False, norm_reward=False, **norm)
    return env


def _learn(
    config, run: Path, model, venv, start_timesteps: int, progress: bool, resumed_from: int | None
) -> DeepResult:
    norm = _normalize_kwargs(config)
    eval_env = _eval_env(config, norm)
    rows = runs.read_csv(run / runs.METRICS)
    wall_offset = rows[-1]["wall_time"] if rows else 0.0
    start = time.perf_counter()
    with _Stop() as stop:
        callback = _run_callback(
            config, run, eval_env, stop, start_timesteps, progress, wall_offset
        )
        interrupted = False
        try:
            remaining = config["n_timesteps"] - start_timesteps
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=callback,
                    reset_num_timesteps=start_timesteps == 0,
                    tb_log_name="tb",
                    progress_bar=False,
                )
        except KeyboardInterrupt:
            interrupted = True
        finally:
            callback.bar.close()
            callback.close()
        interrupted = interrupted or stop.requested
        save_checkpoint(run, model, venv, config["keep_checkpoints"])
        if not interrupted:
            model.save(run / ".model.part.zip")
            os.replace(run / ".model.part.zip", run / "model.zip")
            from stable_baselines3.common.vec_env import VecNormalize

            if isinstance(venv, VecNormalize):
                venv.save(str(run / ".vecnormalize.part.pkl"))
                os.replace(run / ".vecnormalize.part.pkl", run / "vecnormalize.pkl")
        runs.plot_learning_curve(
            run, f"{config['algo']} on {config['env']} (seed {config['seed']})", x="timesteps"
        )
    venv.close()
    eval_env.close()
    return DeepResult(
        run,
        int(model.num_timesteps),
        time.perf_counter() - start,
        interrupted,
        callback.reached_target_at,
        resumed_from,
    )


def train_deep(
    config: dict[str, Any], runs_root: str | Path = "runs", progress: bool = True
) -> DeepResult:
    """Train a new run of ``config`` (from :func:`resolve_deep`)."""
    from stable_baselines3.common.vec_env import VecNormalize

    probe = gym.make(config["env"], **(config.get("env_kwargs") or {}))
    check_pair(config["algo"], probe.action_space, config["env"])
    if config.get("normalize") and not isinstance(probe.observation_space, gym.spaces.Box):
        raise ConfigError(
            f"normalize needs a Box observation space and {config['env']} has "
            f"{probe.observation_space}; set normalize=false"
        )
    probe.close()
    venv = make_vec(config)
    norm = _normalize_kwargs(config)
    if norm is not None:
        venv = VecNormalize(venv, **norm)
    run = runs.new_run_dir(runs_root, config["env"], config["algo"], config["seed"])
    model = build_model(config, venv, str(run))  # a bad setting fails here, before training
    runs.save_config(run, config)
    return _learn(config, run, model, venv, 0, progress, None)


def resume_deep(run: str | Path, progress: bool = True) -> DeepResult:
    """Continue a run from its newest intact checkpoint."""
    from stable_baselines3.common.vec_env import VecNormalize

    run = Path(run)
    config = runs.load_config(run)
    if config.get("algo") not in DEEP_ALGOS:
        raise ConfigError(
            f"{run} is a {config.get('algo')!r} run; --resume continues deep runs ({', '.join(DEEP_ALGOS)})"
        )
    cls = algo_class(config["algo"])
    tried = []
    for manifest, problem in intact_checkpoints(run):
        if problem is not None:
            tried.append(problem)
            print(
                f"resume: skipping checkpoint at {manifest['timesteps']} timesteps: {problem}",
                file=sys.stderr,
            )
            continue
        folder = run / "checkpoints"
        venv = make_vec(config)
        try:
            if "vecnormalize" in manifest["files"]:
                venv = VecNormalize.load(str(folder / manifest["files"]["vecnormalize"]), venv)
                venv.training = True
            model = cls.load(
                folder / manifest["files"]["model"],
                env=venv,
                device="cpu",
                tensorboard_log=str(run),
            )
        except (ValueError, AssertionError) as err:  # SB3 asserts on mismatched spaces
            raise ConfigError(
                f"{run}: its checkpoint no longer fits the env ({err}); the env or the config changed since the run was made"
            ) from err
        if "replay_buffer" in manifest["files"]:
            model.load_replay_buffer(folder / manifest["files"]["replay_buffer"])
        step = int(manifest["timesteps"])
        # Episodes logged after this checkpoint will be played again: drop them.
        for name in (runs.METRICS, runs.EVAL):
            rows = [r for r in runs.read_csv(run / name) if r["timesteps"] <= step]
            _rewrite_csv(run / name, rows)
        print(f"resume: continuing {run} from {step} timesteps", file=sys.stderr)
        return _learn(config, run, model, venv, step, progress, step)
    reasons = "; ".join(tried) or "it has no checkpoints"
    raise ConfigError(f"{run} cannot be resumed: {reasons}")


def _rewrite_csv(path: Path, rows: list[dict[str, float]]) -> None:
    if not path.is_file():
        return
    header = path.read_text().splitlines()[0]
    columns = header.split(",")

    def fmt(v: float) -> str:
        if v != v:  # NaN
            return ""
        return str(int(v)) if float(v).is_integer() else repr(v)

    lines = [header] + [",".join(fmt(r[c]) for c in columns) for r in rows]
    runs.atomic_write_text(path, "\n".join(lines) + "\n")


class DeepPolicy:
    """A deep run's policy as ``obs -> action``: normalised observations, deterministic actions."""

    def __init__(self, run: str | Path, which: str = "final") -> None:
        run = Path(run)
        config = runs.load_config(run)
        cls = algo_class(config["algo"])
        norm_path = None
        if which == "best" and (run / "best_model.zip").is_file():
            path = run / "best_model.zip"
            norm_path = run / "vecnormalize.pkl"
        elif (run / "model.zip").is_file():
            path, norm_path = run / "model.zip", run / "vecnormalize.pkl"
        else:
            intact = [m for m, problem in intact_checkpoints(run) if problem is None]
            if not intact:
                raise FileNotFoundError(f"{run} has no model.zip and no intact checkpoint to load")
            files = intact[0]["files"]
            path = run / "checkpoints" / files["model"]
            norm_path = (
                run / "checkpoints" / files["vecnormalize"] if "vecnormalize" in files else None
            )
        self.model = cls.load(path, device="cpu")
        self.obs_rms = None
        if norm_path is not None and norm_path.is_file():
            import pickle

            with norm_path.open("rb") as f:
                vecnorm = pickle.load(f)
            self.obs_rms, self.clip, self.eps = vecnorm.obs_rms, vecnorm.clip_obs, vecnorm.epsilon
        self.config = config

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        return np.clip(
            (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip
        )

    def __call__(self, obs: Any) -> Any:
        action, _ = self.model.predict(self.normalize(np.asarray(obs)), deterministic=True)
        return action
