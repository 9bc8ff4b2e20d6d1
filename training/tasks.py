"""One evaluation for every kind of policy: episodes, and the metrics the env's task reports.

:func:`evaluate_policy` takes what :func:`robolab.training.policies.resolve` made of a
user's policy (a built-in, a tabular or deep run, a team run, a shipped policy), makes its env
and policy, plays the episodes and asks the env's :class:`Task` for the metrics; every result
is one JSON object with a ``task`` field, and :func:`summary` is its text. The tasks:

* ``balance``, ``swingup`` (the cart-pole) and ``grid`` (GridRoom): mean and standard
  deviation of the return, mean length, success rate, and GridRoom's coverage
  (:func:`robolab.training.evaluate.evaluate`);
* ``cleaning`` (every cleaner env): coverage, time to the coverage goal, collisions per
  minute, against the exact-walk and boustrophedon followers on the same rooms and seeds
  (:func:`robolab.training.cleaning.clean`);
* ``team-cleaning`` (TeamCleaner, TeamCleanerTiles): the team's coverage, time to 95 %,
  robot-robot collisions (:func:`robolab.team.team_episode`);
* ``team-grid`` (TeamGrid): the team's walks against the exact team plan of its room
  (:func:`robolab.planning.team_coverage`).

:func:`record_video` records episodes of the same resolution to a video.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from robolab.team import env_arguments, env_class, record_team_video, team_episode
from robolab.training.cleaning import clean, cleaning_env_kwargs, format_cleaning
from robolab.training.evaluate import evaluate
from robolab.training.policies import Resolved

__all__ = [
    "TASKS",
    "Task",
    "evaluate_policy",
    "record_video",
    "summary",
    "task_for",
]

Progress = Callable[[str], None]


class Task:
    """What an evaluation of policies in one kind of env plays and reports."""

    name = "episodes"
    # The time the exact team plan may take (team-grid).
    plan_seconds = 60.0

    def env_kwargs(self, resolved: Resolved, max_steps: int | None) -> dict[str, Any]:
        """Arguments the evaluation's env needs (a time limit of its own, say)."""
        return {} if max_steps is None else {"max_episode_steps": max_steps}

    def evaluate(
        self,
        env: Any,
        policy: Any,
        resolved: Resolved,
        episodes: int,
        seed: int,
        max_steps: int | None,
        progress: Progress,
    ) -> dict[str, Any]:
        result = evaluate(env, policy, episodes, seed=seed)
        return {k: v for k, v in result.items() if k != "returns"}

    def text(self, result: dict[str, Any]) -> str:
        line = (
            f"{result['policy']} on {result['env']}: return {result['mean_return']:.2f} +- "
            f"{result['std_return']:.2f} over {result['episodes']} episodes"
        )
        if result["success_rate"] is not None:
            line += f", success {100 * result['success_rate']:.0f}%"
        if "mean_coverage" in result:
            line += f", coverage {result['mean_coverage']:.3f}"
        return line + _source(result)


class Balance(Task):
    name = "balance"


class Swingup(Task):
    name = "swingup"


class Grid(Task):
    name = "grid"


class Cleaning(Task):
    name = "cleaning"

    def env_kwargs(self, resolved: Resolved, max_steps: int | None) -> dict[str, Any]:
        return cleaning_env_kwargs(_builtin(resolved), max_steps)

    def evaluate(self, env, policy, resolved, episodes, seed, max_steps, progress):
        return clean(env, policy, episodes, seed, builtin=_builtin(resolved), max_steps=max_steps)

    def text(self, result: dict[str, Any]) -> str:
        return format_cleaning(result) + _source(result)


class TeamCleaning(Task):
    name = "team-cleaning"

    def env_kwargs(self, resolved: Resolved, max_steps: int | None) -> dict[str, Any]:
        return {}

    def evaluate(self, env, policy, resolved, episodes, seed, max_steps, progress):
        rows = [team_episode(env, policy, seed + e, max_steps=max_steps) for e in range(episodes)]
        times = [r["time_to_95"] for r in rows if r["time_to_95"] is not None]
        return {
            "robots": env.robots,
            "layout": env.layout.name,
            "mean_coverage": float(np.mean([r["coverage"] for r in rows])),
            "mean_time_to_95": float(np.mean(times)) if len(times) == episodes else None,
            "reached_95": len(times),
            "robot_collisions": int(sum(r["robot_collisions"] for r in rows)),
            "collisions": int(sum(r["collisions"] for r in rows)),
            "mean_team_return": float(np.mean([r["team_return"] for r in rows])),
            "mean_seconds": float(np.mean([r["seconds"] for r in rows])),
            "episode_metrics": [
                {"seed": seed + e, **{k: v for k, v in r.items() if k != "walks"}}
                for e, r in enumerate(rows)
            ],
        }

    def text(self, result: dict[str, Any]) -> str:
        t95 = result["mean_time_to_95"]
        return (
            f"{result['policy']} on {result['env']} ({result['robots']} robots, "
            f"{result['layout']}): coverage {result['mean_coverage']:.3f}, time to 95% "
            + ("never" if t95 is None else f"{t95:.1f} s")
            + f" ({result['reached_95']}/{result['episodes']} episodes), robot-robot "
            f"collisions {result['robot_collisions']}, all collisions {result['collisions']}"
            + _source(result)
        )


class TeamGrid(Task):
    name = "team-grid"

    def env_kwargs(self, resolved: Resolved, max_steps: int | None) -> dict[str, Any]:
        return {}

    def evaluate(self, env, policy, resolved, episodes, seed, max_steps, progress):
        from robolab.planning import team_coverage

        rows = [team_episode(env, policy, seed + e, max_steps=max_steps) for e in range(episodes)]
        first = rows[0]
        progress(f"solving the exact team plan to compare with (up to {self.plan_seconds:g} s)")
        plan = team_coverage(env.layout, env.robots, time_limit=self.plan_seconds)
        finished = [r["steps"] for r in rows if r["finished"]]
        makespan = first["steps"] if first["finished"] else None
        return {
            "layout": env.layout.name,
            "robots": env.robots,
            "return": first["team_return"],
            "finished": first["finished"],
            "coverage": first["coverage"],
            "makespan": makespan,
            "steps": first["steps"],
            "finished_fraction": len(finished) / len(rows),
            "mean_makespan": float(np.mean(finished)) if finished else None,
            "plan_makespan": plan.makespan,
            "plan_lower_bound": plan.lower_bound,
            "plan_optimal": plan.optimal,
            "plan_seconds": round(plan.seconds, 3),
            "makespan_ratio": None if makespan is None else makespan / plan.makespan,
            "walks": first.get("walks"),
        }

    def text(self, result: dict[str, Any]) -> str:
        proof = "optimal" if result["plan_optimal"] else f"lower bound {result['plan_lower_bound']}"
        plan = f"exact team plan {result['plan_makespan']} ({proof})"
        head = f"{result['policy']}: {result['robots']} robots on {result['layout']}"
        if result["makespan"] is None:
            return (
                f"{head}: did not finish in {result['steps']} steps, coverage "
                f"{result['coverage']:.3f}; {plan}"
            )
        return (
            f"{head}: makespan {result['makespan']} steps, coverage {result['coverage']:.3f}; "
            f"{plan}: {result['makespan_ratio']:.2f}x"
        )


TASKS: dict[str, Task] = {
    task.name: task for task in (Balance(), Swingup(), Grid(), Cleaning(), TeamCleaning(), TeamGrid())
}


def task_for(env_id: str) -> Task:
    """The task of the env ``env_id`` names (by its class, and the cart-pole's task)."""
    from robolab.envs.cartpole import CartPoleEnv
    from robolab.envs.cleaner import CleanerEnv
    from robolab.envs.grid_room import GridRoomEnv
    from robolab.envs.team_cleaner import TeamCleanerEnv
    from robolab.envs.team_grid import TeamGridEnv
    from robolab.envs.team_tiles import TeamCleanerTilesEnv

    cls = env_class(env_id)
    if isinstance(cls, type):
        if issubclass(cls, CleanerEnv):
            return TASKS["cleaning"]
        if issubclass(cls, GridRoomEnv):
            return TASKS["grid"]
        if issubclass(cls, (TeamCleanerEnv, TeamCleanerTilesEnv)):
            return TASKS["team-cleaning"]
        if issubclass(cls, TeamGridEnv):
            return TASKS["team-grid"]
        if issubclass(cls, CartPoleEnv):
            import gymnasium as gym

            swingup = gym.registry[env_id].kwargs.get("task") == "swingup"
            return TASKS["swingup" if swingup else "balance"]
    return Task()


def _builtin(resolved: Resolved) -> str | None:
    return resolved.spec if resolved.kind == "builtin" else None


def _source(result: dict[str, Any]) -> str:
    """`` (best: best_policy.json)``: which of a run's policies was evaluated."""
    if result.get("policy_file") is None:
        return ""
    return f" ({result['which']}: {Path(result['policy_file']).name})"


def evaluate_policy(
    resolved: Resolved,
    episodes: int,
    seed: int = 0,
    *,
    max_steps: int | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Episodes ``seed .. seed + episodes - 1`` of a resolved policy in its env, and the
    metrics of the env's task: one JSON-ready dict with ``task``, ``policy``, ``env``,
    ``which``, ``policy_file``, ``episodes``, ``seed`` and the task's own figures."""
    task = task_for(resolved.env_id)
    env = resolved.make_env(**task.env_kwargs(resolved, max_steps))
    try:
        policy = resolved.make_policy(env, seed)
        figures = task.evaluate(
            env, policy, resolved, episodes, seed, max_steps, progress or (lambda message: None)
        )
    finally:
        env.close()
    return {"task": task.name, **resolved.describe(), "episodes": episodes, "seed": seed, **figures}


def summary(result: dict[str, Any]) -> str:
    """The text of an :func:`evaluate_policy` result, as its task writes it."""
    return TASKS.get(result["task"], Task()).text(result)


def record_video(
    resolved: Resolved,
    out: str | Path,
    *,
    episodes: int = 1,
    seed: int = 0,
    overlay: bool = True,
    max_steps: int | None = None,
    width: int | None = None,
    height: int | None = None,
    camera: str | int | None = None,
    depth: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """``episodes`` of a resolved policy into a video (MP4 or GIF) at ``out``, each frame with
    the episode, step and return unless ``overlay`` is False; ``depth`` records the depth
    image; ``progress`` shows a progress bar on stderr. The frame size is the env's own
    where it takes none; a ``camera`` (a name or an
    index) is refused by an env that has none to choose from. Returns the file, the frames
    written and each episode's return (a team's: its coverage too), and how a deep policy
    acted (``deterministic``: True for its most likely action, None for other policies)."""
    from robolab.render import record_episodes

    accepted = set(env_arguments(resolved.env_id) or ())
    make_kwargs: dict[str, Any] = {"render_mode": "depth_array" if depth else "rgb_array"}
    for name, value in (("width", width), ("height", height)):
        if value is not None and name in accepted:
            make_kwargs[name] = value
    if camera is not None:
        if "camera" not in accepted:
            raise ValueError(f"{resolved.env_id} has no cameras to choose from; drop --camera")
        text = str(camera)
        make_kwargs["camera"] = int(text) if text.lstrip("-").isdigit() else text
    env = resolved.make_env(**make_kwargs)
    try:
        policy = resolved.make_policy(env, seed)
        record = record_team_video if resolved.team else record_episodes
        stats = record(
            env,
            policy,
            out,
            episodes=episodes,
            seed=seed,
            overlay=overlay,
            label=resolved.label,
            max_steps=max_steps,
            progress=progress,
        )
    finally:
        env.close()
    mode = {"deterministic": resolved.deterministic}
    return {"env": resolved.env_id, "policy": resolved.spec, "seed": seed, **mode, **stats}
