"""Independent Q-learning (or any tabular learner) on a team env: one table per robot.

Each robot learns alone with :mod:`robolab.training.tabular.agents`'s learners; its teammates are part of
its world (Tan 1993, "independent learners"). The run directory is an ordinary one:
``config.yaml``, ``metrics.csv`` (one row per episode: the team's return, summed over the
robots, and the steps, i.e. the makespan of a finished episode), ``eval.csv`` (the greedy
team every ``eval_every`` episodes), ``q_table_robot_<i>.npz`` (the final tables) and
``q_table_best_robot_<i>.npz`` (the tables of the best greedy evaluation).

The best evaluation is the greedy team that finishes (every tile cleaned and every robot
home), then the highest coverage, then the fewest steps: what the team plan is measured by.
Team runs are not checkpointed (resume is refused with a message); they are short.

What each robot observes is the env's ``observation`` (config ``env_kwargs``): by default
here GridRoom's ``frontier`` code of its own tile on the shared cleaned mask, times its
teammates' tiles (see ``training/configs/tabular.yaml``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from robolab.training import runs
from robolab.training.config import ConfigError, TabularConfig
from robolab.training.tabular.agents import TabularAgent
from robolab.training.tabular.loop import TrainResult, make_explorer, make_tabular_agent
from robolab.training.team_runs import make_team_env
from robolab.training.wrappers import resolve_wrapper

__all__ = [
    "BEST_PREFIX",
    "FINAL_PREFIX",
    "evaluate_team_run",
    "format_team",
    "greedy_team_episode",
    "load_team_agents",
    "team_episode",
    "train_team_tabular",
]

FINAL_PREFIX, BEST_PREFIX = "q_table_robot_", "q_table_best_robot_"


def _table(run: Path, prefix: str, i: int) -> Path:
    return run / f"{prefix}{i}.npz"


def team_episode(env, agents: list[TabularAgent], seed: int | None = None) -> dict[str, Any]:
    """One training episode of every robot's learner; returns the team's figures."""
    obs, _ = env.reset(seed=seed)
    names = env.possible_agents
    actions = {a: agents[i].start_episode(int(obs[a])) for i, a in enumerate(names)}
    total, steps, info = 0.0, 0, {}
    while env.agents:
        obs, rewards, terminated, truncated, info = env.step(actions)
        steps += 1
        actions = {}
        for a, r in rewards.items():
            total += float(r)
            i = names.index(a)
            nxt = agents[i].observe(float(r), int(obs[a]), terminated[a], truncated[a])
            if nxt is not None:
                actions[a] = nxt
    return {"return": total, "length": steps, "info": info}


def greedy_team_episode(env, agents: list[TabularAgent], seed: int = 0) -> dict[str, Any]:
    """The greedy team's episode: return, steps, coverage, whether it finished, the walks."""
    obs, _ = env.reset(seed=seed)
    names = env.possible_agents
    total, steps, finished, coverage = 0.0, 0, False, 0.0
    while env.agents:
        actions = {a: agents[names.index(a)].greedy(int(obs[a])) for a in env.agents}
        obs, rewards, terminated, truncated, info = env.step(actions)
        steps += 1
        total += float(sum(rewards.values()))
        coverage = max(coverage, *(i["coverage"] for i in info.values()))
        finished = all(terminated.values()) and not env.agents
    walks = env.trails()
    return {
        "return": total,
        "steps": steps,
        "coverage": coverage,
        "finished": finished,
        "walks": {a: [list(t) for t in w] for a, w in walks.items()},
    }


def _better(result: dict[str, Any], best: dict[str, Any] | None) -> bool:
    if best is None:
        return True
    key = (result["finished"], result["coverage"], -result["steps"])
    return key > (best["finished"], best["coverage"], -best["steps"])


def train_team_tabular(
    config: TabularConfig,
    runs_root: str | Path = "runs",
    progress: bool = True,
    *,
    run_dir: str | Path | None = None,
) -> TrainResult:
    """Train one ``config.algo`` learner per robot of the team env ``config.env``."""
    config.validate()
    if config.planning != "none":
        raise ConfigError(
            f"planning={config.planning!r} plans on a single robot's map; team runs take "
            "planning=none"
        )
    env, eval_env = make_team_env(config.to_dict()), make_team_env(config.to_dict())
    names = env.possible_agents
    spaces = [env.observation_space(a) for a in names]
    agents = []
    for i, space in enumerate(spaces):
        # Each robot its own random stream: seed, seed + 1, ... (reproducible per robot).
        robot = TabularConfig(**(config.to_dict() | {"seed": config.seed + i}))
        agents.append(make_tabular_agent(robot, space.n, env.action_space(names[i]).n))
    resolved = config.to_dict() | {"n_states": int(spaces[0].n), "n_actions": 4}
    with runs.open_new_run(
        runs_root, run_dir, config.env, config.algo, config.seed, resolved
    ) as run:
        return _train(config, run, env, eval_env, agents, progress)


def _train(config: TabularConfig, run: Path, env, eval_env, agents, progress: bool) -> TrainResult:

    metrics = runs.CsvLog(run / runs.METRICS, runs.METRIC_COLUMNS)
    evals = runs.CsvLog(run / runs.EVAL, runs.EVAL_COLUMNS)
    start = time.perf_counter()
    episode = timesteps = eval_steps = 0
    best: dict[str, Any] | None = None
    last: dict[str, Any] | None = None
    interrupted = False
    bar = runs.progress_bar(
        config.episodes, f"{config.algo} {config.env} x{len(agents)}", "ep", progress
    )
    try:
        with runs.StopSignals() as stop:
            env.reset(seed=config.seed)
            while episode < config.episodes:
                epsilon = getattr(agents[0].explorer, "epsilon", float("nan"))
                out = team_episode(env, agents)
                episode, timesteps = episode + 1, timesteps + out["length"]
                wall = round(time.perf_counter() - start, 4)
                metrics.write(
                    {
                        "episode": episode,
                        "return": out["return"],
                        "length": out["length"],
                        "epsilon": epsilon,
                        "wall_time": wall,
                        "timesteps": timesteps,
                    }
                )
                bar.update(1)
                if config.eval_every and episode % config.eval_every == 0:
                    last = greedy_team_episode(eval_env, agents)
                    eval_steps += last["steps"]
                    last = {k: v for k, v in last.items() if k != "walks"} | {"episode": episode}
                    evals.write(
                        {
                            "episode": episode,
                            "timesteps": timesteps,
                            "mean_return": last["return"],
                            "std_return": 0.0,  # the team and env are deterministic
                            "success_rate": float(last["finished"]),
                            "mean_coverage": last["coverage"],
                            "wall_time": round(time.perf_counter() - start, 4),
                        }
                    )
                    if _better(last, best):
                        best = last
                        for i, agent in enumerate(agents):
                            agent.save(_table(run, BEST_PREFIX, i), extra={"eval": best})
                    bar.set_postfix(steps=last["steps"], coverage=f"{last['coverage']:.2f}")
                if stop.requested is not None:
                    interrupted = episode < config.episodes
                    break
        for i, agent in enumerate(agents):
            agent.save(_table(run, FINAL_PREFIX, i), extra={"episode": episode})
    finally:
        bar.close()
        metrics.close()
        evals.close()
    runs.plot_learning_curve(
        run, f"independent {config.algo} on {config.env}, {len(agents)} robots (seed {config.seed})"
    )
    return TrainResult(
        run,
        episode,
        timesteps,
        time.perf_counter() - start,
        interrupted,
        last,
        None,
        best,
        None,
        eval_steps,
    )


def load_team_agents(
    run: str | Path, which: str = "best", *, trust_pickles: bool = False
) -> tuple[dict[str, Any], list]:
    """``(config, agents)`` of a team run; ``which`` is "best" or "final" (the other if absent).

    The run may come from someone else: unless ``trust_pickles``, an ``env_wrapper`` in its
    config must be robolab's or the libraries' before the config is checked (checking imports
    it)."""
    run = Path(run)
    config = runs.load_config(run)
    if not trust_pickles:
        resolve_wrapper(config.get("env_wrapper"), trusted=False)
    env = make_team_env(config)
    k = len(env.possible_agents)
    order = (BEST_PREFIX, FINAL_PREFIX) if which == "best" else (FINAL_PREFIX, BEST_PREFIX)
    for prefix in order:
        paths = [_table(run, prefix, i) for i in range(k)]
        if all(p.is_file() for p in paths):
            return config, [
                TabularAgent.load(p, explorer=make_explorer(_cfg(config))) for p in paths
            ]
    raise ValueError(
        f"{run} has no {BEST_PREFIX}<i>.npz or {FINAL_PREFIX}<i>.npz for its {k} robots: the run "
        "did not finish an episode; train again"
    )


def _cfg(config: dict[str, Any]) -> TabularConfig:
    from robolab.training.config import from_run_config

    return from_run_config(config, "config.yaml")


def evaluate_team_run(
    run: str | Path,
    which: str = "best",
    seed: int = 0,
    time_limit: float = 60.0,
    *,
    trust_pickles: bool = False,
) -> dict[str, Any]:
    """The greedy team's walk against the exact team plan (:func:`robolab.planning.team_coverage`).

    Returns the team's ``makespan`` (steps of a finished episode, else None), ``coverage``,
    ``finished``, ``walks`` and ``return``, and the plan's ``plan_makespan``,
    ``plan_lower_bound``, ``plan_optimal`` with ``makespan_ratio`` = makespan / plan makespan.
    """
    from robolab.planning import team_coverage

    config, agents = load_team_agents(run, which, trust_pickles=trust_pickles)
    env = make_team_env(config)
    out = greedy_team_episode(env, agents, seed=seed)
    plan = team_coverage(env.layout, env.robots, time_limit=time_limit)
    makespan = out["steps"] if out["finished"] else None
    return {
        "policy": str(run),
        "env": config["env"],
        "which": which,
        "layout": env.layout.name,
        "robots": env.robots,
        "return": out["return"],
        "finished": out["finished"],
        "coverage": out["coverage"],
        "makespan": makespan,
        "steps": out["steps"],
        "plan_makespan": plan.makespan,
        "plan_lower_bound": plan.lower_bound,
        "plan_optimal": plan.optimal,
        "plan_seconds": round(plan.seconds, 3),
        "makespan_ratio": None if makespan is None else makespan / plan.makespan,
        "walks": out["walks"],
    }


def format_team(result: dict[str, Any]) -> str:
    """One line for ``robolab evaluate`` of a team run."""
    proof = "optimal" if result["plan_optimal"] else f"lower bound {result['plan_lower_bound']}"
    plan = f"exact team plan {result['plan_makespan']} ({proof})"
    if result["makespan"] is None:
        return (
            f"{result['policy']}: {result['robots']} robots on {result['layout']}: did not finish "
            f"in {result['steps']} steps, coverage {result['coverage']:.3f}; {plan}"
        )
    return (
        f"{result['policy']}: {result['robots']} robots on {result['layout']}: makespan "
        f"{result['makespan']} steps, coverage {result['coverage']:.3f}; {plan}: "
        f"{result['makespan_ratio']:.2f}x"
    )
