"""The tabular learners' settings: one typed dataclass, filled from YAML and key=value overrides.

Precedence: the dataclass defaults, then ``training/configs/tabular.yaml`` for the env (and
its ``algos:`` entry for the algorithm), then its ``tasks:`` entry for the ``env_kwargs.task``
the later layers settle on, then a ``--config`` file, then ``key=value`` overrides. Everything is checked before anything trains; the resolved config is saved with
the run.
"""

from __future__ import annotations

import ast
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from robolab.checks import (
    MAX_EPISODE_STEPS,
    check_count,
    check_kwargs,
    check_names,
    check_number,
    check_seed,
    did_you_mean,
)
from robolab.fileio import input_file_problem
from robolab.team import check_env_kwargs, team_env_id
from robolab.training.runs import read_yaml, yaml_reason
from robolab.training.wrappers import import_named, resolve_wrapper

__all__ = [
    "parse_policy_kwargs",
    "CONFIG_DIR",
    "FIELDS",
    "TABULAR_ALGOS",
    "ConfigError",
    "TabularConfig",
    "from_run_config",
    "load_yaml",
    "parse_overrides",
    "resolve",
]

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
TABULAR_ALGOS = ("q-learning", "sarsa", "expected-sarsa", "n-step-sarsa", "mc", "mc-off-policy")


class ConfigError(ValueError):
    """A setting that does not exist, or has the wrong type or range."""


@dataclass
class TabularConfig:
    env: str  # Gymnasium id
    algo: str  # one of TABULAR_ALGOS
    episodes: int = 1000  # training episodes
    seed: int = 0  # seeds the agent, the env's resets and the action space
    gamma: float = 0.99  # discount factor, in [0, 1]
    alpha: float = 0.1  # step size, in (0, 1] (with step_size: constant)
    step_size: str = "constant"  # "constant" or "inverse-count" (1 / N(s, a))
    exploration: str = "epsilon-greedy"  # greedy | epsilon-greedy | softmax | ucb
    epsilon: float = 1.0  # epsilon at the first episode, in [0, 1]
    epsilon_end: float = 0.01  # epsilon it decays to, in [0, 1]
    epsilon_schedule: str = "exponential"  # constant | linear | exponential
    epsilon_decay: float = 0.99  # exponential: factor per episode, in (0, 1]
    epsilon_episodes: int = 500  # linear: episodes from epsilon to epsilon_end
    temperature: float = 1.0  # softmax temperature, > 0
    ucb_c: float = 2.0  # UCB exploration weight, >= 0
    n: int = 4  # n of n-step SARSA, >= 1
    q_init: float = 0.0  # initial Q (optimism explores)
    planning: str = "none"  # "dyna": plan on a learned GridRoom map (training/tabular/dyna.py)
    bins: dict[str, Any] | None = None  # {low, high, bins} or {edges} for Box observations
    action_levels: int = 2  # levels per action dimension for Box actions, >= 2
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make
    # wrappers around the env: "module:Class", {name: kwargs} or a list (training/wrappers.py)
    env_wrapper: Any = None
    max_episode_steps: int | None = None  # overrides the registered time limit
    eval_every: int = 50  # greedy evaluation every this many episodes (0: never)
    eval_episodes: int = 20  # episodes per greedy evaluation, >= 1 (the best is kept)
    target_return: float | None = None  # stop early once a greedy evaluation reaches it
    checkpoint_every: int = 100  # episodes between checkpoints (0: only at the end)
    keep_checkpoints: int = 2  # newest checkpoints kept, >= 1

    def validate(self) -> None:
        """Every setting's type and range, as a :class:`ConfigError` naming the first bad one."""
        # Here, not at the top: the tabular package (every agent) is no import of a deep run.
        from robolab.training.tabular.exploration import EXPLORERS, SCHEDULES, STEP_SIZES

        def check(name: str, ok: bool, expected: str) -> None:
            if not ok:
                raise ConfigError(f"{name} must be {expected}, got {getattr(self, name)!r}")

        def number(name: str, *args: Any, **kwargs: Any) -> None:
            try:
                check_number(name, getattr(self, name), *args, **kwargs)
            except ValueError as err:
                raise ConfigError(str(err)) from None

        check("algo", self.algo in TABULAR_ALGOS, f"one of {', '.join(TABULAR_ALGOS)}")
        for name in ("episodes", "n", "eval_episodes", "epsilon_episodes", "keep_checkpoints"):
            number(name, 1, integer=True)
        number("action_levels", 2, integer=True)
        # gymnasium seeds with a non-negative integer, NumPy's legacy seeding below 2**32
        try:
            check_seed(self.seed)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        number("eval_every", 0, integer=True)
        number("checkpoint_every", 0, integer=True)
        for name in ("gamma", "epsilon", "epsilon_end"):
            number(name, 0.0, 1.0)
        for name in ("alpha", "epsilon_decay"):
            number(name, 0.0, 1.0, low_open=True)
        number("temperature", 0.0, low_open=True)
        number("ucb_c", 0.0)
        number("q_init")
        check("step_size", self.step_size in STEP_SIZES, f"one of {', '.join(STEP_SIZES)}")
        check("exploration", self.exploration in EXPLORERS, f"one of {', '.join(EXPLORERS)}")
        check(
            "epsilon_schedule", self.epsilon_schedule in SCHEDULES, f"one of {', '.join(SCHEDULES)}"
        )
        check("env_kwargs", isinstance(self.env_kwargs, dict), "a mapping")
        try:
            resolve_wrapper(self.env_wrapper)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        if self.max_episode_steps is not None:
            number("max_episode_steps", 1, integer=True)
        if self.target_return is not None:
            number("target_return")
        if self.bins is not None:
            check_bins(self.bins)
            if team_env_id(self.env) is not None:
                raise ConfigError(f"bins: {self.env} observes tiles and needs no bins; drop bins")
        try:
            check_env_kwargs(self.env, self.env_kwargs)
        except ValueError as err:
            raise ConfigError(str(err)) from None

        _check_upper(self)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


FIELDS = {f.name: f for f in dataclasses.fields(TabularConfig)}
# The two forms of ``bins`` (robolab.training.tabular.discretize.tabular_env): uniform bins, or inner edges.
BINS_UNIFORM, BINS_EDGES = ("low", "high", "bins"), ("edges",)


def check_bins(bins: Any) -> None:
    """``bins`` as :func:`robolab.training.tabular.discretize.tabular_env` takes it: ``{low, high, bins}`` (one
    entry per observation dimension) or ``{edges}`` (a strictly increasing list of inner
    edges per dimension); anything else is a ConfigError that names the key."""
    if not isinstance(bins, dict):
        raise ConfigError(
            f"bins must be a mapping with low, high and bins (or edges), got {bins!r}"
        )
    for key in bins:
        if key not in BINS_UNIFORM + BINS_EDGES:
            raise ConfigError(
                f"bins has no key {key!r}{did_you_mean(key, BINS_UNIFORM + BINS_EDGES)}; it "
                "takes low, high and bins (uniform bins), or edges"
            )
    if "edges" in bins:
        if set(bins) != {"edges"}:
            raise ConfigError(
                "bins takes edges, or low, high and bins, not both: drop "
                f"{', '.join(k for k in BINS_UNIFORM if k in bins)} or edges"
            )
        edges = bins["edges"]
        if not isinstance(edges, list) or not edges or not all(isinstance(e, list) for e in edges):
            raise ConfigError(
                f"bins.edges must be a list of edge lists, one per dimension, got {edges!r}"
            )
        for i, row in enumerate(edges):
            for value in row:
                _config_number(f"bins.edges[{i}]", value)
            if any(b <= a for a, b in zip(row, row[1:], strict=False)):
                raise ConfigError(f"bins.edges[{i}] must be strictly increasing, got {row!r}")
        return
    missing = [k for k in BINS_UNIFORM if k not in bins]
    if missing:
        raise ConfigError(
            f"bins needs low, high and bins (or edges alone); missing {', '.join(missing)}"
        )
    counts, low, high = bins["bins"], bins["low"], bins["high"]
    if not isinstance(counts, list) or not counts:
        raise ConfigError(
            f"bins.bins must be a list of integers >= 1 per dimension, got {counts!r}"
        )
    for name, values in (("low", low), ("high", high)):
        if not isinstance(values, list) or len(values) != len(counts):
            raise ConfigError(
                f"bins.{name} must be a list of {len(counts)} numbers (one per entry of "
                f"bins.bins), got {values!r}"
            )
    for i, (k, lo, hi) in enumerate(zip(counts, low, high, strict=True)):
        _config_number(f"bins.bins[{i}]", k, 1, integer=True)
        lo, hi = _config_number(f"bins.low[{i}]", lo), _config_number(f"bins.high[{i}]", hi)
        if k > 1 and not hi > lo:
            raise ConfigError(f"bins.high[{i}] must exceed bins.low[{i}], got {lo} and {hi}")


def _config_number(name: str, value: Any, *args: Any, **kwargs: Any) -> float | int:
    try:
        return check_number(name, value, *args, **kwargs)
    except ValueError as err:
        raise ConfigError(str(err)) from None


# Upper bounds on the counts a config sets, each checked before anything is built: past them
# a run is a typo (episodes=10**12 would write a metrics.csv row per episode for ever).
MAX_EPISODES = 10_000_000  # tabular episodes (metrics.csv: about 1 GB at the bound)
MAX_TIMESTEPS = 10_000_000_000  # deep training env steps
MAX_EVAL_EPISODES = 100_000  # episodes of one evaluation
MAX_ENVS = 256  # parallel training envs (one process each with subproc)
MAX_CHECKPOINTS = 1_000  # checkpoints kept
MAX_THREADS = 1_024  # torch threads
MAX_N_STEP = 100_000  # n of n-step SARSA
MAX_ACTION_LEVELS = 1_001  # levels of a discretised continuous action
MAX_BINS = 100_000_000  # states of a discretised observation (the table's rows)
_UPPER = {  # setting: (bound, what it counts)
    "episodes": (MAX_EPISODES, "training episodes"),
    "epsilon_episodes": (MAX_EPISODES, "episodes of the epsilon schedule"),
    "eval_every": (MAX_EPISODES, "episodes between evaluations"),
    "checkpoint_every": (MAX_EPISODES, "episodes between checkpoints"),
    "eval_episodes": (MAX_EVAL_EPISODES, "episodes per evaluation"),
    "keep_checkpoints": (MAX_CHECKPOINTS, "checkpoints kept"),
    "n": (MAX_N_STEP, "steps of the n-step return"),
    "action_levels": (MAX_ACTION_LEVELS, "levels of the discretised action"),
    "max_episode_steps": (MAX_EPISODE_STEPS, "env steps per episode"),
    "n_envs": (MAX_ENVS, "parallel training envs"),
    "n_timesteps": (MAX_TIMESTEPS, "training env steps"),
    "eval_freq": (MAX_TIMESTEPS, "timesteps between evaluations"),
    "checkpoint_freq": (MAX_TIMESTEPS, "timesteps between checkpoints"),
    "torch_threads": (MAX_THREADS, "torch threads"),
}


def _check_upper(config: Any) -> None:
    """The upper bounds of :data:`_UPPER` on the settings ``config`` has (after the lower
    bounds were checked), and the size of a discretised state table."""
    for name, (high, what) in _UPPER.items():
        value = getattr(config, name, None)
        if value is not None and not isinstance(value, bool):
            try:
                check_count(name, value, high, -(2**63), what=what)
            except ValueError as err:
                raise ConfigError(str(err)) from None
    bins = getattr(config, "bins", None)
    if isinstance(bins, dict) and isinstance(bins.get("bins"), list):
        states = 1
        for count in bins["bins"]:
            states *= count if isinstance(count, int) else 1
        if states > MAX_BINS:
            raise ConfigError(
                f"bins.bins {bins['bins']} make {states} states, and a table has at most "
                f"{MAX_BINS} rows; use fewer bins per dimension"
            )


def _check_keys(settings: dict[str, Any], where: str) -> None:
    for key in settings:
        if key not in FIELDS and key != "algos":
            raise ConfigError(
                f"{where}: there is no setting {key!r}{did_you_mean(key, FIELDS)}; the settings "
                f"are {', '.join(FIELDS)}"
            )


def _per_algo(layer: dict[str, Any], where: str) -> dict[str, dict[str, Any]]:
    """A layer's ``algos:`` entries, every one checked (not only the algorithm being trained,
    so that a misspelt name or setting is not silently left out)."""
    algos = layer.get("algos") or {}
    if not isinstance(algos, dict):
        raise ConfigError(f"{where}: algos must map algorithm names to settings, got {algos!r}")
    for name, settings in algos.items():
        if name not in TABULAR_ALGOS:
            raise ConfigError(
                f"{where}: algos has no algorithm {name!r}{did_you_mean(name, TABULAR_ALGOS)}; "
                f"the tabular algorithms are {', '.join(TABULAR_ALGOS)}"
            )
        if not isinstance(settings, dict):
            raise ConfigError(
                f"{where}: algos.{name} must be a mapping of settings, got {settings!r}"
            )
        _check_keys(settings, f"{where} (algos.{name})")
        if "algos" in settings:
            raise ConfigError(f"{where}: algos.{name} cannot hold algos of its own")
    return algos


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """``["alpha=0.5", "env_kwargs.layout=seed-room-b"]`` -> nested dict, values parsed as YAML."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {pair!r} is not key=value")
        try:
            value = yaml.safe_load(text) if text else None
        except yaml.YAMLError as err:
            raise ConfigError(
                f"override {pair!r}: {text!r} is not a YAML value ({yaml_reason(err)}); "
                "quote strings and close brackets, e.g. bins.bins=[3,6,3,12]"
            ) from None
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def load_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML file of settings as a mapping (an empty file is an empty mapping)."""
    path = Path(path)
    if problem := input_file_problem(path, "config file"):
        raise ConfigError(problem)
    try:
        loaded = read_yaml(path) or {}
    except ValueError as err:  # names the file, the line and what is wrong
        raise ConfigError(str(err)) from None
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path}: a config file holds a mapping of settings")
    return loaded


def from_run_config(config: dict[str, Any], where: str) -> TabularConfig:
    """The :class:`TabularConfig` of a run's saved ``config.yaml`` (checked)."""
    settings = {k: v for k, v in config.items() if k not in ("n_states", "n_actions")}
    _check_keys(settings, where)
    settings.pop("algos", None)
    try:
        result = TabularConfig(**settings)
    except TypeError as err:
        raise ConfigError(f"{where}: {err}") from None
    result.validate()
    return result


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            if key == "bins" and ("edges" in value) != ("edges" in merged[key]):
                merged[key] = value  # the other form of bins replaces, it does not merge
            else:
                merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _task_of(layers: list[tuple[str, dict[str, Any]]]) -> Any:
    """``env_kwargs.task`` as the layers leave it (the last one that sets it wins)."""
    task = None
    for _, layer in layers:
        kwargs = layer.get("env_kwargs")
        if isinstance(kwargs, dict) and "task" in kwargs:
            task = kwargs["task"]
    return task if isinstance(task, str) else None


def resolve(
    env: str,
    algo: str,
    *,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    **explicit: Any,
) -> TabularConfig:
    """The full settings for ``env`` and ``algo``, checked."""
    if algo not in TABULAR_ALGOS:
        raise ConfigError(
            f"unknown algorithm {algo!r}; tabular algorithms are {', '.join(TABULAR_ALGOS)}"
        )
    defaults = yaml.safe_load((CONFIG_DIR / "tabular.yaml").read_text()) or {}
    settings: dict[str, Any] = {}
    layers: list[tuple[str, dict[str, Any]]] = []
    tasks: dict[str, Any] = {}
    if env in defaults:
        base = dict(defaults[env])
        tasks = base.pop("tasks", None) or {}
        layers.append(("training/configs/tabular.yaml", base))
    if config_file is not None:
        layers.append((str(config_file), load_yaml(config_file)))
    if overrides:
        layers.append(("key=value overrides", overrides))
    layers.append(("command line", {k: v for k, v in explicit.items() if v is not None}))
    task = _task_of(layers)
    if task in tasks:  # per-task defaults sit just above the env's own
        layers.insert(1, (f"training/configs/tabular.yaml (tasks.{task})", tasks[task]))
    for where, layer in layers:
        _check_keys(layer, where)
        per_algo = _per_algo(layer, where).get(algo) or {}
        settings = _merge(settings, {k: v for k, v in layer.items() if k != "algos"})
        settings = _merge(settings, per_algo)
    settings["env"], settings["algo"] = env, algo
    config = TabularConfig(**settings)
    config.validate()
    return config


# -- deep (stable-baselines3) runs -----------------------------------------------------------------
DEEP_DIR = CONFIG_DIR / "deep"
DEEP_ALGOS = ("ppo", "a2c", "dqn", "sac", "td3")
# SB3 constructor arguments a config may not set: robolab supplies them.
_NOT_SETTABLE = frozenset(
    {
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
)
_VEC_NORMALIZE_KEYS = frozenset(
    {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs_keys"}
)


@dataclass
class DeepConfig:
    """A deep run's settings: the run's own, then ``algo_kwargs`` for the SB3 class."""

    env: str  # Gymnasium id
    algo: str  # one of DEEP_ALGOS
    seed: int = 0  # seeds SB3 (Python, NumPy, torch), the envs' resets and action spaces, >= 0
    n_envs: int = 1  # parallel training envs, >= 1
    n_timesteps: int = 100_000  # training budget in env steps (summed over the envs), >= 1
    policy: str = "MlpPolicy"  # SB3 policy name (MultiInputPolicy for Dict observations)
    normalize: bool | dict[str, Any] = False  # VecNormalize (True, or a mapping of its kwargs)
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make
    # Laid over env_kwargs for the training envs only; evaluations (the run's own and
    # ``robolab evaluate``/``render``) use env_kwargs. For a cheaper twin of the env to train
    # on, e.g. the tile cleaner's dynamics=kinematic, while the best model is chosen in MuJoCo.
    train_env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None  # overrides the registered time limit
    vec_env: str = "dummy"  # "dummy" (one process) or "subproc" (one process per env)
    eval_freq: int = 5000  # deterministic evaluation every this many timesteps (0: never)
    eval_episodes: int = 10  # episodes per evaluation, >= 1
    # Evaluations (the run's own, evaluate, render) act by the policy's most likely action
    # (true), or sample it (false) from the seeded policy: a stochastic policy can leave a
    # state its mode would repeat for ever (the tile cleaner's argmax bumping a wall).
    deterministic: bool = True
    # Every evaluation plays the same eval_episodes episodes (one eval env per episode, each
    # reseeded before it): evaluations then compare the policies, not the rooms drawn. Without
    # it an env that draws a new room per reset (layout: random) is scored on new rooms each
    # time, and the best model is partly the luckiest draw.
    eval_same_episodes: bool = False
    checkpoint_freq: int = 10_000  # checkpoint every this many timesteps (0: only at the end)
    keep_checkpoints: int = 3  # newest checkpoints kept, >= 1
    target_return: float | None = None  # stop once an evaluation's mean return reaches it
    noise_type: str | None = None  # off-policy action noise: null or "normal"
    noise_std: float = 0.1  # standard deviation of "normal" action noise, >= 0
    # Threads for torch. On the 2-core machines here one thread ran SAC 30x faster than two
    # (6 s against 185 s for 1,000 steps of a 128x128 network): small networks gain nothing
    # from more threads and lose much to their contention.
    torch_threads: int = 1
    env_wrapper: Any = None  # wrappers around each env, as RL Zoo's (see training/wrappers.py)
    # Start from another run's policy parameters (a run directory or model zip; a path under
    # models/ as in the repository, e.g. models/pretrained/cleaner): see robolab.training.deep.run.init_policy.
    init_from: str | None = None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)  # the SB3 class's own arguments

    def validate(self) -> None:
        """Refuse a setting of the wrong type or out of range, naming it (ConfigError)."""
        try:
            self._validate()
        except ConfigError:
            raise
        except ValueError as err:  # check_number's message names the setting
            raise ConfigError(str(err)) from err

    def _validate(self) -> None:
        if self.algo not in DEEP_ALGOS:
            raise ConfigError(
                f"unknown deep algorithm {self.algo!r}; use one of {', '.join(DEEP_ALGOS)}"
            )
        check_seed(self.seed)
        resolve_wrapper(self.env_wrapper)  # a bad name is a ValueError naming it
        for name, low in (
            ("n_envs", 1),
            ("n_timesteps", 1),
            ("eval_freq", 0),
            ("eval_episodes", 1),
            ("checkpoint_freq", 0),
            ("keep_checkpoints", 1),
            ("torch_threads", 1),
        ):
            check_number(name, getattr(self, name), low, integer=True)
        for name in ("deterministic", "eval_same_episodes"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.max_episode_steps is not None:
            check_number("max_episode_steps", self.max_episode_steps, 1, integer=True)
        if self.target_return is not None:
            check_number("target_return", self.target_return)
        check_number("noise_std", self.noise_std, 0)
        if self.init_from is not None and not isinstance(self.init_from, str):
            raise ConfigError(
                f"init_from must be a run directory or model file, got {self.init_from!r}"
            )
        if not isinstance(self.policy, str):
            raise ConfigError(f"policy must be an SB3 policy name, got {self.policy!r}")
        if not isinstance(self.env_kwargs, dict):
            raise ConfigError(f"env_kwargs must be a mapping, got {self.env_kwargs!r}")
        if not isinstance(self.train_env_kwargs, dict):
            raise ConfigError(f"train_env_kwargs must be a mapping, got {self.train_env_kwargs!r}")
        if self.vec_env not in ("dummy", "subproc"):
            raise ConfigError(f"vec_env must be 'dummy' or 'subproc', got {self.vec_env!r}")
        if self.noise_type not in (None, "normal"):
            raise ConfigError(f"noise_type must be null or 'normal', got {self.noise_type!r}")
        for name in ("env_kwargs", "train_env_kwargs"):
            check_env_kwargs(self.env, getattr(self, name), name)
        _check_normalize(self.normalize)
        if not isinstance(self.algo_kwargs, dict):
            raise ConfigError(f"algo_kwargs must be a mapping, got {self.algo_kwargs!r}")
        for name, value in self.algo_kwargs.items():
            check = _ALGO_CHECKS.get(name)
            if check is not None:
                check(name, value, self.algo)
        _check_algo_kwargs(self.algo, self.policy, self.algo_kwargs)
        _check_upper(self)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, settings: dict[str, Any], where: str = "config") -> DeepConfig:
        """A checked DeepConfig from a resolved mapping (a run's ``config.yaml``)."""
        if not isinstance(settings, dict):
            raise ConfigError(f"{where}: a deep run's config is a mapping of settings")
        unknown = set(settings) - DEEP_FIELDS
        if unknown:
            raise ConfigError(
                f"{where}: there is no deep setting {sorted(unknown)[0]!r}; "
                f"the settings are {', '.join(sorted(DEEP_FIELDS))}"
            )
        missing = {"env", "algo"} - set(settings)
        if missing:
            raise ConfigError(f"{where}: {sorted(missing)[0]!r} is missing")
        config = cls(**settings)
        config.validate()
        return config


DEEP_FIELDS = frozenset(f.name for f in dataclasses.fields(DeepConfig))
# The run settings: every field but the three a command names and the algorithm's own.
RUN_SETTINGS = tuple(
    f.name
    for f in dataclasses.fields(DeepConfig)
    if f.name not in {"env", "algo", "seed", "algo_kwargs"}
)


def _check_normalize(value: Any) -> None:
    if isinstance(value, bool):
        return
    if not isinstance(value, dict):
        raise ConfigError(
            f"normalize must be true, false or a mapping of VecNormalize's arguments, got {value!r}"
        )
    check_names(value, sorted(_VEC_NORMALIZE_KEYS), "normalize (VecNormalize)", "argument")
    for key, v in value.items():
        if key in ("norm_obs", "norm_reward") and not isinstance(v, bool):
            raise ConfigError(f"normalize.{key} must be true or false, got {v!r}")
        if key in ("clip_obs", "clip_reward", "epsilon"):
            check_number(f"normalize.{key}", v, 0, low_open=True)
        if key == "gamma":
            check_number("normalize.gamma", v, 0, 1, low_open=True)


def _positive_or_schedule(name: str, value: Any, algo: str) -> None:
    # RL Zoo's "lin_X": a linear schedule from X down to 0.
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            start = float(value[4:])
        except ValueError:
            start = float("nan")
        if not (math.isfinite(start) and start > 0):
            raise ConfigError(f"{name} schedule {value!r} must be lin_X with X a number > 0")
        return
    if isinstance(value, str):
        raise ConfigError(f"{name} must be a number > 0 or a schedule lin_X, got {value!r}")
    check_number(name, value, 0, low_open=True)


def _range(low: float | None, high: float | None = None, **kw: bool):
    def check(name: str, value: Any, algo: str) -> None:
        check_number(name, value, low, high, **kw)

    return check


def _integer(low: int, high: int, what: str):
    def check(name: str, value: Any, algo: str) -> None:
        check_count(name, value, high, low, what=what)

    return check


def _boolean(name: str, value: Any, algo: str) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")


def _gradient_steps(name: str, value: Any, algo: str) -> None:
    if value != -1 or isinstance(value, bool):  # -1: as many gradient steps as env steps
        check_count(name, value, 100_000, what="gradient steps per rollout")


def _train_freq(name: str, value: Any, algo: str) -> None:
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or value[1] not in ("step", "episode"):
            raise ConfigError(
                f"{name} must be an integer >= 1 or [n, 'step' | 'episode'], got {value!r}"
            )
        check_count(name, value[0], MAX_TIMESTEPS, what="steps or episodes between updates")
    else:
        check_count(name, value, MAX_TIMESTEPS, what="steps between updates")


def _ent_coef(name: str, value: Any, algo: str) -> None:
    if algo == "sac" and isinstance(value, str) and value.startswith("auto"):
        if value != "auto":  # "auto_0.1": learned, starting at 0.1
            _positive_or_schedule(name, "lin" + value[4:], algo)
        return
    check_number(name, value, 0)


def _target_entropy(name: str, value: Any, algo: str) -> None:
    if value != "auto":
        check_number(name, value)


def _optional(check):
    def optional(name: str, value: Any, algo: str) -> None:
        if value is not None:
            check(name, value, algo)

    return optional


def _policy_kwargs(name: str, value: Any, algo: str) -> None:
    if not (
        value is None
        or isinstance(value, dict)
        or (isinstance(value, str) and value.startswith("dict("))
    ):
        raise ConfigError(f"policy_kwargs must be a mapping or 'dict(...)', got {value!r}")


_ALGO_CHECKS = {
    "learning_rate": _positive_or_schedule,
    "clip_range": _positive_or_schedule,
    "clip_range_vf": _optional(_positive_or_schedule),
    "gamma": _range(0, 1, low_open=True),
    "gae_lambda": _range(0, 1),
    "tau": _range(0, 1, low_open=True),
    # Upper bounds: a rollout or a replay buffer is allocated up front (SB3 sizes it by them).
    "n_steps": _integer(1, 10_000_000, "steps per rollout and env"),
    "batch_size": _integer(1, 10_000_000, "samples per minibatch"),
    "n_epochs": _integer(1, 10_000, "epochs per rollout"),
    "buffer_size": _integer(1, 100_000_000, "transitions the replay buffer holds"),
    "learning_starts": _integer(0, MAX_TIMESTEPS, "timesteps before learning"),
    "target_update_interval": _integer(1, MAX_TIMESTEPS, "steps between target updates"),
    "policy_delay": _integer(1, 10_000, "critic updates per policy update"),
    "stats_window_size": _integer(1, 1_000_000, "episodes in the logged means"),
    "sde_sample_freq": _integer(-1, MAX_TIMESTEPS, "steps between noise samples"),
    "gradient_steps": _gradient_steps,
    "train_freq": _train_freq,
    "ent_coef": _ent_coef,
    "target_entropy": _target_entropy,
    "vf_coef": _range(0),
    "max_grad_norm": _range(0, low_open=True),
    "rms_prop_eps": _range(0, low_open=True),
    "target_kl": _optional(_range(0, low_open=True)),
    "exploration_fraction": _range(0, 1),
    "exploration_initial_eps": _range(0, 1),
    "exploration_final_eps": _range(0, 1),
    "target_policy_noise": _range(0),
    "target_noise_clip": _range(0),
    "normalize_advantage": _boolean,
    "use_sde": _boolean,
    "use_rms_prop": _boolean,
    "optimize_memory_usage": _boolean,
    "use_sde_at_warmup": _boolean,
    "policy_kwargs": _policy_kwargs,
}


# The keys of a net_arch mapping, by algorithm (SB3: the actor and the value or Q networks);
# DQN's net_arch is a list of layer sizes only.
_NET_ARCH_KEYS = {
    "ppo": ("pi", "vf"),
    "a2c": ("pi", "vf"),
    "sac": ("pi", "qf"),
    "td3": ("pi", "qf"),
}
# What SB3 passes to the classes whose keyword arguments a config sets, itself.
_POLICY_SUPPLIED = ("observation_space", "action_space", "lr_schedule")
_BUFFER_SUPPLIED = (
    "buffer_size",
    "observation_space",
    "action_space",
    "device",
    "n_envs",
    "optimize_memory_usage",
)


def parse_policy_kwargs(text: str) -> dict[str, Any]:
    """RL Zoo's ``policy_kwargs`` string (``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``)
    as the mapping it spells, read as data: ``dict(...)`` calls with keywords, ``{...}``
    literals with string keys, lists, tuples, numbers, strings, booleans, None and
    ``nn.<Name>`` (a torch.nn module class). Nothing in it is evaluated, so a hostile
    config cannot run code; anything else is a ConfigError."""
    import torch.nn as nn

    def bad(node: ast.AST, why: str) -> ConfigError:
        return ConfigError(
            f"policy_kwargs {text!r}: {ast.unparse(node)!r} {why}; policy_kwargs takes "
            "dict(...), {...}, lists, numbers, strings, True/False/None and nn.<Module>"
        )

    def value(node: ast.AST) -> Any:
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "dict"
        ):
            if node.args or any(k.arg is None for k in node.keywords):
                raise bad(node, "passes positional or ** arguments")
            return {k.arg: value(k.value) for k in node.keywords}
        if isinstance(node, ast.Dict):
            keys = [k.value if isinstance(k, ast.Constant) else None for k in node.keys]
            if not all(isinstance(k, str) for k in keys):
                raise bad(node, "has a key that is not a string")
            return {k: value(v) for k, v in zip(keys, node.values, strict=True)}
        if isinstance(node, ast.List):
            return [value(v) for v in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(value(v) for v in node.elts)
        if isinstance(node, ast.Constant) and (
            node.value is None or isinstance(node.value, (bool, int, float, str))
        ):
            return node.value
        if (
            isinstance(node, ast.UnaryOp)
            and isinstance(node.op, (ast.USub, ast.UAdd))
            and isinstance(node.operand, ast.Constant)
            and type(node.operand.value) in (int, float)
        ):
            return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id == "nn"
        ):
            found = getattr(nn, node.attr, None)
            if isinstance(found, type) and issubclass(found, nn.Module):
                return found
            raise bad(node, "is not a torch.nn module class")
        raise bad(node, "is not allowed")

    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as err:
        raise ConfigError(
            f"policy_kwargs {text!r} is not a dict(...) expression: {err.msg}"
        ) from None
    parsed = value(tree.body)
    if not isinstance(parsed, dict):
        raise ConfigError(f"policy_kwargs must be a mapping or 'dict(...)', got {text!r}")
    return parsed


def _policy_kwargs_keys(value: Any) -> dict[str, Any] | None:
    """policy_kwargs as a mapping (RL Zoo's ``"dict(...)"`` text read as data by
    :func:`parse_policy_kwargs`, which refuses anything else)."""
    if isinstance(value, str) and value.startswith("dict("):
        value = parse_policy_kwargs(value)
    return value if isinstance(value, dict) else None


def _class_default(cls: type, parameter: str) -> Any:
    import inspect

    found = inspect.signature(cls).parameters.get(parameter)
    return None if found is None else found.default


def _check_algo_kwargs(algo: str, policy: str, kwargs: dict[str, Any]) -> None:
    """The nested mappings of the SB3 arguments, each against what it is handed to:
    policy_kwargs (and its net_arch, features_extractor_kwargs and optimizer_kwargs) against
    the policy class, replay_buffer_kwargs against the replay buffer."""
    cls = deep_algo_class(algo)
    check_names(kwargs, sorted(deep_algo_parameters(algo)), algo.upper(), "parameter")
    if policy not in cls.policy_aliases:
        raise ConfigError(
            f"policy {policy!r}{did_you_mean(policy, cls.policy_aliases)} is not one of "
            f"{algo.upper()}'s: {', '.join(cls.policy_aliases)}"
        )
    policy_class = cls.policy_aliases[policy]
    found = _policy_kwargs_keys(kwargs.get("policy_kwargs"))
    if found is not None:
        check_kwargs(policy_class, found, "policy_kwargs", _POLICY_SUPPLIED)
        net_arch = found.get("net_arch")
        if isinstance(net_arch, dict):
            if algo not in _NET_ARCH_KEYS:
                raise ConfigError(
                    f"policy_kwargs.net_arch of {algo.upper()} is a list of layer sizes, got {net_arch!r}"
                )
            check_names(net_arch, _NET_ARCH_KEYS[algo], "policy_kwargs.net_arch", "network")
        for name, kind, supplied in (
            ("features_extractor_kwargs", "features_extractor_class", ("observation_space",)),
            ("optimizer_kwargs", "optimizer_class", ("params", "lr")),
        ):
            given = found.get(name)
            target = found.get(kind, _class_default(policy_class, kind))
            if isinstance(target, str):
                target = import_named(target, kind)
            if isinstance(given, dict) and callable(target):
                check_kwargs(target, given, f"policy_kwargs.{name}", supplied)
    buffer_kwargs = kwargs.get("replay_buffer_kwargs")
    if buffer_kwargs is not None and kwargs.get("replay_buffer_class") is None:
        from stable_baselines3.common.buffers import ReplayBuffer

        check_kwargs(ReplayBuffer, buffer_kwargs, "replay_buffer_kwargs", _BUFFER_SUPPLIED)


def deep_algo_class(algo: str) -> type:
    """The stable-baselines3 class of ``algo``."""
    from stable_baselines3 import A2C, DQN, PPO, SAC, TD3

    classes = {"ppo": PPO, "a2c": A2C, "dqn": DQN, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ConfigError(f"unknown deep algorithm {algo!r}; use one of {', '.join(DEEP_ALGOS)}")
    return classes[algo]


def deep_algo_parameters(algo: str) -> set[str]:
    """The keyword arguments the stable-baselines3 class really takes (that a config may set)."""
    import inspect

    return set(inspect.signature(deep_algo_class(algo).__init__).parameters) - _NOT_SETTABLE


def resolve_deep(
    env: str,
    algo: str,
    *,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    seed: int | None = None,
    n_timesteps: int | None = None,
) -> DeepConfig:
    """The full, checked settings of a deep run.

    Precedence: the DeepConfig defaults, then ``training/configs/deep/<algo>.yaml`` for the
    env, then a ``--config`` file, then ``key=value`` overrides, then ``seed``/``n_timesteps``.
    A key that is neither a run setting nor an argument of the SB3 class is refused with the
    nearest name.
    """
    deep_algo_class(algo)
    defaults = yaml.safe_load((DEEP_DIR / f"{algo}.yaml").read_text()) or {}
    layers: list[tuple[str, Any]] = [(f"training/configs/deep/{algo}.yaml", defaults.get(env, {}))]
    if config_file is not None:
        layers.append((str(config_file), load_yaml(config_file)))
    layers.append(("key=value overrides", overrides or {}))
    allowed = deep_algo_parameters(algo)
    settings: dict[str, Any] = {}
    for where, layer in layers:
        if not isinstance(layer, dict):
            raise ConfigError(f"{where}: a config holds a mapping of settings, got {layer!r}")
        for key in layer:
            if key not in RUN_SETTINGS and key not in allowed:
                hint = did_you_mean(key, [*RUN_SETTINGS, *allowed])
                raise ConfigError(
                    f"{where}: {algo.upper()} has no parameter {key!r}{hint}; it takes "
                    f"{', '.join(sorted(allowed))}, and the run settings {', '.join(RUN_SETTINGS)}"
                )
        settings = _merge(settings, layer)
    run = {k: settings.pop(k) for k in RUN_SETTINGS if k in settings}
    config = DeepConfig(
        env=env, algo=algo, seed=0 if seed is None else seed, **run, algo_kwargs=settings
    )
    if n_timesteps is not None:
        config.n_timesteps = n_timesteps
    config.validate()
    return config
