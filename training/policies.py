"""Load any policy as ``obs -> action``, with the env it acts in, and evaluate it.

A policy is a built-in name (``random``, ``lqr``, ``boustrophedon``, ``exact``, ``bounce``:
see :func:`robolab.controllers.builtin_policy`), a tabular run directory or one of its
``.npz`` tables, or a deep (stable-baselines3) run directory. :func:`load_policy` returns the
env the policy expects (for a tabular run, the env wrapped the way it was trained: bins,
action levels, env arguments) and the policy.

A run directory hands back its best policy by periodic greedy evaluation by default
(``which="best"``: ``q_table_best.npz`` or ``best_policy.json``), or the one training ended
with (``which="final"``: ``q_table.npz`` or ``policy.json``). A run without the file asked for
(no evaluation ran, or the run was killed) falls back (a tabular run to the other, a deep
run's best to its final one), then to its newest intact checkpoint; :func:`policy_source`
says which file that is. A deep run's policy is :class:`DeepPolicy`.

A run directory may come from someone else, so reading one runs none of its code: tables are
``.npz`` read without pickles, a deep policy is read from its code-free files
(:mod:`robolab.training.deep.safe_policy`), and ``env_wrapper`` may name only robolab's and the libraries'
wrappers. SB3's pickled files (``best_model.zip``, ``*.pkl``) are read only with
``trust_pickles=True`` (``--trust-pickles``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.controllers import BUILTIN_POLICIES, builtin_policy
from robolab.team import TeamPolicy
from robolab.training import runs
from robolab.training.config import DEEP_ALGOS, TABULAR_ALGOS, deep_algo_class
from robolab.training.deep.safe_policy import pickle_refusal, read_policy
from robolab.training.evaluate import Episode, episode_success, evaluate, play
from robolab.training.tabular.agents import GreedyTabularPolicy, TabularAgent
from robolab.training.tabular.discretize import make_run_env
from robolab.training.tabular.loop import BEST_TABLE, FINAL_TABLE
from robolab.training.tabular.team import load_team_agents
from robolab.training.team_runs import GreedyTeam
from robolab.training.wrappers import resolve_wrapper

__all__ = [
    "BEST_TABLE",
    "FINAL_TABLE",
    "WHICH",
    "DeepPolicy",
    "Episode",
    "GreedyTabularPolicy",
    "deep_policy_file",
    "episode_success",
    "evaluate",
    "load_policy",
    "make_run_env",
    "play",
    "policy_source",
    "run_of",
    "team_run_policy",
]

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


class DeepPolicy:
    """A deep run's policy as ``obs -> action``: normalised observations; the most likely
    action, or with the run's ``deterministic: false`` a sample (the global generators seeded
    with ``seed``, as SB3's ``model.set_random_seed``, so an evaluation is repeatable).

    ``which="best"`` (the default) is the policy of the run's best evaluation with the
    normalisation statistics it was evaluated with; ``"final"`` the one training ended
    with; without either, the newest intact checkpoint (:func:`deep_policy_file`). It is
    read from the code-free files (:mod:`robolab.training.deep.safe_policy`); SB3's pickled files only
    with ``trust_pickles``. ``policy`` is the SB3 policy network, ``path`` the file read.
    """

    def __init__(
        self, run: str | Path, which: str = "best", seed: int = 0, *, trust_pickles: bool = False
    ) -> None:
        run = Path(run)
        config = runs.load_config(run)
        path, norm_path = deep_policy_file(run, which, trust_pickles=trust_pickles)
        self.path = path
        if path.suffix == ".json":
            self.source: Any = read_policy(path, trusted=trust_pickles)
        else:
            self.source = _Sb3Policy(path, config["algo"], norm_path)
        self.policy = self.source.policy
        self.config = config
        self.deterministic = bool(config.get("deterministic", True))
        if not self.deterministic:
            self.source.set_random_seed(seed)

    def normalize(self, obs: Any) -> Any:
        """``obs`` as the policy saw it in training (SB3's ``VecNormalize.normalize_obs``)."""
        return self.source.normalize(obs)

    def __call__(self, obs: Any) -> Any:
        if not isinstance(obs, dict):
            obs = np.asarray(obs)
        return self.source.predict(self.normalize(obs), deterministic=self.deterministic)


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


def load_policy(
    spec: str | Path,
    env_id: str | None = None,
    which: str = "best",
    *,
    trust_pickles: bool = False,
    **make_kwargs: Any,
) -> tuple[gym.Env, Any]:
    """``(env, policy)`` for a built-in name, a run directory, or a policy file.

    ``which`` picks a run's ``"best"`` policy (the default) or its ``"final"`` one (see the
    module docstring); ``make_kwargs`` go to ``gymnasium.make`` (e.g. ``render_mode``); a
    built-in policy needs ``env_id``. A run is read as one from someone else: nothing that
    can carry code (see the module docstring) unless ``trust_pickles``.
    """
    _check_which(which)
    name = str(spec)
    if name in BUILTIN_POLICIES:
        if env_id is None:
            raise ValueError(f"the built-in policy {name!r} needs an env id (--env)")
        env = gym.make(env_id, **make_kwargs)
        return env, builtin_policy(name, env, seed=0)
    path = Path(name)
    run = run_of(path)
    config = runs.load_config(run)
    if env_id is not None and env_id != config["env"]:
        raise ValueError(
            f"{run} was trained on {config['env']}, not {env_id}; drop --env or pick a matching run"
        )
    if config["algo"] in TABULAR_ALGOS:
        table = policy_source(path, which)
        assert table is not None
        env = make_run_env(config, trusted=trust_pickles, **make_kwargs)
        agent = TabularAgent.load(table)
        if agent.n_states != env.observation_space.n or agent.n_actions != env.action_space.n:
            raise ValueError(
                f"{table} has a {agent.n_states} x {agent.n_actions} table but the env of its config "
                f"has {env.observation_space.n} states and {env.action_space.n} actions"
            )
        return env, GreedyTabularPolicy(agent)
    if config["algo"] in DEEP_ALGOS:
        kwargs = dict(config.get("env_kwargs") or {}) | make_kwargs
        if config.get("max_episode_steps"):
            kwargs.setdefault("max_episode_steps", config["max_episode_steps"])
        wrap = resolve_wrapper(config.get("env_wrapper"), trusted=trust_pickles)
        policy = DeepPolicy(run, which=which, trust_pickles=trust_pickles)
        env = gym.make(config["env"], **kwargs)
        return (env if wrap is None else wrap(env)), policy
    raise ValueError(f"{run} was trained with {config['algo']!r}, which this robolab cannot load")


def team_run_policy(
    run: str | Path, env: Any, which: str = "best", seed: int = 0, *, trust_pickles: bool = False
):
    """The team policy of a team run acting in ``env`` (observations dict -> actions dict):
    its tables' greedy actions (a tabular run) or its shared model for every robot (deep,
    read as :class:`robolab.training.policies.DeepPolicy` reads it: code-free unless ``trust_pickles``)."""
    config = runs.load_config(run)
    if config.get("algo") in DEEP_ALGOS:
        return TeamPolicy(
            DeepPolicy(Path(run), which=which, seed=seed, trust_pickles=trust_pickles)
        )
    return GreedyTeam(env, load_team_agents(run, which, trust_pickles=trust_pickles)[1])
