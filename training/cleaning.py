"""Evaluating cleaners on a layout: episodes with a trace, their metrics, and the followers.

One cleaning episode (:func:`run_episode`) of any policy on a cleaner env records, at reset
and after every env step, the simulated clock (``data.time``, s), the coverage and the
collision count: with tile moves or macro-actions one step is many control steps, so the
clock, not steps x dt, is the time. From the trace: final coverage, time to the coverage
goal (the clock at the first step whose coverage reached it; None if none did), collisions
and collisions per minute of simulated time, steps, and whether the goal was reached.

:func:`evaluate_cleaning` runs a policy (a run directory, or a built-in name: ``exact``,
``boustrophedon``, ``bounce``, ``random``) on one layout for some episodes and compares
its mean time to the goal with the exact-walk and the boustrophedon followers
(:class:`robolab.controllers.TileWalkFollower`) driving ``robolab/Cleaner-v0`` in MuJoCo on
the same layout and the same episode seeds. The followers differ between seeds only by the
start noise; each (follower, layout, goal, seed) runs once per process (cached).

A trained run is evaluated in the env of its ``env_kwargs`` with the layout replaced, never
its ``train_env_kwargs`` (a kinematic twin trains; MuJoCo evaluates).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from robolab.checks import check_number
from robolab.controllers import BUILTIN_POLICIES, builtin_policy
from robolab.envs.cleaner import CleanerEnv
from robolab.layouts import Layout

__all__ = [
    "BUILTIN_ENV",
    "BUILTIN_SECONDS",
    "FOLLOWERS",
    "STALL_SECONDS",
    "CleaningEpisode",
    "clean",
    "cleaning_env_kwargs",
    "evaluate_cleaning",
    "follower_episode",
    "format_cleaning",
    "is_cleaner_env",
    "episode_limits",
    "plot_coverage",
    "run_episode",
    "summarize",
]

BUILTIN_ENV = "robolab/Cleaner-v0"  # where the built-in cleaner policies drive
FOLLOWERS = ("exact", "boustrophedon")
# Simulated seconds a built-in policy may run: what 1000 straight tile moves (1.28 s each)
# take, the least time the tile cleaner's 1000-move limit (robolab/CleanerTiles-v0) allows.
# The followers stop earlier, when their walk ends.
BUILTIN_SECONDS = 1280.0
# A walk follower that cleans nothing new for this long is stuck. Measured (seed 0): on
# seed-room-wind the push tiles hold both followers between tiles (1, 4) and (2, 4) for good
# (at 41 % and 23 % coverage); on seed-room-a, seed-room-b and seed-office the longest
# stretch without new floor is 5.4 s (exact) and 23.75 s (boustrophedon, seed-office).
STALL_SECONDS = 60.0


@dataclass
class CleaningEpisode:
    """One cleaning episode: its trace (row 0 is the reset) and its metrics."""

    seed: int
    goal: float
    times: np.ndarray  # simulated clock, s
    coverage: np.ndarray  # fraction of the free floor cleaned
    collisions: np.ndarray  # contacts begun so far
    episode_return: float
    terminated: bool
    truncated: bool
    layout: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    room: Layout | None = None  # the room played (generated rooms differ by episode)

    @property
    def steps(self) -> int:
        """Env steps (moves for tile moves and macro-actions)."""
        return len(self.times) - 1

    @property
    def seconds(self) -> float:
        return float(self.times[-1])

    @property
    def final_coverage(self) -> float:
        return float(self.coverage[-1])

    @property
    def total_collisions(self) -> int:
        return int(self.collisions[-1])

    @property
    def time_to_goal(self) -> float | None:
        """The clock at the first step whose coverage reached the goal (None if none did)."""
        hit = np.flatnonzero(self.coverage >= self.goal)
        return None if hit.size == 0 else float(self.times[hit[0]])

    @property
    def reached_goal(self) -> bool:
        return self.time_to_goal is not None

    @property
    def collisions_per_minute(self) -> float | None:
        return None if self.seconds <= 0 else self.total_collisions / (self.seconds / 60.0)

    def metrics(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "coverage": self.final_coverage,
            "reached_goal": self.reached_goal,
            "time_to_goal": self.time_to_goal,
            "collisions": self.total_collisions,
            "collisions_per_minute": self.collisions_per_minute,
            "steps": self.steps,
            "seconds": self.seconds,
            "return": self.episode_return,
            "stalled": bool(self.extra.get("stalled", False)),
        }


def _raw_cleaner(env: gym.Env) -> CleanerEnv:
    raw = env.unwrapped
    if not isinstance(raw, CleanerEnv):
        raise ValueError(f"a cleaning episode needs a cleaner env, not {type(raw).__name__}")
    return raw


def run_episode(
    env: gym.Env,
    policy: Any,
    seed: int,
    *,
    goal: float | None = None,
    max_seconds: float | None = None,
    stall_seconds: float | None = None,
) -> CleaningEpisode:
    """One episode of ``policy`` (``obs -> action``) on a cleaner ``env`` from ``reset(seed)``.

    It ends when the env ends it, when a walk follower has finished its walk (it stands
    still from then on), once the clock reaches ``max_seconds``, or when coverage has not
    grown for ``stall_seconds`` (``extra["stalled"]``). ``goal`` defaults to the env's
    ``coverage_goal``.
    """
    raw = _raw_cleaner(env)
    goal = raw.coverage_goal if goal is None else check_number("goal", goal, 0, 1, low_open=True)
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    times, coverage, collisions = (
        [round(float(raw.data.time), 6)],
        [info["coverage"]],
        [info["collisions"]],
    )
    total, terminated, truncated, stalled = 0.0, False, False, False
    last_gain = times[0]
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        # a physics warning resets MuJoCo's data (and its clock): keep the last time
        # (rounded: the clock adds physics steps of 0.01 s and gathers float noise)
        now = times[-1] if "physics_warning" in info else round(float(raw.data.time), 6)
        times.append(now)
        coverage.append(float(info["coverage"]))
        collisions.append(int(info["collisions"]))
        if coverage[-1] > coverage[-2]:
            last_gain = now
        if terminated or truncated or getattr(policy, "finished", False):
            break
        stalled = stall_seconds is not None and now - last_gain >= stall_seconds
        if stalled or (max_seconds is not None and now >= max_seconds):
            truncated = True
            break
    return CleaningEpisode(
        seed=seed,
        goal=goal,
        times=np.asarray(times),
        coverage=np.asarray(coverage),
        collisions=np.asarray(collisions, dtype=int),
        episode_return=total,
        terminated=bool(terminated),
        truncated=bool(truncated),
        layout=raw.layout.name,
        extra={"stalled": stalled},
        room=raw.layout,
    )


def summarize(episodes: list[CleaningEpisode]) -> dict[str, Any]:
    """Means over episodes; time to goal over those that reached it (None if none did)."""
    if not episodes:
        raise ValueError("no episodes to summarize")
    reached = [e.time_to_goal for e in episodes if e.time_to_goal is not None]
    per_minute = [e.collisions_per_minute for e in episodes if e.collisions_per_minute is not None]
    returns = [e.episode_return for e in episodes]
    return {
        "episodes": len(episodes),
        "coverage_goal": episodes[0].goal,
        "mean_coverage": float(np.mean([e.final_coverage for e in episodes])),
        "min_coverage": float(np.min([e.final_coverage for e in episodes])),
        "reached_fraction": len(reached) / len(episodes),
        "mean_time_to_goal": float(np.mean(reached)) if reached else None,
        "mean_collisions_per_minute": float(np.mean(per_minute)) if per_minute else None,
        "mean_collisions": float(np.mean([e.total_collisions for e in episodes])),
        "mean_steps": float(np.mean([e.steps for e in episodes])),
        "mean_seconds": float(np.mean([e.seconds for e in episodes])),
        # as `robolab evaluate` without --layout reports them
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean([e.steps for e in episodes])),
        "success_rate": float(np.mean([e.terminated for e in episodes])),
        "stalled_fraction": float(np.mean([bool(e.extra.get("stalled")) for e in episodes])),
    }


# -- which envs and policies a layout can be swapped for ------------------------------------
def is_cleaner_env(env_id: str) -> bool:
    """Whether a registered id is a cleaner (:class:`CleanerEnv` or a subclass)."""
    from gymnasium.envs.registration import load_env_creator

    if env_id not in gym.registry:
        return False
    entry = gym.registry[env_id].entry_point
    creator = load_env_creator(entry) if isinstance(entry, str) else entry
    return isinstance(creator, type) and issubclass(creator, CleanerEnv)


# -- the followers ---------------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def _follower(name: str, layout: Layout, goal: float) -> tuple[gym.Env, Any]:
    env = gym.make(BUILTIN_ENV, layout=layout, coverage_goal=goal, max_episode_steps=10**9)
    return env, builtin_policy(name, env, seed=0)


@functools.lru_cache(maxsize=1024)
def follower_episode(name: str, layout: Layout, seed: int, goal: float = 0.95) -> CleaningEpisode:
    """The ``exact`` or ``boustrophedon`` follower's episode on ``layout`` in
    ``robolab/Cleaner-v0`` from ``reset(seed)`` (cached: one run per process)."""
    if name not in FOLLOWERS:
        raise ValueError(f"the followers are {', '.join(FOLLOWERS)}, not {name!r}")
    env, policy = _follower(name, layout, goal)
    return run_episode(env, policy, seed, max_seconds=BUILTIN_SECONDS, stall_seconds=STALL_SECONDS)


def episode_limits(policy: str | None, max_steps: int | None = None) -> dict[str, Any]:
    """How a cleaning episode of a policy ends besides the env's own end: a built-in
    (``policy`` its name) runs for at most ``BUILTIN_SECONDS`` of simulated time unless given
    ``max_steps``, and a walk follower is stopped once stuck (``STALL_SECONDS``); a trained
    policy, None here, ends by its env's step limit alone."""
    builtin = policy in BUILTIN_POLICIES
    return {
        "max_seconds": BUILTIN_SECONDS if builtin and max_steps is None else None,
        "stall_seconds": STALL_SECONDS if policy in FOLLOWERS else None,
    }


def clean(
    env: gym.Env,
    policy: Any,
    episodes: int,
    seed: int = 0,
    *,
    builtin: str | None = None,
    max_steps: int | None = None,
    followers: bool = True,
    keep_episodes: bool = False,
    max_seconds: float | None = None,
) -> dict[str, Any]:
    """Mean cleaning metrics of ``policy`` in the cleaner ``env`` over episodes ``seed ..
    seed+N-1``, and its mean time to the goal over the followers' on the same rooms and seeds.

    ``builtin`` names the built-in policy being evaluated (it sets the episodes' limits:
    :func:`episode_limits`). ``time_over_exact`` and ``time_over_boustrophedon`` are None
    when the policy never reached the goal or a follower missed it on any seed (``notes``
    says which). ``keep_episodes`` adds the :class:`CleaningEpisode` objects (traces) under
    ``"episode_objects"``. ``max_seconds`` ends every episode at that simulated time.
    """
    episodes = int(check_number("episodes", episodes, 1, integer=True))
    limits = episode_limits(builtin, max_steps)
    if max_seconds is not None:
        limits["max_seconds"] = max_seconds
    played = [run_episode(env, policy, seed + i, **limits) for i in range(episodes)]
    rooms = sorted({e.layout for e in played})
    result: dict[str, Any] = {
        "layout": rooms[0] if len(rooms) == 1 else ", ".join(rooms),
        "seed": seed,
        **summarize(played),
    }
    notes: list[str] = []
    if followers:
        goal = played[0].goal
        reference = {}
        for name in FOLLOWERS:
            ref = summarize([follower_episode(name, e.room, e.seed, goal) for e in played])
            reference[name] = {
                k: ref[k]
                for k in (
                    "mean_coverage",
                    "reached_fraction",
                    "mean_time_to_goal",
                    "mean_seconds",
                    "stalled_fraction",
                )
            } | {"mean_collisions_per_minute": ref["mean_collisions_per_minute"]}
            ratio = None
            if ref["reached_fraction"] < 1:
                stuck = ref["stalled_fraction"]
                why = f" (stuck, cleaning nothing for {STALL_SECONDS:g} s, in {100 * stuck:.0f}%)"
                notes.append(
                    f"the {name} follower reached {100 * goal:g}% coverage in "
                    f"{100 * ref['reached_fraction']:.0f}% of the episodes"
                    f"{why if stuck else ''}: no ratio against it"
                )
            elif result["mean_time_to_goal"] is not None:
                ratio = result["mean_time_to_goal"] / ref["mean_time_to_goal"]
            result[f"time_over_{name}"] = ratio
        if result["mean_time_to_goal"] is None:
            notes.append(f"the policy never reached {100 * goal:g}% coverage: no time ratios")
        elif result["reached_fraction"] < 1:
            notes.append(
                f"the policy reached {100 * goal:g}% coverage in "
                f"{100 * result['reached_fraction']:.0f}% of the episodes: its time to the goal "
                "and the ratios are over those"
            )
        result["followers"] = reference
    result["notes"] = notes
    result["episode_metrics"] = [e.metrics() for e in played]
    if keep_episodes:
        result["episode_objects"] = played
    return result


def cleaning_env_kwargs(builtin: str | None, max_steps: int | None = None) -> dict[str, Any]:
    """The env arguments of a cleaning evaluation: a built-in policy has no step limit (its
    episode ends by :func:`episode_limits`) unless ``max_steps``; a run keeps its own unless
    ``max_steps`` is given."""
    if max_steps is not None:
        return {"max_episode_steps": max_steps}
    return {"max_episode_steps": 10**9} if builtin in BUILTIN_POLICIES else {}


def evaluate_cleaning(
    policy: str | Path,
    layout: str | Path | Layout,
    episodes: int = 10,
    seed: int = 0,
    *,
    env_id: str | None = None,
    which: str = "best",
    max_steps: int | None = None,
    followers: bool = True,
    keep_episodes: bool = False,
    max_seconds: float | None = None,
    trust_pickles: bool = False,
    deterministic: bool | None = None,
    **make_kwargs: Any,
) -> dict[str, Any]:
    """:func:`clean` of any policy (:func:`robolab.training.policies.resolve`: a run, a shipped
    or built-in policy) on ``layout``, which is anything
    :func:`robolab.generate.load_layout` takes (``random-WxH`` is drawn from ``seed``;
    ``random-WxH@SEED`` is that room); ``make_kwargs`` go to the policy's env (e.g.
    ``coverage_goal``; the followers take its goal); ``deterministic`` a deep run's most likely
    action (True) or a sample (False) instead of its own setting."""
    from robolab.training.policies import resolve

    resolved = resolve(
        policy,
        env_id,
        layout=layout,
        which=which,
        trust_pickles=trust_pickles,
        seed=seed,
        deterministic=deterministic,
    )
    if not is_cleaner_env(resolved.env_id):
        raise ValueError(
            f"--layout evaluates and renders the cleaner envs; {resolved.env_id} is not one: "
            "drop --layout"
        )
    builtin = resolved.spec if resolved.kind == "builtin" else None
    env = resolved.make_env(**cleaning_env_kwargs(builtin, max_steps), **make_kwargs)
    try:
        act = resolved.make_policy(env, seed)
        result = clean(
            env,
            act,
            episodes,
            seed,
            builtin=builtin,
            max_steps=max_steps,
            followers=followers,
            keep_episodes=keep_episodes,
            max_seconds=max_seconds,
        )
    finally:
        env.close()
    return {**resolved.describe(), **result}


def _fixed(value: float | None, digits: int, unit: str = "") -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def format_cleaning(result: dict[str, Any]) -> str:
    """The small table ``robolab evaluate --layout`` prints."""
    n = result["episodes"]
    lines = [
        f"{result['policy']} on {result['env']}, layout {result['layout']}, {n} episodes "
        f"(seeds {result['seed']}..{result['seed'] + n - 1}), goal "
        f"{100 * result['coverage_goal']:g}% coverage",
        f"{'':<22}{'coverage':>9}{'reached':>9}{'time to goal':>14}{'collisions/min':>16}",
    ]
    rows = [("policy", result)] + [
        (f"{name} follower", ref) for name, ref in result.get("followers", {}).items()
    ]
    for label, row in rows:
        lines.append(
            f"{label:<22}{row['mean_coverage']:>9.3f}{100 * row['reached_fraction']:>8.0f}%"
            f"{_fixed(row['mean_time_to_goal'], 1, ' s'):>14}"
            f"{_fixed(row['mean_collisions_per_minute'], 2):>16}"
        )
    if "followers" in result:
        ratios = ", ".join(
            f"{_fixed(result[f'time_over_{name}'], 2, 'x')} the {name} follower"
            for name in result["followers"]
        )
        lines.append(f"time to goal: {ratios}")
    lines.extend(f"note: {note}" for note in result.get("notes", []))
    return "\n".join(lines)


def plot_coverage(
    panels: dict[str, dict[str, list[CleaningEpisode]]], path: str | Path, title: str = ""
) -> Path:
    """Coverage against simulated time: one panel per key of ``panels`` (e.g. a layout), in
    it one colour per label and one line per episode; written atomically as a PNG
    (matplotlib's Figure API)."""
    import io

    from matplotlib.figure import Figure

    from robolab.fileio import atomic_write_bytes

    fig = Figure(figsize=(6 * max(1, len(panels)), 4), dpi=110, layout="constrained")
    colours = ("#08519c", "#e6550d", "#31a354", "#756bb1", "#636363", "#d6616b")
    axes = fig.subplots(1, max(1, len(panels)), squeeze=False)[0]
    for ax, (panel, curves) in zip(axes, panels.items(), strict=False):
        goal = None
        for (label, episodes), colour in zip(curves.items(), colours * 4, strict=False):
            for i, e in enumerate(episodes):
                goal = e.goal
                ax.plot(
                    e.times,
                    e.coverage,
                    color=colour,
                    lw=1.2,
                    alpha=0.8,
                    label=label if i == 0 else None,
                )
        if goal is not None:
            ax.axhline(goal, color="k", lw=0.6, ls="--", label=f"goal {100 * goal:g}%")
        ax.set_xlabel("simulated time (s)")
        ax.set_ylabel("coverage (fraction of free floor)")
        ax.set_ylim(0, 1.02)
        ax.set_title(panel)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(title)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buffer.getvalue())
    return path
