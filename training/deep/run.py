"""Deep RL with stable-baselines3 (PPO, A2C, DQN, SAC, TD3) from YAML configs, into run directories.

Settings are a :class:`robolab.training.config.DeepConfig` (``resolve_deep``: RL Zoo's format in
``training/configs/deep/<algo>.yaml``, checked before anything is created). A run keeps
``config.yaml``, ``metrics.csv`` (one row per finished episode; a team run's one per team
episode, its return the sum of the robots'), ``eval.csv`` (periodic deterministic
evaluations, by SB3's ``EvalCallback``; a team run's by :func:`_team_evaluation`),
TensorBoard events in ``tb_*/``, ``checkpoints/`` (model, replay buffer for off-policy
algorithms, normalisation statistics, and a manifest with their SHA-256 written last: see
:mod:`robolab.training.runs`), ``best_model.zip`` (+ ``best_vecnormalize.pkl``, the statistics it
was evaluated with), the final ``model.zip`` and ``vecnormalize.pkl``, and
``learning_curve.png``. Beside each SB3 model (best, final, every checkpoint) the same policy
is written in a format that cannot carry code (``best_policy.*``, ``policy.*``,
``checkpoints/<step>_policy.*``: :mod:`robolab.training.deep.safe_policy`), which is all that evaluate,
render, report and ``init_from`` read by default; resuming reads SB3's pickled files, so a
run is resumed only by whoever trusts it. Every file but the CSVs is written to a temporary name and renamed (:func:`robolab.fileio.atomic_path`), and a
run directory is locked while a process writes it. Ctrl-C or SIGTERM stops at the next step,
saves a checkpoint and exits normally; :func:`resume_deep` continues from the newest intact
checkpoint with the same timestep count, replay buffer, statistics and torch threads.
"""

from __future__ import annotations

import copy
import pickle
import sys
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.fileio import atomic_path
from robolab.team import TeamPolicy
from robolab.training import runs
from robolab.training.config import (
    DEEP_ALGOS,
    ConfigError,
    DeepConfig,
    deep_algo_class,
    parse_policy_kwargs,
    resolve_deep,
)
from robolab.training.deep.safe_policy import pickle_refusal
from robolab.training.wrappers import import_named, resolve_wrapper

__all__ = [
    "DEEP_ALGOS",
    "DEEP_TEAM_ENVS",
    "BEST_POLICY",
    "POLICY",
    "DeepResult",
    "ModelFileError",
    "algo_class",
    "build_model",
    "init_policy",
    "check_env_fits",
    "check_pair",
    "check_model_file",
    "export_run",
    "load_model",
    "load_vecnormalize",
    "make_vec",
    "named_policy_file",
    "parse_policy_kwargs",
    "resolve_deep",
    "resume_deep",
    "save_checkpoint",
    "train_deep",
    "is_team_env",
]

DISCRETE_ONLY, CONTINUOUS_ONLY = {"dqn"}, {"sac", "td3"}
algo_class = deep_algo_class
BEST_MODEL, BEST_VECNORMALIZE = "best_model.zip", "best_vecnormalize.pkl"
MODEL, VECNORMALIZE = "model.zip", "vecnormalize.pkl"
# The code-free policies (robolab.training.deep.safe_policy): <name>.json, .safetensors, _normalize.npz.
BEST_POLICY, POLICY = "best_policy", "policy"


class ModelFileError(ValueError):
    """A model or statistics file that cannot be read (truncated, corrupted, not SB3's)."""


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


def _schedule(value: Any) -> Any:
    """``"lin_0.001"`` -> a function of SB3's progress_remaining (1 -> 0) falling from 0.001 to 0."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return value


def _policy_kwargs(value: Any) -> dict[str, Any] | None:
    if isinstance(value, str) and value.startswith("dict("):
        value = parse_policy_kwargs(value)  # RL Zoo writes policy_kwargs as Python
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ConfigError(f"policy_kwargs must be a mapping or 'dict(...)', got {value!r}")
    extractor = value.get("features_extractor_class")
    if isinstance(extractor, str):  # a class named in YAML, e.g. robolab.training.deep.extractors:MapsExtractor
        try:
            value = {
                **value,
                "features_extractor_class": import_named(extractor, "features_extractor_class"),
            }
        except ValueError as err:
            raise ConfigError(str(err)) from None
    return value


# -- teams (PettingZoo ParallelEnvs, parameter-shared through SuperSuit) ---------------------------
# The team envs of physics robots, which this deep path trains (robolab/team.py has them all;
# TeamGrid-v0's tabular learners are training/tabular/team.py's).
DEEP_TEAM_ENVS = ("TeamCleaner-v0", "TeamCleanerTiles-v0")
# The eval envs' seeds: the run's seed plus this, apart from the training envs' seed + rank.
EVAL_SEED_OFFSET = 10_000


def is_team_env(env_id: str) -> bool:
    """Whether ``env_id`` is a team env that this deep path trains (``DEEP_TEAM_ENVS``)."""
    from robolab.team import team_env_id

    return team_env_id(env_id) in DEEP_TEAM_ENVS


def _team_vec(config: DeepConfig, n_envs: int, seed: int, env_kwargs: dict[str, Any]):
    """``n_envs`` copies of the team, each agent one slot of an SB3 VecEnv (SuperSuit's
    ``pettingzoo_env_to_vec_env_v1`` and ``concat_vec_envs_v1``): one policy for every
    robot, trained on all their experience. ``max_episode_steps`` is the team's ``max_steps``."""
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class SeededTeamVec(SB3VecEnvWrapper):
        """SuperSuit's SB3 adapter with the ``seed`` SB3 calls (the next reset takes it)."""

        def __init__(self, venv) -> None:
            super().__init__(venv)
            self._seed: int | None = None

        def seed(self, seed: int | None = None) -> list[None]:
            self._seed = seed
            return [None] * self.num_envs

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            if attr_name == "render_mode":  # training renders nothing; SB3 asks every VecEnv
                return [None] * self.num_envs
            return super().get_attr(attr_name, indices)

        def reset(self, seed: int | None = None, options: Any = None):
            seed, self._seed = (self._seed if seed is None else seed), None
            observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
            return observations

    from robolab.training.team_runs import make_team_env

    team = ss.pettingzoo_env_to_vec_env_v1(
        make_team_env({"env": config.env, "env_kwargs": env_kwargs})
    )
    venv = SeededTeamVec(ss.concat_vec_envs_v1(team, n_envs, num_cpus=0, base_class="gymnasium"))
    venv.seed(seed)
    return VecMonitor(venv)


def _team_eval_env(config: DeepConfig):
    """The team env a team run is evaluated in: ``env_kwargs`` (not ``train_env_kwargs``) and
    the run's ``max_episode_steps``, as ``robolab evaluate RUN`` makes it."""
    from robolab.training.team_runs import make_team_env

    return make_team_env(config.to_dict())


class _ModelActs:
    """The model being trained as ``obs batch -> actions``: observations normalised with the
    training envs' current statistics (``normalize_obs`` reads them, it does not update them),
    the most likely action or (``deterministic: false``) a sample."""

    def __init__(self, model, deterministic: bool) -> None:
        self.model, self.deterministic = model, deterministic

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        vecnorm = self.model.get_vec_normalize_env()
        if vecnorm is not None:
            obs = vecnorm.normalize_obs(obs)
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return action


def _team_evaluation(config: DeepConfig, run: Path, env, run_callback, start_timesteps: int):
    """The periodic evaluation of a team run (SB3's ``EvalCallback`` cannot: it counts
    episodes per VecEnv slot, and a team's slots are its robots).

    Every ``eval_freq`` timesteps (SB3's, counted over every robot's slot, as training's
    ``n_timesteps``) the shared policy (:class:`TeamPolicy`) plays ``eval_episodes`` whole
    episodes of ``env``, a team env of its own (:func:`_team_eval_env`), one after another:
    seeds ``seed + EVAL_SEED_OFFSET + i`` for episode i, the same at every evaluation with
    ``eval_same_episodes``, else the next ``eval_episodes`` seeds at each evaluation (by the
    evaluation's number, so a resumed run plays what it would have). A sampling policy
    (``deterministic: false``) draws from torch's generator seeded with the first episode's
    seed and put back afterwards, so an evaluation is repeatable and training's random stream
    is the one it would be without evaluations. ``robolab evaluate RUN --seed S --episodes
    E``, S the evaluation's first seed (``seed + 10000`` with ``eval_same_episodes``) and
    E = ``eval_episodes``, plays it again with the saved model: the same env and seeds and,
    sampling, the same torch seed (``DeepPolicy`` seeds torch with S).

    Each evaluation is one ``eval.csv`` row (:func:`robolab.training.team_runs.evaluate_team`: the
    team's return, success rate and coverage) and the progress line's ``eval`` figures. The
    best is chosen as single-robot deep runs choose it (SB3's ``EvalCallback``): the highest
    mean return, strictly higher than every evaluation before (after a resume, the rows kept
    in ``eval.csv``); it is saved as ``best_model.zip`` with ``best_vecnormalize.pkl``, the
    statistics it was evaluated with. Training stops once the mean return reaches
    ``target_return``.
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from robolab.training.team_runs import evaluate_team

    freq, episodes = config.eval_freq, config.eval_episodes
    base = config.seed + EVAL_SEED_OFFSET

    class TeamEvaluation(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.evals = runs.CsvLog(run / runs.EVAL, EVAL_COLUMNS)
            self.next_eval = (start_timesteps // freq + 1) * freq
            self.best = max(
                (r["mean_return"] for r in runs.read_csv(run / runs.EVAL)), default=-np.inf
            )
            self.reached_target_at: int | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_eval:
                return True
            number = self.num_timesteps // freq  # this evaluation's number (1, 2, ...)
            self.next_eval = (number + 1) * freq
            first = base if config.eval_same_episodes else base + (number - 1) * episodes
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(first)
                result = evaluate_team(
                    env,
                    TeamPolicy(_ModelActs(self.model, config.deterministic)),
                    range(first, first + episodes),
                )
            mean = result["mean_return"]
            self.evals.write(
                {
                    "episode": run_callback.episode,
                    "timesteps": self.num_timesteps,
                    "mean_return": mean,
                    "std_return": result["std_return"],
                    "success_rate": result["success_rate"],
                    "mean_coverage": result["mean_coverage"],
                    "wall_time": run_callback.wall(),
                }
            )
            run_callback.postfix = {
                "eval_return": f"{mean:.1f}",
                "eval_coverage": f"{result['mean_coverage']:.2f}",
            }
            if mean > self.best:
                self.best = mean
                save_best(run, self.model, config.deterministic)
            if config.target_return is not None and mean >= config.target_return:
                self.reached_target_at = self.num_timesteps
                return False
            return True

        def close(self) -> None:
            self.evals.close()

    return TeamEvaluation()


def make_vec(
    config: DeepConfig, n_envs: int | None = None, seed_offset: int = 0, training: bool = False
):
    """The vectorised envs of ``config``: the training envs (``training``: ``env_kwargs``
    with ``train_env_kwargs`` over them) or evaluation envs (``env_kwargs``)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    env_kwargs = dict(config.env_kwargs or {})
    if training:
        env_kwargs.update(config.train_env_kwargs or {})
    if config.max_episode_steps:
        env_kwargs["max_episode_steps"] = config.max_episode_steps
    if is_team_env(config.env):
        return _team_vec(config, n_envs or config.n_envs, config.seed + seed_offset, env_kwargs)
    return make_vec_env(
        config.env,
        n_envs=n_envs or config.n_envs,
        seed=config.seed + seed_offset,
        env_kwargs=env_kwargs,
        wrapper_class=resolve_wrapper(config.env_wrapper),
        vec_env_cls=SubprocVecEnv if config.vec_env == "subproc" else DummyVecEnv,
    )


def _normalize_kwargs(config: DeepConfig) -> dict[str, Any] | None:
    if not config.normalize:
        return None
    kwargs = dict(config.normalize) if isinstance(config.normalize, dict) else {}
    kwargs.setdefault("gamma", config.algo_kwargs.get("gamma", 0.99))
    return kwargs


def set_torch_threads(config: DeepConfig) -> None:
    """torch's intra-op threads for this run (fresh and resumed alike)."""
    import torch

    torch.set_num_threads(config.torch_threads)


def build_model(config: DeepConfig, venv, tensorboard_log: str | None = None):
    """The SB3 model of ``config`` on ``venv``; a setting SB3 refuses is a ConfigError."""
    set_torch_threads(config)
    cls = algo_class(config.algo)
    # A copy: stable-baselines3 adds to policy_kwargs, and the config is saved as it was given.
    kwargs = {k: _schedule(v) for k, v in copy.deepcopy(config.algo_kwargs).items()}
    kwargs["policy_kwargs"] = _policy_kwargs(kwargs.get("policy_kwargs"))
    if config.noise_type == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        n = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), config.noise_std * np.ones(n))
    try:
        return cls(
            config.policy,
            venv,
            seed=config.seed,
            tensorboard_log=tensorboard_log,
            verbose=0,
            device="cpu",
            **kwargs,
        )
    except (TypeError, ValueError, AssertionError, KeyError) as err:
        raise ConfigError(f"{config.algo.upper()} refused the settings: {err}") from err


# Errors that reading a damaged file raises; anything else is a bug and stays loud.
_UNREADABLE = (
    zipfile.BadZipFile,
    pickle.UnpicklingError,
    EOFError,
    ValueError,
    KeyError,
    UnicodeDecodeError,
    zlib.error,
)


def _reason(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def check_model_file(path: Path, what: str = "model") -> None:
    """Refuse a model zip that is truncated or corrupted (every member's CRC is checked)."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            names = set(archive.namelist())
    except FileNotFoundError:
        raise
    except _UNREADABLE as err:
        bad, names, reason = None, set(), _reason(err)
    else:
        reason = f"{bad} fails its CRC" if bad else None
        if reason is None and "data" not in names:
            reason = "it has no 'data' member"
    if reason is not None:
        raise ModelFileError(
            f"{path} is not a readable {what} (truncated or corrupted: {reason}); retrain, or "
            "use another run or checkpoint"
        )


def load_model(cls, path: Path, **kwargs: Any):
    """``cls.load(path)``, with one clear line if the file is truncated or not a model."""
    check_model_file(path, f"{cls.__name__} model")
    return cls.load(path, device="cpu", **kwargs)


def load_vecnormalize(path: Path, venv=None):
    """A saved ``VecNormalize`` (wrapping ``venv`` if given), with one clear line if damaged."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with Path(path).open("rb") as f:
            vecnorm = pickle.load(f)
    except (*_UNREADABLE, AttributeError, ImportError, TypeError) as err:
        raise ModelFileError(
            f"{path} is not readable normalisation statistics (truncated or corrupted: "
            f"{_reason(err)}); retrain, or delete it to use "
            "the model without normalisation"
        ) from err
    if not isinstance(vecnorm, VecNormalize):
        raise ModelFileError(
            f"{path} holds a {type(vecnorm).__name__}, not SB3's VecNormalize statistics"
        )
    if venv is not None:
        vecnorm.set_venv(venv)
    return vecnorm


# -- starting from another run's policy (init_from) ----------------------------------------------
def named_policy_file(
    source: str | Path, trusted: bool = False, *, setting: str = "init_from"
) -> Path:
    """The policy file a setting (``init_from``, a teacher) names: a run directory's best
    policy (else its final one), its code-free JSON (``best_policy.json``) or, trusted, SB3's
    zip; a shipped policy by name (``pretrained:cleaner``) or its path in the checkout
    (``models/pretrained/...``, from any directory: :func:`robolab.training.runs.policy_path`).
    A refusal is a ConfigError that starts ``SETTING=SOURCE:``."""
    try:
        path = runs.policy_path(source)
    except FileNotFoundError as err:
        raise ConfigError(f"{setting}={source!r}: {err}") from None
    if path.is_dir():
        for safe, pickled in ((BEST_POLICY, BEST_MODEL), (POLICY, MODEL)):
            if (path / f"{safe}.json").is_file():
                return path / f"{safe}.json"
            if (path / pickled).is_file():
                if not trusted:
                    raise pickle_refusal(path / pickled, path)
                return path / pickled
        raise ConfigError(
            f"{setting}={source!r}: {path} has no {BEST_POLICY}.json or {POLICY}.json (nor "
            f"{BEST_MODEL} or {MODEL})"
        )
    if not path.is_file():
        raise ConfigError(
            f"{setting}={source!r} is neither a run directory nor a policy file; give a run "
            "directory (e.g. models/pretrained/cleaner) or its best_policy.json"
        )
    if path.suffix != ".json" and not trusted:
        raise pickle_refusal(path, path.parent)
    return path


def _check_init_spaces(source: str | Path, theirs: dict[str, Any], model) -> None:
    for what in ("observation_space", "action_space"):
        if theirs.get(what) != getattr(model, what):
            raise ConfigError(
                f"init_from={str(source)!r}: its {what.replace('_', ' ')} {theirs.get(what)} is "
                f"not this env's {getattr(model, what)}; start from a model trained on the same "
                "spaces"
            )


def _misfit(source: str | Path, err: BaseException) -> ConfigError:
    return ConfigError(
        f"init_from={str(source)!r}: its policy network does not fit this config's "
        f"({_reason(err)[:300]}); use the same policy and policy_kwargs"
    )


def init_policy(model, source: str | Path, *, trust_pickles: bool = False) -> Path:
    """Load the policy parameters (not the optimiser's state, not any normalisation
    statistics) of the policy ``source`` names into ``model``, which must act in the same
    observation and action spaces with the same network; returns the file loaded.

    ``source`` is read in the code-free format (:mod:`robolab.training.deep.safe_policy`); SB3's model zip
    (a pickle) only with ``trust_pickles``."""
    path = named_policy_file(source, trust_pickles)
    if path.suffix == ".json":
        from safetensors.torch import load_model as load_weights

        from robolab.training.deep.safe_policy import read_info, space_from_json

        info = read_info(path)
        try:
            spaces = {k: space_from_json(info[k]) for k in ("observation_space", "action_space")}
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f"{path} is not a readable policy ({_reason(err)})") from err
        _check_init_spaces(source, spaces, model)
        try:
            load_weights(model.policy, path.parent / info["files"]["weights"], strict=True)
        except (RuntimeError, ValueError) as err:  # missing keys or mismatched shapes
            raise _misfit(source, err) from err
        return path
    from stable_baselines3.common.save_util import load_from_zip_file

    check_model_file(path, "model to start from")
    try:
        data, params, _ = load_from_zip_file(path, device="cpu")
    except _UNREADABLE as err:
        raise ModelFileError(f"{path} is not a readable model ({_reason(err)})") from err
    _check_init_spaces(source, data or {}, model)
    if "policy" not in params:
        raise ModelFileError(f"{path} holds no policy parameters")
    try:
        model.set_parameters({"policy": params["policy"]}, exact_match=False, device="cpu")
    except (RuntimeError, ValueError) as err:  # torch: missing keys or mismatched shapes
        raise _misfit(source, err) from err
    return path


# -- saving: SB3's files (for resuming) and the code-free policy (for everyone else) ------------
def _write_safe(
    folder: Path, name: str, model: Any, vecnorm: Any, deterministic: bool
) -> dict[str, str]:
    from robolab.training.deep.safe_policy import write_policy

    return write_policy(model, folder, name, vecnorm, deterministic=deterministic)


def save_best(run: Path, model: Any, deterministic: bool = True) -> None:
    """A new best evaluation's model (``best_model.zip``) and the VecNormalize statistics
    it was evaluated with, each atomically, then its code-free policy (``best_policy.*``)."""
    vecnorm = model.get_vec_normalize_env()
    # Statistics first: the model is what makes the new best count (the JSON, for readers of
    # the code-free policy).
    if vecnorm is not None:
        with atomic_path(run / BEST_VECNORMALIZE) as tmp:
            vecnorm.save(str(tmp))
    with atomic_path(run / BEST_MODEL) as tmp:
        model.save(tmp)
    _write_safe(run, BEST_POLICY, model, vecnorm, deterministic)


def save_checkpoint(run: Path, model, venv, keep: int, deterministic: bool = True) -> Path:
    """Model (+ replay buffer, + normalisation) and the code-free policy under checkpoints/,
    then a manifest with hashes."""
    from stable_baselines3.common.vec_env import VecNormalize

    folder = run / runs.CHECKPOINTS
    folder.mkdir(exist_ok=True)
    step = int(model.num_timesteps)
    name = f"{step:010d}"
    files = {"model": f"{name}_model.zip"}
    with atomic_path(folder / files["model"]) as tmp:
        model.save(tmp)
    if getattr(model, "replay_buffer", None) is not None:
        files["replay_buffer"] = f"{name}_replay.pkl"
        with atomic_path(folder / files["replay_buffer"]) as tmp:
            model.save_replay_buffer(tmp)
    vecnorm = venv if isinstance(venv, VecNormalize) else None
    if vecnorm is not None:
        files["vecnormalize"] = f"{name}_vecnormalize.pkl"
        with atomic_path(folder / files["vecnormalize"]) as tmp:
            venv.save(str(tmp))
    files |= _write_safe(folder, f"{name}_{POLICY}", model, vecnorm, deterministic)
    path = runs.write_manifest(folder, name, files, timesteps=step)
    runs.prune_checkpoints(folder.parent, keep)
    return path


def export_run(run: str | Path, which: str = "all") -> list[Path]:
    """Write the code-free policy of a run's SB3 files (``which``: ``best``, ``final`` or
    ``all``, every intact checkpoint too): this loads the pickles, so only for a run one
    trusts. Each file is written atomically; returns the JSON files written."""
    if which not in ("best", "final", "all"):
        raise ValueError(f"which must be 'best', 'final' or 'all', got {which!r}")
    run = Path(run)
    config = runs.load_config(run)
    if config["algo"] not in DEEP_ALGOS:
        raise ConfigError(
            f"{run} is a {config['algo']} run: its tables (.npz without pickles) are already "
            "code-free; export converts deep runs"
        )
    cls = algo_class(config["algo"])
    deterministic = bool(config.get("deterministic", True))
    pairs = []  # (folder, name, model file, statistics file or None)
    if which in ("best", "all") and (run / BEST_MODEL).is_file():
        norm = run / BEST_VECNORMALIZE
        norm = norm if norm.is_file() else run / VECNORMALIZE  # runs whose best had none of its own
        pairs.append((run, BEST_POLICY, run / BEST_MODEL, norm))
    if which in ("final", "all") and (run / MODEL).is_file():
        pairs.append((run, POLICY, run / MODEL, run / VECNORMALIZE))
    checkpoints = []
    if which == "all":
        folder = run / runs.CHECKPOINTS
        for manifest_path, manifest, problem in runs.intact_checkpoints(run):
            if problem is None and "model" in manifest["files"]:
                files = manifest["files"]
                norm_file = folder / files["vecnormalize"] if "vecnormalize" in files else None
                name = f"{manifest_path.stem}_{POLICY}"
                pairs.append((folder, name, folder / files["model"], norm_file))
                checkpoints.append((manifest_path, manifest, name))
    if not pairs:
        raise FileNotFoundError(
            f"{run} has no {BEST_MODEL}, {MODEL} or intact checkpoint to export"
            + ("" if which == "all" else f" for --which {which}")
        )
    written = []
    with runs.lock(run):  # not while a training writes the run
        for folder, name, model_path, norm_path in pairs:
            model = load_model(cls, model_path)
            vecnorm = load_vecnormalize(norm_path) if norm_path and norm_path.is_file() else None
            _write_safe(folder, name, model, vecnorm, deterministic)
            written.append(folder / f"{name}.json")
        for manifest_path, manifest, name in checkpoints:  # the manifest lists the new files
            files = {k: v for k, v in manifest["files"].items() if not k.startswith("policy")}
            files |= {"policy": f"{name}.json", "policy_weights": f"{name}.safetensors"}
            if (manifest_path.parent / f"{name}_normalize.npz").is_file():
                files["policy_normalize"] = f"{name}_normalize.npz"
            info = {k: v for k, v in manifest.items() if k not in ("files", "sha256")}
            runs.write_manifest(manifest_path.parent, manifest_path.stem, files, **info)
    return written


# -- training --------------------------------------------------------------------------------------
METRIC_COLUMNS, EVAL_COLUMNS = runs.METRIC_COLUMNS, runs.EVAL_COLUMNS


def _callbacks(
    config: DeepConfig,
    run: Path,
    eval_env,
    stop: runs.StopSignals,
    start_timesteps: int,
    progress: bool,
    wall_offset: float,
):
    """SB3 callbacks of a run: episode metrics, checkpoints and stop (``RunCallback``), and
    SB3's ``EvalCallback`` for the periodic evaluation, ``eval.csv`` and the best model."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback

    team = is_team_env(config.env)

    class RunCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.metrics = runs.CsvLog(run / runs.METRICS, METRIC_COLUMNS)
            self.episode = len(runs.read_csv(run / runs.METRICS))
            self.recent: list[float] = []
            self.postfix: dict[str, str] = {}  # an evaluation's figures (team runs)
            self.shown_postfix: dict[str, str] | None = None  # the figures on the bar
            self.start = time.perf_counter() - wall_offset
            freq = config.checkpoint_freq
            self.next_ckpt = (start_timesteps // freq + 1) * freq if freq else None
            self.bar = runs.progress_bar(
                config.n_timesteps,
                f"{config.algo} {config.env}",
                "step",
                progress,
                initial=start_timesteps,
                smoothing=0.1,
            )

        def wall(self) -> float:
            return round(time.perf_counter() - self.start, 3)

        def _ended(self) -> list[tuple[float, int]]:
            """(return, length) of the episodes that ended at this step. A team's robots are
            consecutive slots of the VecEnv and end their episode together (SuperSuit's
            rule): their slots make one team episode, its return the sum of theirs (the
            team's return, as its evaluations score it)."""
            ended = [
                (i, info["episode"])
                for i, info in enumerate(self.locals["infos"])
                if "episode" in info
            ]
            if not team:
                return [(float(e["r"]), int(e["l"])) for _, e in ended]
            robots = self.training_env.num_envs // config.n_envs
            copies: dict[int, list[Any]] = {}
            for i, e in ended:
                copies.setdefault(i // robots, []).append(e)
            return [
                (float(sum(e["r"] for e in es)), int(max(e["l"] for e in es)))
                for es in copies.values()
            ]

        def _on_step(self) -> bool:
            ended = self._ended()
            wall = self.wall() if ended else 0.0
            for r, length in ended:
                self.episode += 1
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
            if progress:  # a disabled bar still formats its figures: skip them
                self.bar.update(self.num_timesteps - self.bar.n)
                # The figures change when an episode ends or an evaluation sets new ones.
                if self.recent and (ended or self.postfix is not self.shown_postfix):
                    self.shown_postfix = self.postfix
                    self.bar.set_postfix(
                        mean_return=f"{np.mean(self.recent):.1f}", **self.postfix, refresh=False
                    )
            if self.next_ckpt is not None and self.num_timesteps >= self.next_ckpt:
                save_checkpoint(
                    run,
                    self.model,
                    self.training_env,
                    config.keep_checkpoints,
                    config.deterministic,
                )
                self.next_ckpt += config.checkpoint_freq
            return stop.requested is None

        def _on_training_end(self) -> None:
            self.bar.close()

        def close(self) -> None:
            self.bar.close()
            self.metrics.close()

    class SaveBest(BaseCallback):
        """On a new best evaluation: the model (and the statistics it was evaluated with)."""

        def _on_step(self) -> bool:
            save_best(run, self.model, config.deterministic)
            return True

    class WriteEval(BaseCallback):
        """After every evaluation: a row of eval.csv; stop once the target return is reached."""

        def __init__(self, run_callback: RunCallback) -> None:
            super().__init__()
            self.run_callback = run_callback
            self.evals = runs.CsvLog(run / runs.EVAL, EVAL_COLUMNS)
            self.reached_target_at: int | None = None

        def _on_step(self) -> bool:
            parent = self.parent
            # The eval envs' Monitors hold the returns evaluate_policy just reported: env i
            # played (n + i) // n_envs of the n episodes (SB3's split).
            per_env = parent.eval_env.env_method("get_episode_rewards")
            n, k = parent.n_eval_episodes, len(per_env)
            returns = [r for i, rs in enumerate(per_env) for r in rs[len(rs) - (n + i) // k :]]
            mean = parent.last_mean_reward
            self.evals.write(
                {
                    "episode": self.run_callback.episode,
                    "timesteps": self.num_timesteps,
                    "mean_return": mean,
                    "std_return": float(np.std(returns)),
                    "success_rate": "",
                    "mean_coverage": "",
                    "wall_time": self.run_callback.wall(),
                }
            )
            if config.target_return is not None and mean >= config.target_return:
                self.reached_target_at = self.num_timesteps
                return False
            return True

        def close(self) -> None:
            self.evals.close()

    run_callback = RunCallback()
    if not config.eval_freq:
        return run_callback, run_callback, None
    if is_team_env(config.env):
        team_eval = _team_evaluation(config, run, eval_env, run_callback, start_timesteps)
        return CallbackList([run_callback, team_eval]), run_callback, team_eval
    write_eval = WriteEval(run_callback)
    # EvalCallback counts calls, each of n_envs timesteps; evaluations stay at multiples of
    # eval_freq timesteps across a resume because n_calls starts where the run stopped.
    every = max(config.eval_freq // config.n_envs, 1)

    class Evaluation(EvalCallback):
        """SB3's EvalCallback; with ``eval_same_episodes`` the eval envs are reseeded
        before every evaluation, so that each plays the same episodes."""

        def _on_step(self) -> bool:
            if (
                config.eval_same_episodes
                and self.eval_freq > 0
                and self.n_calls % self.eval_freq == 0
            ):
                self.eval_env.seed(config.seed + EVAL_SEED_OFFSET)
            return super()._on_step()

    evaluation = Evaluation(
        eval_env,
        callback_on_new_best=SaveBest(),
        callback_after_eval=write_eval,
        n_eval_episodes=config.eval_episodes,
        eval_freq=every,
        deterministic=config.deterministic,
        verbose=0,
        warn=False,
    )
    evaluation.n_calls = start_timesteps // config.n_envs
    evaluation.best_mean_reward = max(
        (r["mean_return"] for r in runs.read_csv(run / runs.EVAL)), default=-np.inf
    )
    return CallbackList([run_callback, evaluation]), run_callback, write_eval


@dataclass
class DeepResult:
    run: Path
    timesteps: int
    seconds: float
    interrupted: bool
    reached_target_at: int | None
    resumed_from: int | None


def _eval_env(config: DeepConfig, norm: dict[str, Any] | None):
    from stable_baselines3.common.vec_env import VecNormalize

    n_envs = config.eval_episodes if config.eval_same_episodes else 1
    env = make_vec(config, n_envs=n_envs, seed_offset=EVAL_SEED_OFFSET)
    if norm is not None:
        env = VecNormalize(env, **{**norm, "training": False, "norm_reward": False})
    return env


def _learn(
    config: DeepConfig,
    run: Path,
    model,
    venv,
    start_timesteps: int,
    progress: bool,
    resumed_from: int | None,
) -> DeepResult:
    from stable_baselines3.common.vec_env import VecNormalize

    if is_team_env(config.env):
        eval_env = _team_eval_env(config) if config.eval_freq else None
    else:
        eval_env = _eval_env(config, _normalize_kwargs(config))
    rows = runs.read_csv(run / runs.METRICS)
    wall_offset = rows[-1]["wall_time"] if rows else 0.0
    start = time.perf_counter()
    with runs.StopSignals() as stop:
        callback, run_callback, write_eval = _callbacks(
            config, run, eval_env, stop, start_timesteps, progress, wall_offset
        )
        interrupted = False
        try:
            remaining = config.n_timesteps - start_timesteps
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
            run_callback.close()
            if write_eval is not None:
                write_eval.close()
        interrupted = interrupted or stop.requested is not None
        save_checkpoint(run, model, venv, config.keep_checkpoints, config.deterministic)
        if not interrupted:
            with atomic_path(run / MODEL) as tmp:
                model.save(tmp)
            vecnorm = venv if isinstance(venv, VecNormalize) else None
            if vecnorm is not None:
                with atomic_path(run / VECNORMALIZE) as tmp:
                    venv.save(str(tmp))
            _write_safe(run, POLICY, model, vecnorm, config.deterministic)
        runs.plot_learning_curve(
            run, f"{config.algo} on {config.env} (seed {config.seed})", x="timesteps"
        )
    venv.close()
    if eval_env is not None:
        eval_env.close()
    return DeepResult(
        run,
        int(model.num_timesteps),
        time.perf_counter() - start,
        interrupted,
        None if write_eval is None else write_eval.reached_target_at,
        resumed_from,
    )


def check_env_fits(config: DeepConfig) -> None:
    """The checks that need the env: the algorithm fits its action space, normalize its
    observations (a ConfigError saying what to change). A sweep runs it before any trial."""
    if is_team_env(config.env):
        from robolab.training.team_runs import make_team_env

        team = make_team_env(config.to_dict())
        try:
            check_pair(config.algo, team.action_space(team.possible_agents[0]), config.env)
        finally:
            team.close()
        return
    probe = gym.make(config.env, **(config.env_kwargs or {}))
    wrap = resolve_wrapper(config.env_wrapper)
    probe = probe if wrap is None else wrap(probe)
    try:
        check_pair(config.algo, probe.action_space, config.env)
        if config.normalize and not isinstance(
            probe.observation_space, (gym.spaces.Box, gym.spaces.Dict)
        ):
            raise ConfigError(
                f"normalize needs a Box observation space and {config.env} has "
                f"{probe.observation_space}; set normalize=false"
            )
    finally:
        probe.close()


def train_deep(
    config: DeepConfig,
    runs_root: str | Path = "runs",
    progress: bool = True,
    *,
    run_dir: str | Path | None = None,
    trust_pickles: bool = False,
) -> DeepResult:
    """Train a new run of ``config`` (from :func:`resolve_deep`) in a new directory under
    ``runs_root``, or in ``run_dir`` itself when given (new or empty).

    Every setting is checked, and the model built, before the run directory is created: a
    refused config leaves nothing behind. ``init_from`` is read in the code-free format;
    ``trust_pickles`` also lets it name SB3's pickled model zip (:func:`init_policy`).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    config.validate()
    check_env_fits(config)
    venv = make_vec(config, training=True)
    try:
        norm = _normalize_kwargs(config)
        if norm is not None:
            venv = VecNormalize(venv, **norm)
        model = build_model(config, venv)
        if config.init_from is not None:
            init_policy(model, config.init_from, trust_pickles=trust_pickles)
    except BaseException:
        venv.close()
        raise
    try:
        if run_dir is None:
            run = runs.new_run_dir(runs_root, config.env, config.algo, config.seed)
        else:
            run = runs.claim_run_dir(run_dir)
    except BaseException:
        venv.close()
        raise
    with runs.lock(run):
        model.tensorboard_log = str(run)  # SB3 makes its logger when learn() starts
        runs.save_config(run, config.to_dict())
        return _learn(config, run, model, venv, 0, progress, None)


def resume_deep(run: str | Path, progress: bool = True) -> DeepResult:
    """Continue a run from its newest intact checkpoint: SB3's model zip, replay buffer and
    VecNormalize, which are pickles, so this runs the run's code (resume your own runs)."""
    run = Path(run)
    raw = runs.load_config(run)
    algo = raw.get("algo") if isinstance(raw, dict) else None
    if algo not in DEEP_ALGOS:
        raise ConfigError(
            f"{run} is a {algo!r} run; --resume continues deep runs ({', '.join(DEEP_ALGOS)})"
        )
    config = DeepConfig.from_dict(raw, where=str(run / runs.CONFIG))
    with runs.lock(run):
        return _resume(config, run, progress)


def _resume(config: DeepConfig, run: Path, progress: bool) -> DeepResult:
    cls = algo_class(config.algo)
    set_torch_threads(config)
    folder = run / runs.CHECKPOINTS
    tried = []
    for _, manifest, problem in runs.intact_checkpoints(run):
        if problem is not None:
            tried.append(problem)
            print(
                f"resume: skipping checkpoint at {manifest.get('timesteps', '?')} timesteps: "
                f"{problem}",
                file=sys.stderr,
            )
            continue
        files = manifest["files"]
        venv = make_vec(config, training=True)
        try:
            if "vecnormalize" in files:
                venv = load_vecnormalize(folder / files["vecnormalize"], venv)
                venv.training = True
            model = load_model(cls, folder / files["model"], env=venv, tensorboard_log=str(run))
        except (ValueError, AssertionError) as err:  # SB3 asserts on mismatched spaces
            venv.close()
            if isinstance(err, ModelFileError):
                raise
            raise ConfigError(
                f"{run}: its checkpoint no longer fits the env ({err}); the env or the config "
                "changed since the run was made"
            ) from err
        if "replay_buffer" in files:
            model.load_replay_buffer(folder / files["replay_buffer"])
        step = int(manifest["timesteps"])
        # Episodes logged after this checkpoint will be played again: drop them.
        for name in (runs.METRICS, runs.EVAL):
            runs.truncate_csv_after(run / name, "timesteps", step)
        print(f"resume: continuing {run} from {step} timesteps", file=sys.stderr)
        return _learn(config, run, model, venv, step, progress, step)
    reasons = "; ".join(tried) or "it has no checkpoints"
    raise ConfigError(f"{run} cannot be resumed: {reasons}")
