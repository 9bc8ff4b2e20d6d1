"""What a user names as a policy, resolved in one place: the env it acts in and the policy.

A policy is a built-in name (``random``, ``lqr``, ``boustrophedon``, ``exact``, ``bounce``:
:func:`robolab.controllers.builtin_policy`, and on a team env
:func:`robolab.controllers.builtin_team_policy`), a shipped policy by name
(``pretrained:cleaner``: :func:`shipped_policies`), or a run directory that ``robolab train``
wrote (tabular, deep or a team run of either kind) or a policy file in one.
:func:`resolve` turns any of them into a :class:`Resolved`: the env id, how to make the env
(the run's settings, a ``layout`` put in its place, the user's env arguments), how to make the
policy for that env, and the task whose metrics an evaluation reports
(:mod:`robolab.training.tasks`). ``robolab evaluate``, ``render``, ``report`` and ``sweep``
all start here; :func:`load_policy` is ``(env, policy)`` of the same resolution.

A run directory hands back its best policy by periodic greedy evaluation by default
(``which="best"``: ``q_table_best.npz`` or ``best_policy.json``), or the one training ended
with (``which="final"``: ``q_table.npz`` or ``policy.json``). A run without the file asked for
(no evaluation ran, or the run was killed) falls back (a tabular run to the other, a deep
run's best to its final one), then to its newest intact checkpoint; :func:`policy_source`
says which file that is. A deep run's policy is :class:`DeepPolicy`.

A run directory may come from someone else, so reading one runs none of its code: tables are
``.npz`` read without pickles, a deep policy is read from its code-free files
(:mod:`robolab.training.deep.safe_policy`), and ``env_wrapper`` may name only robolab's and
the libraries' wrappers. SB3's pickled files (``best_model.zip``, ``*.pkl``) are read only
with ``trust_pickles=True`` (``--trust-pickles``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.controllers import BUILTIN_POLICIES, builtin_policy, builtin_team_policy
from robolab.layouts import Layout
from robolab.registry import canonical_id
from robolab.team import (
    TeamPolicy,
    check_env_id,
    check_env_kwargs,
    env_arguments,
    make_team,
    single_robot_env,
)
from robolab.training import runs
from robolab.training.config import DEEP_ALGOS, TABULAR_ALGOS, deep_algo_class
from robolab.training.deep.safe_policy import pickle_refusal, read_policy
from robolab.training.runs import policy_path
from robolab.training.tabular.agents import GreedyTabularPolicy, TabularAgent
from robolab.training.tabular.discretize import make_run_env
from robolab.training.tabular.loop import BEST_TABLE, FINAL_TABLE
from robolab.training.tabular.team import load_team_agents
from robolab.training.team_runs import GreedyTeam, make_team_env
from robolab.training.wrappers import resolve_wrapper

__all__ = [
    "CLEANER_ENV",
    "WHICH",
    "DeepPolicy",
    "Resolved",
    "deep_policy_file",
    "load_policy",
    "policy_source",
    "resolve",
    "run_mode",
    "run_of",
]

# Where the cleaners' built-in policies drive when a layout is given without an env.
CLEANER_ENV = "robolab/Cleaner-v0"

WHICH = ("best", "final")
_DEEP_FILES = {"best": "best_model.zip", "final": "model.zip"}


class _Sb3Policy:
    """SB3's own model and VecNormalize (pickles: read only for a trusted run), with the
    interface of :class:`robolab.training.deep.safe_policy.SafePolicy`."""

    def __init__(self, path: Path, algo: str, norm_path: Path | None) -> None:
        from robolab.training.deep.run import load_model, load_vecnormalize

        self.path = path
        self.model = load_model(deep_algo_class(algo), path)
        self.policy = self.model.policy
        self.vecnormalize = None
        if norm_path is not None and norm_path.is_file():
            self.vecnormalize = load_vecnormalize(norm_path)

    def set_random_seed(self, seed: int) -> None:
        self.model.set_random_seed(seed)

    def normalize(self, obs: Any) -> Any:
        return obs if self.vecnormalize is None else self.vecnormalize.normalize_obs(obs)

    def predict(self, obs: Any, deterministic: bool) -> Any:
        return self.model.predict(obs, deterministic=deterministic)[0]


def deep_policy_file(
    run: str | Path, which: str = "best", *, trust_pickles: bool = False
) -> tuple[Path, Path | None]:
    """The file a deep run's policy is read from for ``which``, and (SB3's files only) its
    normalisation statistics: ``(file, statistics or None)``.

    ``"best"`` is the best evaluation's policy, else the final one; ``"final"`` the final one;
    without either, the newest intact checkpoint. Each is its code-free JSON
    (``best_policy.json``, ``policy.json``, ``checkpoints/<step>_policy.json``:
    :mod:`robolab.training.deep.safe_policy`) when there is one; else SB3's model zip, which is a pickle:
    with ``trust_pickles`` it is returned, without it :class:`PickleRefused` says so.
    """
    from robolab.training.deep.run import (
        BEST_MODEL,
        BEST_POLICY,
        BEST_VECNORMALIZE,
        MODEL,
        POLICY,
        VECNORMALIZE,
    )

    _check_which(which)
    run = Path(run)
    if run.is_file():
        return _named_deep_file(run, trust_pickles)
    choices = [(BEST_POLICY, BEST_MODEL, BEST_VECNORMALIZE)] if which == "best" else []
    for safe, pickled, norm in [*choices, (POLICY, MODEL, VECNORMALIZE)]:
        if (run / f"{safe}.json").is_file():
            return run / f"{safe}.json", None
        if (run / pickled).is_file():
            if not trust_pickles:
                raise pickle_refusal(run / pickled, run)
            if not (run / norm).is_file():  # runs made before the best kept its own statistics
                norm = VECNORMALIZE
            return run / pickled, run / norm
    folder = run / runs.CHECKPOINTS
    for _, manifest, problem in runs.intact_checkpoints(run):
        files = manifest["files"]
        if problem is not None:
            continue
        if "policy" in files:
            return folder / files["policy"], None
        if "model" in files:
            if not trust_pickles:
                raise pickle_refusal(folder / files["model"], run)
            norm_path = folder / files["vecnormalize"] if "vecnormalize" in files else None
            return folder / files["model"], norm_path
    raise FileNotFoundError(
        f"{run} has no {BEST_POLICY}.json, {POLICY}.json or intact checkpoint to load"
    )


def _named_deep_file(path: Path, trust_pickles: bool) -> tuple[Path, Path | None]:
    """A policy file a user named in a deep run: a code-free policy's JSON, or (trusted) one
    of SB3's model zips with the statistics it was saved with."""
    from robolab.training.deep.run import BEST_MODEL, BEST_VECNORMALIZE, MODEL, VECNORMALIZE

    run = run_of(path)
    if path.suffix == ".json":
        return path, None
    if path.suffix != ".zip":
        raise ValueError(
            f"{path} is not a policy file of the deep run {run}: give the run, or its "
            "best_policy.json, policy.json or a checkpoint's *_policy.json"
        )
    if not trust_pickles:
        raise pickle_refusal(path, run)
    if path.parent == run:
        norm = {BEST_MODEL: BEST_VECNORMALIZE, MODEL: VECNORMALIZE}.get(path.name, VECNORMALIZE)
        return path, run / norm
    for _, manifest, problem in runs.intact_checkpoints(run):
        files = manifest["files"]
        if problem is None and files.get("model") == path.name:
            return path, (path.parent / files["vecnormalize"] if "vecnormalize" in files else None)
    raise ValueError(f"{path} is not the model of an intact checkpoint of {run}")


class DeepPolicy:
    """A deep run's policy as ``obs -> action``: normalised observations; the most likely
    action, or with the run's ``deterministic: false`` a sample (the global generators seeded
    with ``seed``, as SB3's ``model.set_random_seed``, so an evaluation is repeatable).

    ``which="best"`` (the default) is the policy of the run's best evaluation with the
    normalisation statistics it was evaluated with; ``"final"`` the one training ended
    with; without either, the newest intact checkpoint (:func:`deep_policy_file`). It is
    read from the code-free files (:mod:`robolab.training.deep.safe_policy`); SB3's pickled files only
    with ``trust_pickles``; ``path`` names one of the run's policy files instead (a
    checkpoint's, say). ``policy`` is the SB3 policy network, ``path`` the file read.
    ``deterministic`` (True: the most likely action, False: a sample) overrides the run's
    setting.
    """

    def __init__(
        self,
        run: str | Path,
        which: str = "best",
        seed: int = 0,
        *,
        trust_pickles: bool = False,
        path: str | Path | None = None,
        deterministic: bool | None = None,
    ) -> None:
        run = run_of(run)
        config = runs.load_config(run)
        path, norm_path = deep_policy_file(
            run if path is None else Path(path), which, trust_pickles=trust_pickles
        )
        self.path = path
        if path.suffix == ".json":
            self.source: Any = read_policy(path, trusted=trust_pickles)
        else:
            self.source = _Sb3Policy(path, config["algo"], norm_path)
        self.policy = self.source.policy
        self.config = config
        self.deterministic = run_mode(config, deterministic)
        if not self.deterministic:
            self.source.set_random_seed(seed)

    def normalize(self, obs: Any) -> Any:
        """``obs`` as the policy saw it in training (SB3's ``VecNormalize.normalize_obs``)."""
        return self.source.normalize(obs)

    def __call__(self, obs: Any) -> Any:
        if not isinstance(obs, dict):
            obs = np.asarray(obs)
        return self.source.predict(self.normalize(obs), deterministic=self.deterministic)


def run_mode(config: dict[str, Any], deterministic: bool | None = None) -> bool:
    """Whether a deep run with ``config`` acts by its most likely action: ``deterministic``
    when given, else the run's own ``deterministic`` setting (default True)."""
    if deterministic is None:
        return bool(config.get("deterministic", True))
    _check_mode(deterministic)
    return deterministic


def _check_mode(deterministic: bool | None) -> None:
    if deterministic is not None and not isinstance(deterministic, bool):
        raise ValueError(f"deterministic must be True, False or None, got {deterministic!r}")


def _check_which(which: str) -> None:
    if which not in WHICH:
        raise ValueError(f"which must be 'best' or 'final', got {which!r}")


def policy_source(
    spec: str | Path, which: str = "best", *, trust_pickles: bool = False
) -> Path | None:
    """The file a run directory (or policy file) hands back for ``which``; None for a built-in.

    For a deep run this is the file :class:`DeepPolicy` reads (:func:`deep_policy_file`).
    """
    _check_which(which)
    name = str(spec)
    if name in BUILTIN_POLICIES:
        return None
    path = Path(name)
    if path.is_file():
        return path
    config = runs.load_config(path)
    if config["algo"] in TABULAR_ALGOS:
        other = "final" if which == "best" else "best"
        for choice in (which, other):
            table = path / (BEST_TABLE if choice == "best" else FINAL_TABLE)
            if table.is_file():
                return table
        for manifest_path, manifest, problem in runs.intact_checkpoints(path):
            if problem is None and "agent" in manifest["files"]:
                return manifest_path.parent / manifest["files"]["agent"]
        raise FileNotFoundError(
            f"{path} has no {BEST_TABLE}, {FINAL_TABLE} or intact checkpoint: the run did not "
            "save a policy"
        )
    return deep_policy_file(path, which, trust_pickles=trust_pickles)[0]


# What a policy can be, for the messages that refuse something else.
POLICY_KINDS = (
    f"a built-in name ({', '.join(BUILTIN_POLICIES)}), a run directory that 'robolab train' "
    f"wrote, or a policy file in one ({BEST_TABLE}, {FINAL_TABLE}, {_DEEP_FILES['best']}, "
    f"{_DEEP_FILES['final']}, or a checkpoint's)"
)


def run_of(spec: str | Path) -> Path:
    """The run directory of a policy path: the directory, a file in it, or in its checkpoints/.

    A path that does not exist, or a file outside a run directory, is a FileNotFoundError
    that says what a policy can be.
    """
    path = Path(spec)
    if not path.exists():
        raise FileNotFoundError(f"unknown policy {str(spec)!r}: give {POLICY_KINDS}")
    run = path if path.is_dir() else path.parent
    run = run.parent if run.name == runs.CHECKPOINTS else run
    if path.is_file() and not (run / runs.CONFIG).is_file():
        # A policy file is read with its run's config (the env, bins, normalisation).
        raise FileNotFoundError(
            f"{spec} is a file outside any run directory (no {runs.CONFIG} beside it), so it "
            f"cannot be a policy: give {POLICY_KINDS}"
        )
    return run


# -- resolution ----------------------------------------------------------------------------------
@dataclass
class Resolved:
    """A policy that a user named, resolved: the env it acts in and how to make both.

    ``kind`` is ``"builtin"``, ``"tabular"`` or ``"deep"``; ``team`` whether the env is a team
    env (a PettingZoo ``ParallelEnv``, observations and actions by robot). ``run`` and
    ``config`` are the run's (None for a built-in), ``policy_file`` the file the policy is read
    from and ``which`` which of the run's policies it is. ``env_kwargs`` go over the run's own
    (a ``layout`` given to :func:`resolve` among them). ``deterministic`` is how a deep policy
    acts (True: its most likely action, False: a sample), None for the others.
    """

    spec: str
    env_id: str
    kind: str
    team: bool
    run: Path | None = None
    config: dict[str, Any] | None = None
    which: str | None = None
    policy_file: Path | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    trust_pickles: bool = False
    deterministic: bool | None = None

    @property
    def label(self) -> str:
        """A short name for frames and tables: the built-in's name, or the run's algorithm."""
        if self.config is None:
            return self.spec
        return str(self.config["algo"])

    def make_env(self, **make_kwargs: Any) -> Any:
        """The env the policy acts in: a run's env as it was evaluated in training (its
        ``env_kwargs`` and time limit, not ``train_env_kwargs``), with :attr:`env_kwargs` and
        ``make_kwargs`` (``render_mode``, frame size, ``max_episode_steps``...) over them."""
        kwargs = {**self.env_kwargs, **make_kwargs}
        own = self.config is not None and self.config["env"] == self.env_id
        if self.team:
            if own:
                return make_team_env(self.config, **kwargs)
            return make_team(self.env_id, **kwargs)
        if self.kind == "tabular":
            config = dict(self.config)
            steps = kwargs.pop("max_episode_steps", None)
            config["env_kwargs"] = {**(config.get("env_kwargs") or {}), **kwargs}
            extra = {} if steps is None else {"max_episode_steps": steps}
            return make_run_env(config, trusted=self.trust_pickles, **extra)
        if self.kind == "deep":
            config = self.config
            kwargs = {**(config.get("env_kwargs") or {}), **kwargs}
            if config.get("max_episode_steps"):
                kwargs.setdefault("max_episode_steps", config["max_episode_steps"])
            wrap = resolve_wrapper(config.get("env_wrapper"), trusted=self.trust_pickles)
            env = gym.make(self.env_id, **kwargs)
            return env if wrap is None else wrap(env)
        return gym.make(self.env_id, **kwargs)

    def make_policy(self, env: Any, seed: int = 0) -> Any:
        """The policy acting in ``env`` (an env :meth:`make_env` made): ``obs -> action``, or on
        a team env observations dict -> actions dict. ``seed`` seeds what samples (a team's
        built-ins, a deep policy's sampling); a single env's built-ins are seeded with 0."""
        if self.kind == "builtin":
            if self.team:
                return builtin_team_policy(self.spec, env, seed)
            return builtin_policy(self.spec, env, seed=0)
        if self.kind == "tabular":
            if self.team:
                agents = load_team_agents(self.run, self.which, trust_pickles=self.trust_pickles)
                return GreedyTeam(env, agents[1])
            agent = TabularAgent.load(self.policy_file)
            space, actions = env.observation_space, env.action_space
            if agent.n_states != space.n or agent.n_actions != actions.n:
                raise ValueError(
                    f"{self.policy_file} has a {agent.n_states} x {agent.n_actions} table but the "
                    f"env of its config has {space.n} states and {actions.n} actions"
                )
            return GreedyTabularPolicy(agent)
        policy = DeepPolicy(
            self.run,
            self.which,
            seed,
            trust_pickles=self.trust_pickles,
            path=self.policy_file,
            deterministic=self.deterministic,
        )
        return TeamPolicy(policy) if self.team else policy

    def describe(self) -> dict[str, Any]:
        """What an evaluation's JSON says of the policy."""
        return {
            "policy": self.spec,
            "env": self.env_id,
            "which": self.which,
            "policy_file": None if self.policy_file is None else str(self.policy_file),
            "deterministic": self.deterministic,
        }


def _takes(env_id: str, name: str) -> bool:
    return name in set(env_arguments(env_id) or ())


def resolve(
    spec: str | Path,
    env_id: str | None = None,
    *,
    layout: Any = None,
    env_kwargs: dict[str, Any] | None = None,
    which: str = "best",
    trust_pickles: bool = False,
    seed: int = 0,
    deterministic: bool | None = None,
) -> Resolved:
    """What ``spec`` names (see the module docstring), acting in ``env_id`` if given.

    A built-in acts in ``env_id`` (without one: the cleaner when a ``layout`` is given, else the
    cart-pole). A run acts in its own env; ``env_id`` may only name that env, or a team env
    whose robots act in the run's spaces (a single robot's policy on every robot). ``layout``
    (a name, map or :class:`robolab.layouts.Layout`; a generated name drawn from ``seed``)
    replaces the room, for the envs that take one and a policy that can act in another room;
    ``env_kwargs`` are the user's env arguments, checked against the env. ``deterministic``
    makes a deep run (a team's too) act by its most likely action (True) or by a sample
    (False, seeded by the evaluation's seed) instead of its own ``deterministic`` setting;
    other policies have no such choice. Every refusal is a ValueError (or FileNotFoundError)
    that says what to change.
    """
    _check_which(which)
    _check_mode(deterministic)
    name = str(spec)
    kwargs = dict(env_kwargs or {})
    if name in BUILTIN_POLICIES:
        env_id = env_id or (CLEANER_ENV if layout is not None else "robolab/CartPole-v0")
        resolved = Resolved(name, canonical_id(env_id), "builtin", check_env_id(env_id) == "team")
    else:
        path = policy_path(name)
        run = run_of(path)
        config = runs.load_config(run)
        algo = config["algo"]
        if algo not in TABULAR_ALGOS + DEEP_ALGOS:
            raise ValueError(f"{run} was trained with {algo!r}, which this robolab cannot load")
        own = config["env"]
        target = own if env_id is None else canonical_id(env_id)
        if target != own and not (algo in DEEP_ALGOS and single_robot_env(target) == own):
            raise ValueError(
                f"{name} was trained on {own}, not {env_id}; drop --env or pick a matching run"
            )
        kind = "tabular" if algo in TABULAR_ALGOS else "deep"
        team = check_env_id(target) == "team"
        if kind == "tabular" and not trust_pickles:
            resolve_wrapper(config.get("env_wrapper"), trusted=False)  # before anything imports it
        if layout is not None and kind == "tabular":
            raise ValueError(
                f"{name} is a tabular {algo} run: its states are the tiles of the room it was "
                "trained on, so it cannot act in another layout; drop --layout"
            )
        if kind == "tabular":
            policy_file = None if team else policy_source(path, which)
        else:
            policy_file = deep_policy_file(path, which, trust_pickles=trust_pickles)[0]
        resolved = Resolved(
            name, target, kind, team, run, config, which, policy_file, trust_pickles=trust_pickles
        )
    if deterministic is not None and resolved.kind != "deep":
        flag = "--deterministic" if deterministic else "--sample"
        what = "built in" if resolved.kind == "builtin" else f"a {resolved.label} run"
        raise ValueError(f"{flag} chooses how a deep run acts; {name} is {what}: drop it")
    if resolved.kind == "deep":
        resolved.deterministic = run_mode(resolved.config, deterministic)
    if layout is not None:
        if not _takes(resolved.env_id, "layout"):
            raise ValueError(f"{resolved.env_id} takes no layout; drop --layout")
        from robolab.generate import load_layout

        kwargs["layout"] = layout if isinstance(layout, Layout) else load_layout(layout, seed=seed)
    if kwargs:
        check_env_kwargs(resolved.env_id, kwargs)
    resolved.env_kwargs = kwargs
    return resolved


def load_policy(
    spec: str | Path,
    env_id: str | None = None,
    which: str = "best",
    *,
    trust_pickles: bool = False,
    deterministic: bool | None = None,
    **make_kwargs: Any,
) -> tuple[Any, Any]:
    """``(env, policy)`` of :func:`resolve`: ``make_kwargs`` go to the env (e.g.
    ``render_mode``); ``layout`` among them replaces the room."""
    layout = make_kwargs.pop("layout", None)
    resolved = resolve(
        spec,
        env_id,
        layout=layout,
        which=which,
        trust_pickles=trust_pickles,
        deterministic=deterministic,
    )
    env = resolved.make_env(**make_kwargs)
    try:
        return env, resolved.make_policy(env)
    except BaseException:
        env.close()
        raise
