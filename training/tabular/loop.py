"""Headless training of the tabular learners into a run directory (``robolab train``).

Every ``eval_every`` episodes the greedy policy plays ``eval_episodes`` episodes (seeds from
``10**6`` up, never the ``0, 1, 2, ...`` that ``robolab evaluate`` starts from); the best
mean so far is kept as ``q_table_best.npz``, which ``evaluate``/``render`` use by default.
Every ``checkpoint_every`` episodes, and when training stops, the agent (tables, counters,
random state), the env's random state and the run's progress go to ``checkpoints/`` with a
SHA-256 manifest. SIGINT or SIGTERM stops after the episode under way (a second Ctrl-C at
once); :func:`resume_tabular` continues from the newest intact checkpoint and writes the
same ``metrics.csv`` an uninterrupted run would have (``wall_time`` aside).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robolab.fileio import DiskFullError
from robolab.training import runs
from robolab.training.config import ConfigError, TabularConfig, from_run_config
from robolab.training.evaluate import evaluate
from robolab.training.tabular.agents import (
    GreedyTabularPolicy,
    TabularAgent,
    make_agent,
    read_extra,
)
from robolab.training.tabular.discretize import make_run_env, uses_bins
from robolab.training.tabular.exploration import UCB, EpsilonGreedy, Greedy, Softmax, make_schedule

__all__ = [
    "BEST_TABLE",
    "EVAL_COLUMNS",
    "FINAL_TABLE",
    "EVAL_SEED",
    "METRIC_COLUMNS",
    "TrainResult",
    "make_explorer",
    "make_tabular_agent",
    "resume_tabular",
    "run_episode",
    "train_tabular",
]

METRIC_COLUMNS, EVAL_COLUMNS = runs.METRIC_COLUMNS, runs.EVAL_COLUMNS
# Evaluation during training starts here (+1000 per episode): away from the seeds that
# `robolab evaluate` uses (0, 1, ...), so choosing the best does not fit the reported number.
EVAL_SEED = 10**6

FINAL_TABLE, BEST_TABLE = "q_table.npz", "q_table_best.npz"


@dataclass
class TrainResult:
    run: Path
    episodes: int  # finished episodes, the rows of metrics.csv
    timesteps: int
    seconds: float
    interrupted: bool
    last_eval: dict[str, Any] | None
    solved_at: int | None  # episode whose evaluation first reached target_return
    best_eval: dict[str, Any] | None = None  # the evaluation of q_table_best.npz (+ "episode")
    resumed_from: int | None = None  # the checkpoint's episode, for a resumed run
    eval_timesteps: int = 0  # steps played by the periodic greedy evaluations


def make_explorer(config: TabularConfig):
    schedule = make_schedule(
        config.epsilon_schedule,
        config.epsilon,
        config.epsilon_end,
        config.epsilon_episodes,
        config.epsilon_decay,
    )
    if config.exploration == "epsilon-greedy":
        return EpsilonGreedy(schedule)
    if config.exploration == "softmax":
        return Softmax(make_schedule("constant", config.temperature, config.temperature, 1, 1.0))
    if config.exploration == "ucb":
        return UCB(config.ucb_c)
    return Greedy()


def make_tabular_agent(config: TabularConfig, n_states: int, n_actions: int) -> TabularAgent:
    kwargs: dict[str, Any] = {
        "gamma": config.gamma,
        "alpha": config.alpha,
        "step_size_rule": config.step_size,
        "explorer": make_explorer(config),
        "q_init": config.q_init,
        "seed": config.seed,
    }
    if config.algo == "n-step-sarsa":
        kwargs["n"] = config.n
    if config.planning != "none":
        from robolab.training.tabular.dyna import make_planning_agent

        return make_planning_agent(config, n_states, n_actions, **kwargs)
    return make_agent(config.algo, n_states, n_actions, **kwargs)


def run_episode(env, agent: TabularAgent) -> tuple[float, int]:
    """One training episode; returns (return, length)."""
    s, _ = env.reset()
    a = agent.start_episode(s)
    total, steps = 0.0, 0
    while a is not None:
        s, r, terminated, truncated, _ = env.step(a)
        total += float(r)
        steps += 1
        a = agent.observe(r, s, terminated, truncated)
    return total, steps


@dataclass
class _Progress:
    """What a checkpoint keeps besides the agent."""

    episode: int = 0
    timesteps: int = 0
    wall_time: float = 0.0
    best: dict[str, Any] | None = None
    last_eval: dict[str, Any] | None = None
    solved_at: int | None = None
    eval_timesteps: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dict(vars(self))


def _envs(config: TabularConfig):
    env = make_run_env(config.to_dict())
    if config.bins is not None and not uses_bins(env):  # bins that would do nothing
        raise ConfigError(
            f"bins: {config.env} needs no bins (its tabular state is "
            f"{env.observation_space}, not made from a Box observation); drop bins"
        )
    eval_env = make_run_env(config.to_dict())
    env.reset(seed=config.seed)
    env.action_space.seed(config.seed)
    return env, eval_env


def _save_checkpoint(run: Path, agent: TabularAgent, env, state: _Progress, keep: int) -> None:
    folder = run / runs.CHECKPOINTS
    folder.mkdir(exist_ok=True)
    name = f"{state.episode:09d}"
    extra = state.to_dict() | {"env_rng": env.unwrapped.np_random.bit_generator.state}
    agent.save(folder / f"{name}_agent.npz", extra=extra)
    runs.write_manifest(
        folder,
        name,
        {"agent": f"{name}_agent.npz"},
        episode=state.episode,
        timesteps=state.timesteps,
    )
    runs.prune_checkpoints(run, keep)


def train_tabular(
    config: TabularConfig,
    runs_root: str | Path = "runs",
    progress: bool = True,
    *,
    run_dir: str | Path | None = None,
) -> TrainResult:
    """Train ``config.algo`` on ``config.env``; write and return the run directory.

    The run directory is a new one under ``runs_root``, or ``run_dir`` itself when given (new
    or empty: a sweep names its trials' directories). Every setting is checked and the envs
    and the agent are built before the run directory is made, so a refused config leaves
    nothing behind.
    """
    config.validate()
    env, eval_env = _envs(config)
    agent = make_tabular_agent(config, env.observation_space.n, env.action_space.n)
    resolved = config.to_dict() | {
        "n_states": int(env.observation_space.n),
        "n_actions": int(env.action_space.n),
    }
    with runs.open_new_run(
        runs_root, run_dir, config.env, config.algo, config.seed, resolved
    ) as run:
        return _train(config, run, env, eval_env, agent, _Progress(), progress, None)


def resume_tabular(run: str | Path, progress: bool = True) -> TrainResult:
    """Continue a tabular run from its newest intact checkpoint, to its config's episodes."""
    run = Path(run)
    saved = runs.load_config(run)
    config = from_run_config(saved, str(run / runs.CONFIG))
    with runs.lock(run):
        skipped = []
        for manifest_path, manifest, problem in runs.intact_checkpoints(run):
            if problem is None:
                try:
                    path = manifest_path.parent / manifest["files"]["agent"]
                    agent = TabularAgent.load(
                        path, explorer=make_explorer(config), seed=config.seed
                    )
                    extra = read_extra(path)
                except (ValueError, KeyError) as err:
                    problem = str(err)
            if problem is not None:
                skipped.append(f"{manifest_path.name}: {problem}")
                print(f"resume: skipping {manifest_path.name}: {problem}", file=sys.stderr)
                continue
            break
        else:
            reasons = "; ".join(skipped) or "it has no checkpoints"
            raise ConfigError(f"{run} cannot be resumed: {reasons}")
        env, eval_env = _envs(config)
        if (agent.n_states, agent.n_actions) != (env.observation_space.n, env.action_space.n):
            raise ConfigError(
                f"{run}: its checkpoint has a {agent.n_states} x {agent.n_actions} table but the "
                f"env of its config.yaml has {env.observation_space.n} states and "
                f"{env.action_space.n} actions; config.yaml was edited since the run was made"
            )
        if agent.algo != config.algo:
            raise ConfigError(
                f"{run}: its checkpoint is {agent.algo!r} but config.yaml says {config.algo!r}; "
                "config.yaml was edited since the run was made"
            )
        env.unwrapped.np_random.bit_generator.state = extra.pop("env_rng")
        state = _Progress(**extra)
        # Episodes after the checkpoint will be played again: drop their rows.
        for name in (runs.METRICS, runs.EVAL):
            runs.truncate_csv_after(run / name, "episode", state.episode)
        print(f"resume: continuing {run} from episode {state.episode}", file=sys.stderr)
        return _train(config, run, env, eval_env, agent, state, progress, state.episode)


def _finished(config: TabularConfig, state: _Progress) -> bool:
    return state.episode >= config.episodes or state.solved_at is not None


def _train(
    config: TabularConfig,
    run: Path,
    env,
    eval_env,
    agent: TabularAgent,
    state: _Progress,
    progress: bool,
    resumed_from: int | None,
) -> TrainResult:

    metrics = runs.CsvLog(run / runs.METRICS, METRIC_COLUMNS)
    evals = runs.CsvLog(run / runs.EVAL, EVAL_COLUMNS)
    start = time.perf_counter() - state.wall_time
    interrupted, at_once = False, False
    checkpointed = resumed_from
    recent: list[float] = []
    bar = runs.progress_bar(
        config.episodes, f"{config.algo} {config.env}", "ep", progress, initial=state.episode
    )
    try:
        with runs.StopSignals() as stop:
            try:
                while not _finished(config, state):
                    episode = state.episode + 1
                    epsilon = getattr(agent.explorer, "epsilon", float("nan"))
                    total, steps = run_episode(env, agent)
                    state.episode, state.timesteps = episode, state.timesteps + steps
                    state.wall_time = round(time.perf_counter() - start, 4)
                    metrics.write(
                        {
                            "episode": episode,
                            "return": total,
                            "length": steps,
                            "epsilon": epsilon,
                            "wall_time": state.wall_time,
                            "timesteps": state.timesteps,
                        }
                    )
                    recent = (recent + [total])[-100:]
                    bar.update(1)
                    bar.set_postfix(mean_return=f"{np.mean(recent):.1f}", epsilon=f"{epsilon:.3f}")
                    if config.eval_every and episode % config.eval_every == 0:
                        _evaluate(config, run, eval_env, agent, state, evals, start)
                    if config.checkpoint_every and episode % config.checkpoint_every == 0:
                        _save_checkpoint(run, agent, env, state, config.keep_checkpoints)
                        checkpointed = episode
                    if stop.requested is not None:
                        interrupted = not _finished(config, state)
                        break
            except KeyboardInterrupt:
                # A second Ctrl-C: the episode under way is lost, and with it the agent's
                # exact state, so no checkpoint (the last one stays); the table is kept.
                interrupted = at_once = True
            if checkpointed != state.episode and not at_once:
                _save_checkpoint(run, agent, env, state, config.keep_checkpoints)
            agent.save(run / FINAL_TABLE, extra={"episode": state.episode})
    except DiskFullError as err:
        raise DiskFullError(
            err.errno,
            f"{err.strerror}; {run} keeps every finished episode in {runs.METRICS} up to "
            f"the failure and its last checkpoint: resume with "
            f"'robolab train --resume {run}'",
        ) from err
    finally:
        bar.close()
        metrics.close()
        evals.close()
    runs.plot_learning_curve(run, f"{config.algo} on {config.env} (seed {config.seed})")
    return TrainResult(
        run,
        state.episode,
        state.timesteps,
        time.perf_counter() - start,
        interrupted,
        state.last_eval,
        state.solved_at,
        state.best,
        resumed_from,
        state.eval_timesteps,
    )


def _evaluate(
    config: TabularConfig,
    run: Path,
    eval_env,
    agent: TabularAgent,
    state: _Progress,
    evals: runs.CsvLog,
    start: float,
) -> None:
    """A greedy evaluation; a new best mean return is saved as ``q_table_best.npz``."""
    episode = state.episode
    result = evaluate(
        eval_env, GreedyTabularPolicy(agent), config.eval_episodes, seed=EVAL_SEED + episode * 1000
    )
    summary = {k: v for k, v in result.items() if k != "returns"} | {"episode": episode}
    evals.write(
        {
            "episode": episode,
            "timesteps": state.timesteps,
            "mean_return": result["mean_return"],
            "std_return": result["std_return"],
            "success_rate": result["success_rate"],
            "mean_coverage": result.get("mean_coverage"),
            "wall_time": round(time.perf_counter() - start, 4),
        }
    )
    state.last_eval = summary
    state.eval_timesteps += int(round(result["mean_length"] * result["episodes"]))
    # Strictly better: among equal evaluations the earliest is kept.
    if state.best is None or result["mean_return"] > state.best["mean_return"]:
        agent.save(run / BEST_TABLE, extra={"episode": episode, "eval": summary})
        state.best = summary
    if config.target_return is not None and result["mean_return"] >= config.target_return:
        state.solved_at = episode
