"""Train any learner, or resume any run: the one entry ``robolab train`` and the demo use.

:func:`train` resolves the settings (a tabular learner's :class:`~robolab.training.config.
TabularConfig`, or a deep algorithm's :class:`~robolab.training.config.DeepConfig`), checks
the env against them before anything is created, and trains a new run directory with the
learner's own loop: :func:`robolab.training.tabular.loop.train_tabular`, the team's
:func:`robolab.training.tabular.team.train_team_tabular`, or
:func:`robolab.training.deep.run.train_deep`. :func:`resume` continues a run from its newest
intact checkpoint. Both return a :class:`Trained`: what the run did, as one JSON object
(:meth:`Trained.to_dict`) or a few lines (:meth:`Trained.text`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robolab.team import check_env_id, make_team, team_env_id
from robolab.training import runs
from robolab.training.config import (
    DEEP_ALGOS,
    TABULAR_ALGOS,
    ConfigError,
    DeepConfig,
    from_run_config,
    parse_overrides,
    resolve,
    resolve_deep,
)

__all__ = ["ALGOS", "Trained", "check_trainable", "resume", "train", "train_config"]

ALGOS = TABULAR_ALGOS + DEEP_ALGOS


@dataclass
class Trained:
    """A finished (or interrupted) training: ``result`` is the learner's own result
    (:class:`~robolab.training.tabular.loop.TrainResult` or
    :class:`~robolab.training.deep.run.DeepResult`), ``config`` the run's settings."""

    kind: str  # "tabular" or "deep"
    result: Any
    config: dict[str, Any]

    @property
    def run(self) -> Path:
        return self.result.run

    def to_dict(self) -> dict[str, Any]:
        r, c = self.result, self.config
        head = {"run": str(r.run), "env": c["env"], "algo": c["algo"], "seed": c["seed"]}
        if self.kind == "deep":
            return head | {
                "timesteps": r.timesteps,
                "seconds": round(r.seconds, 3),
                "interrupted": r.interrupted,
                "reached_target_at": r.reached_target_at,
                "resumed_from": r.resumed_from,
            }

        def strip(ev: dict[str, Any] | None) -> dict[str, Any] | None:
            return None if ev is None else {k: v for k, v in ev.items() if k != "returns"}

        return head | {
            "episodes": r.episodes,
            "timesteps": r.timesteps,
            "eval_timesteps": r.eval_timesteps,
            "seconds": round(r.seconds, 3),
            "interrupted": r.interrupted,
            "solved_at_episode": r.solved_at,
            "resumed_from": r.resumed_from,
            "last_eval": strip(r.last_eval),
            "best_eval": strip(r.best_eval),
        }

    def text(self) -> str:
        r = self.result
        resume_line = f"resume with: robolab train --resume {r.run}"
        if self.kind == "deep":
            if r.interrupted:
                return (
                    f"interrupted at {r.timesteps} timesteps; checkpoint and metrics saved in "
                    f"{r.run}\n{resume_line}"
                )
            return f"wrote {r.run} ({r.timesteps} timesteps, {r.seconds:.1f} s)"
        lines = []
        if r.interrupted:
            lines += [
                f"interrupted after {r.episodes} episodes; kept the Q-table, the metrics and a "
                "checkpoint",
                resume_line,
            ]
        lines.append(
            f"wrote {r.run} ({r.episodes} episodes, {r.timesteps} steps, {r.seconds:.1f} s)"
        )
        if r.best_eval:
            ev = r.best_eval
            lines.append(
                f"best greedy evaluation: return {ev['mean_return']:.2f} +- "
                f"{ev['std_return']:.2f} at episode {ev['episode']} (q_table_best.npz, what "
                "evaluate and render use; --final for q_table.npz)"
            )
        if r.last_eval and r.last_eval is not r.best_eval:
            ev = r.last_eval
            lines.append(
                f"last greedy evaluation: return {ev['mean_return']:.2f} +- {ev['std_return']:.2f}"
            )
        return "\n".join(lines)


def _check_env(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Make and close the env once: an unknown id or a bad env argument fails here, before
    anything trains (a ConfigError)."""
    import gymnasium as gym

    from robolab.team import check_env_kwargs

    try:
        team = check_env_id(env_id) == "team"
        check_env_kwargs(env_id, env_kwargs)
        env = make_team(env_id, **env_kwargs) if team else gym.make(env_id, **env_kwargs)
    except (ValueError, TypeError) as err:
        raise ConfigError(f"{env_id}: {' '.join(str(err).split())}") from None
    env.close()


def train(
    env_id: str,
    algo: str,
    *,
    episodes: int | None = None,
    timesteps: int | None = None,
    config_file: str | Path | None = None,
    overrides: list[str] | dict[str, Any] | None = None,
    seed: int | None = None,
    runs_root: str | Path = "runs",
    progress: bool = True,
    trust_pickles: bool = False,
) -> Trained:
    """Train ``algo`` on ``env_id`` into a new run directory under ``runs_root``.

    ``episodes`` (tabular) or ``timesteps`` (deep) override the config's length;
    ``config_file`` and ``overrides`` (``key=value`` words or a mapping) its settings;
    ``trust_pickles`` lets ``init_from`` read another run's pickled files. Every setting is
    checked, and the env made once, before the run directory is created: a refused setting
    is a ConfigError that leaves nothing behind.
    """
    if algo not in ALGOS:
        raise ConfigError(f"unknown algorithm {algo!r}; robolab trains {', '.join(ALGOS)}")
    try:
        check_env_id(env_id)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    settings = parse_overrides(overrides) if isinstance(overrides, list) else dict(overrides or {})
    sources = {"config_file": config_file, "overrides": settings, "seed": seed}
    if algo in DEEP_ALGOS:
        if episodes is not None:
            raise ConfigError("deep algorithms train for timesteps: use --timesteps N")
        config = resolve_deep(env_id, algo, n_timesteps=timesteps, **sources)
        _check_env(config.env, dict(config.env_kwargs or {}))
        return train_config(
            config, runs_root=runs_root, progress=progress, trust_pickles=trust_pickles
        )
    if timesteps is not None:
        raise ConfigError("tabular learners train for episodes: use --episodes N")
    config = resolve(env_id, algo, episodes=episodes, **sources)
    if team_env_id(config.env) is not None:
        from robolab.training.team_runs import make_team_env

        make_team_env(config.to_dict()).close()  # bad env arguments fail before the run
    else:
        _check_env(config.env, dict(config.env_kwargs or {}))
    return train_config(config, runs_root=runs_root, progress=progress)


def train_config(
    config: Any,
    *,
    runs_root: str | Path = "runs",
    run_dir: str | Path | None = None,
    progress: bool = True,
    trust_pickles: bool = False,
) -> Trained:
    """Train resolved settings (a :class:`~robolab.training.config.TabularConfig`, a team's
    included, or a :class:`~robolab.training.config.DeepConfig`) with their learner's loop,
    into a new run under ``runs_root`` or into ``run_dir`` (new or empty: a sweep's trial)."""
    where = {"runs_root": runs_root, "run_dir": run_dir, "progress": progress}
    if isinstance(config, DeepConfig):
        from robolab.training.deep.run import train_deep

        result = train_deep(config, trust_pickles=trust_pickles, **where)
        return Trained("deep", result, config.to_dict())
    if team_env_id(config.env) is not None:  # one table per robot
        from robolab.training.tabular.team import train_team_tabular

        result = train_team_tabular(config, **where)
    else:
        from robolab.training.tabular.loop import train_tabular

        result = train_tabular(config, **where)
    return Trained("tabular", result, config.to_dict())


def check_trainable(config: Any) -> None:
    """Build the env of resolved settings as training would and check that the learner can
    act in it (a ConfigError saying what to change): a deep algorithm's action space, a
    tabular learner's discrete observations and actions. A sweep checks every trial so."""
    import gymnasium as gym

    if isinstance(config, DeepConfig):
        from robolab.training.deep.run import check_env_fits

        check_env_fits(config)
        return
    if team_env_id(config.env) is not None:
        from robolab.training.team_runs import make_team_env

        make_team_env(config.to_dict()).close()
        return
    from robolab.training.tabular.discretize import make_run_env

    env = make_run_env(config.to_dict())
    try:
        for what, space in (("observation", env.observation_space), ("action", env.action_space)):
            if not isinstance(space, gym.spaces.Discrete):
                raise ConfigError(
                    f"{config.algo} needs a discrete {what} space (bins or a tabular env) but "
                    f"{config.env} gives {space}; set bins, or use a deep algorithm"
                )
    finally:
        env.close()


def resume(run: str | Path, *, progress: bool = True) -> Trained:
    """Continue ``run`` from its newest intact checkpoint, with its own settings. A deep run
    resumes from SB3's pickled files, which runs the run's code: resume your own runs."""
    config = runs.load_config(run)
    if config["algo"] in TABULAR_ALGOS:
        if team_env_id(config["env"]) is not None:
            raise ConfigError(
                f"{run} is a team run: team runs are not checkpointed, so they cannot be "
                "resumed; train again"
            )
        from robolab.training.tabular.loop import resume_tabular

        result = resume_tabular(run, progress=progress)
        return Trained("tabular", result, from_run_config(config, run).to_dict())
    from robolab.training.deep.run import resume_deep

    result = resume_deep(run, progress=progress)
    return Trained("deep", result, runs.load_config(result.run))
