"""Cleaner and GridRoom: step speed, coverage planners, and the physical baselines.

One JSON object per measurement (stdout and ``benchmarks/results/cleaner.jsonl``), all
measured in this one process:

* ``cleaner_steps``: steps/s and CPU us/step of ``robolab/Cleaner-v0`` and
  ``robolab/CleanerMaps-v0`` under random actions, next to the bare physics (``mj_step(nstep=frame_skip)`` with the same
  controls) and the ratio;
* ``cleaner_side_by_side``: CPU us/step of ``Cleaner-v0`` and ``CleanerMaps-v0`` (random wheel
  speeds) and of ``CleanerTiles-v0`` (random tile moves, in MuJoCo) in this checkout and in an
  older commit's code (``--baseline``, default ``a1c5be7``: the 5 ms physics with cylinder
  wheels; ``--tiles-baseline``, default ``4c6db17``: the first commit with tile moves), both loaded in
  this one process (the old ``robolab`` package is extracted with ``git archive`` under
  another name) and timed in interleaved rounds on the same actions, with the ratio;
* ``gridroom_steps``: steps/s of ``gymnasium.make("robolab/GridRoom-v0")`` under random actions;
* ``planner``: per built-in layout, the exact minimum covering walk (moves, proof, seconds)
  and the boustrophedon walk's moves and its ratio to the optimum;
* ``baseline``: on ``seed-room-a`` and ``seed-office``, the boustrophedon follower, the
  exact-walk follower and random bounce driving the MuJoCo cleaner: coverage reached and
  simulated time to the coverage goal (0.95), and the ratio of each to the exact follower;
  the exact follower's also against its time on the 5 ms physics with cylinder wheels of
  ``a1c5be7`` (``EXACT_ON_5MS_PHYSICS``), which the 10 ms physics must keep within 2 %;
* ``odometry_fit`` (``--only odometry-fit``): the slip terms of
  ``robolab.estimation.odometry.OdometryNoise`` fitted along seed-room-a's exact walk
  (:func:`robolab.estimation.odometry_fit.fit_odometry_noise`), the numbers its docstring quotes.

Run: ``python benchmarks/cleaner.py`` (or ``make bench``); ``--only side-by-side`` for the
speed against ``a1c5be7``, ``--only followers`` for the exact follower's times alone.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import mujoco
from _record import add_arguments, record

import robolab  # noqa: F401  (registers the ids)
from robolab import planning
from robolab.controllers import TileWalkFollower, builtin_policy
from robolab.layouts import BUILTIN, get_layout

EPISODE_LIMITS = {"seed-room-a": 3000, "seed-office": 12000}  # control steps of 0.05 s
# The exact follower's simulated seconds to 95 % at commit a1c5be7 (timestep 5 ms x 10,
# cylinder wheels): the 10 ms physics with sphere wheels must keep them within 2 %.
EXACT_ON_5MS_PHYSICS = {"seed-room-a": 53.1, "seed-office": 239.2}
# The exact walk's MILP under a wall-clock limit: seed-office's proof takes 0.4 s on an idle
# machine and can take longer than builtin_policy's 60 s on a loaded one; the walk does not
# depend on the limit.
PLAN_SECONDS = 1800.0


def _seconds_per_step(env: gym.Env, actions: list, seed: int, clock=time.perf_counter) -> float:
    """Seconds per step of ``env`` playing ``actions`` from ``reset(seed)``, by ``clock``
    (``time.process_time``: CPU time, fairer than wall time on a shared machine)."""
    env.reset(seed=seed)
    start = clock()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return (clock() - start) / len(actions)


def _random_steps_per_second(env: gym.Env, steps: int, seed: int) -> tuple[float, list]:
    """Steps per second of ``env`` under ``steps`` seeded random actions (and the actions)."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    return 1.0 / _seconds_per_step(env, actions, seed), actions


def _cpu_us_per_step(env: gym.Env, actions: list, seed: int) -> float:
    """CPU microseconds per step."""
    return _seconds_per_step(env, actions, seed, time.process_time) * 1e6


def bench_cleaner_steps(steps: int, seed: int) -> None:
    for env_id in ("robolab/Cleaner-v0", "robolab/CleanerMaps-v0"):
        _bench_cleaner_steps(env_id, steps, seed)


def _bench_cleaner_steps(env_id: str, steps: int, seed: int) -> None:
    env = gym.make(env_id)
    env_rate, actions = _random_steps_per_second(env, steps, seed)
    cpu_us = _cpu_us_per_step(env, actions, seed)
    raw = env.unwrapped
    model, data = raw.model, raw.data
    raw.reset(seed=seed)
    scale = raw.max_wheel_speed
    start = time.perf_counter()
    for a in actions:
        data.ctrl[:] = a * scale
        mujoco.mj_step(model, data, nstep=raw.frame_skip)
    bare_rate = steps / (time.perf_counter() - start)
    record(
        "cleaner",
        measurement="cleaner_steps",
        env=env_id,
        layout="seed-room-a",
        steps=steps,
        steps_per_second=round(env_rate),
        cpu_us_per_step=round(cpu_us, 1),
        bare_physics_steps_per_second=round(bare_rate),
        env_cost_over_bare_physics=round(bare_rate / env_rate, 3),
        simulated_seconds_per_wall_second=round(env_rate * raw.dt, 1),
    )


REPO = Path(__file__).resolve().parent.parent


def _import_baseline(ref: str, into: Path):
    """The ``robolab`` package of commit ``ref`` as a package of another name (its absolute
    imports rewritten), so that it and this checkout's run side by side in one process."""
    name = "robolab_" + "".join(ch for ch in ref if ch.isalnum())
    root = into / name
    if name not in sys.modules:
        archive = subprocess.run(
            ["git", "-C", str(REPO), "archive", ref, "robolab", "models"],
            check=True,
            capture_output=True,
        ).stdout
        tree = root / "tree"
        tree.mkdir(parents=True)
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        (tree / "robolab").rename(tree / name)
        for source in (tree / name).rglob("*.py"):
            text = source.read_text()
            text = text.replace("from robolab.", f"from {name}.").replace(
                "from robolab import", f"from {name} import"
            )
            text = text.replace("import robolab\n", f"import {name}\n")
            source.write_text(text)
        sys.path.insert(0, str(tree))
    return importlib.import_module(name)


# What each side-by-side env is: the module path under the package, the class, its kwargs.
_SIDE_BY_SIDE = {
    "robolab/Cleaner-v0": ("envs.cleaner", "CleanerEnv", {"action_type": "continuous"}),
    "robolab/CleanerMaps-v0": ("envs.cleaner_maps", "CleanerMapsEnv", {}),
    "robolab/CleanerTiles-v0": ("envs.cleaner_maps", "CleanerMapsEnv", {"action_type": "tiles"}),
}


def _cpu_us(env, actions: list, seed: int) -> float:
    env.reset(seed=seed)
    start = time.process_time()
    for a in actions:
        _, _, terminated, _, _ = env.step(a)
        if terminated:
            env.reset()
    return (time.process_time() - start) / len(actions) * 1e6


def bench_side_by_side(
    steps: int, tile_moves: int, rounds: int, seed: int, baseline: str, tiles_baseline: str
) -> None:
    import robolab as current

    with tempfile.TemporaryDirectory(prefix="robolab-baseline-") as tmp:
        for env_id, (module, cls, kwargs) in _SIDE_BY_SIDE.items():
            tiles = kwargs.get("action_type") == "tiles"
            ref = tiles_baseline if tiles else baseline
            n = tile_moves if tiles else steps
            old_pkg = _import_baseline(ref, Path(tmp))
            envs = {
                side: getattr(importlib.import_module(f"{pkg.__name__}.{module}"), cls)(**kwargs)
                for side, pkg in (("baseline", old_pkg), ("this", current))
            }
            space = envs["this"].action_space
            space.seed(seed)
            actions = [space.sample() for _ in range(n)]
            times: dict[str, list[float]] = {side: [] for side in envs}
            for r in range(rounds):
                # Interleaved, and the order alternates, so load drifts hit both sides alike.
                order = ("baseline", "this") if r % 2 == 0 else ("this", "baseline")
                for side in order:
                    times[side].append(_cpu_us(envs[side], actions, seed))
            old, new = (statistics.median(times[s]) for s in ("baseline", "this"))
            unit = "move" if tiles else "step"
            record(
                "cleaner",
                measurement="cleaner_side_by_side",
                env=env_id,
                layout="seed-room-a",
                baseline=ref,
                steps=n,
                rounds=rounds,
                **{
                    f"baseline_cpu_us_per_{unit}": round(old, 1),
                    f"cpu_us_per_{unit}": round(new, 1),
                    f"baseline_{unit}s_per_cpu_second": round(1e6 / old, 1),
                    f"{unit}s_per_cpu_second": round(1e6 / new, 1),
                    "speedup": round(old / new, 3),
                    "rounds_cpu_us": {s: [round(t, 1) for t in ts] for s, ts in times.items()},
                },
            )
            for env in envs.values():
                env.close()


def bench_gridroom_steps(steps: int, seed: int) -> None:
    for observation in ("position", "neighbours"):
        env = gym.make("robolab/GridRoom-v0", observation=observation)
        rate, _ = _random_steps_per_second(env, steps, seed)
        record(
            "cleaner",
            measurement="gridroom_steps",
            env="robolab/GridRoom-v0",
            observation=observation,
            steps=steps,
            steps_per_second=round(rate),
        )


def bench_planner() -> None:
    for name in BUILTIN:
        layout = get_layout(name)
        calm = layout.without_push_tiles()
        exact = planning.exact_coverage(calm)
        sweep = planning.boustrophedon(calm)
        record(
            "cleaner",
            measurement="planner",
            layout=name,
            push_tiles_removed=layout.has_push_tiles,
            free_tiles=len(layout.free_tiles),
            optimum_moves=exact.moves,
            proven_optimal=exact.optimal and exact.lower_bound == exact.moves,
            lower_bound=exact.lower_bound,
            exact_seconds=round(exact.seconds, 4),
            boustrophedon_moves=sweep.moves,
            boustrophedon_over_optimum=round(sweep.moves / exact.moves, 3),
        )


def _policy(name: str, env: gym.Env, seed: int):
    """``builtin_policy(name)``, but the exact walk solved with a limit a loaded machine meets."""
    if name == "exact":
        walk = planning.exact_coverage(env.unwrapped.layout.without_push_tiles(), PLAN_SECONDS)
        return TileWalkFollower(env, walk.tiles)
    return builtin_policy(name, env, seed=seed)


def _drive(layout: str, policy_name: str, seed: int) -> dict:
    limit = EPISODE_LIMITS[layout]
    env = gym.make("robolab/Cleaner-v0", layout=layout, max_episode_steps=limit)
    policy = _policy(policy_name, env, seed)
    obs, _ = env.reset(seed=seed)
    steps, terminated, truncated, info = 0, False, False, {}
    start = time.perf_counter()
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        if getattr(policy, "finished", False) and not terminated:
            break  # the walk is done and the goal was not reached: it never will be
    return {
        "coverage": round(info["coverage"], 4),
        "reached_goal": bool(terminated),
        "control_steps": steps,
        "simulated_seconds": round(steps * env.unwrapped.dt, 2),
        "collisions": info["collisions"],
        "distance_m": round(info["distance"], 2),
        "wall_seconds": round(time.perf_counter() - start, 2),
    }


def bench_baselines(
    seed: int,
    policies: tuple[str, ...] = ("exact", "boustrophedon", "bounce"),
    layouts: tuple[str, ...] = tuple(EPISODE_LIMITS),
) -> None:
    for layout in layouts:
        results = {name: _drive(layout, name, seed) for name in policies}
        reference = results["exact"]["simulated_seconds"]
        for name, result in results.items():
            extra = {}
            if name == "exact":
                before = EXACT_ON_5MS_PHYSICS[layout]
                extra = {
                    "seconds_on_5ms_physics": before,
                    "time_over_5ms_physics": round(result["simulated_seconds"] / before, 4),
                }
            record(
                "cleaner",
                measurement="baseline",
                layout=layout,
                policy=name,
                coverage_goal=0.95,
                episode_limit_steps=EPISODE_LIMITS[layout],
                time_over_exact=round(result["simulated_seconds"] / reference, 3)
                if result["reached_goal"]
                else None,
                **result,
                **extra,
            )


def bench_tile_clock(moves: int, seed: int) -> None:
    """What tile moves take in MuJoCo, by move (0 forward, 1 left, 2 right, 3 back) and
    outcome: the numbers behind ``_KINEMATIC_MOVE_S`` / ``_BUMP_S`` (empty-10x10, random
    moves) and ``_REFUSE_S`` (seed-room-a's entrance, every move out of it)."""
    import numpy as np

    from robolab.envs.cleaner import CleanerEnv

    def timed(env, move: int) -> tuple[str, float]:
        t0, tile, bumps = env.data.time, env.move_tile, env._collisions
        _, _, terminated, truncated, _ = env.step(move)
        seconds = env.data.time - t0
        if terminated or truncated:
            env.reset()
        if env.move_tile != tile:
            return "move", seconds
        return ("bump" if env._collisions > bumps else "refuse"), seconds

    samples: dict[tuple[str, int], list[float]] = {}
    env = CleanerEnv(layout="empty-10x10", action_type="tiles", sensor_noise=0.0, coverage_goal=1.0)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(moves):
        move = int(rng.integers(4))
        outcome, seconds = timed(env, move)
        samples.setdefault((outcome, move), []).append(seconds)
    env.close()
    # Refused: from seed-room-a's entrance facing in, the move back (out) after a move in
    # that points the robot at the entrance from each side.
    env = CleanerEnv(layout="seed-room-a", action_type="tiles", sensor_noise=0.0)
    for move in range(4):
        for j in range(5):
            env.reset(seed=seed + j)
            outcome, seconds = timed(env, move)
            if outcome == "refuse":
                samples.setdefault(("refuse", move), []).append(seconds)
    env.close()
    for (outcome, move), values in sorted(samples.items()):
        record(
            "cleaner",
            measurement="tile_clock",
            outcome=outcome,
            move=move,
            count=len(values),
            mean_seconds=round(statistics.mean(values), 3),
            sd_seconds=round(statistics.stdev(values), 3) if len(values) > 1 else 0.0,
        )


def bench_odometry_fit(seed: int) -> None:
    from robolab.estimation.odometry_fit import fit_odometry_noise

    fit = fit_odometry_noise("seed-room-a", steps=1000, runs=3, seed=seed)
    record("cleaner", measurement="odometry_fit", layout="seed-room-a", **fit.as_dict())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="steps per speed measurement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--layouts",
        default=",".join(EPISODE_LIMITS),
        help="baselines / followers: layouts (of " + ", ".join(EPISODE_LIMITS) + ")",
    )
    parser.add_argument(
        "--baseline", default="a1c5be7", help="commit whose v0/v1 code is timed side by side"
    )
    parser.add_argument(
        "--tiles-baseline", default="4c6db17", help="commit whose tile moves are timed side by side"
    )
    parser.add_argument("--rounds", type=int, default=4, help="interleaved side-by-side rounds")
    parser.add_argument("--tile-moves", type=int, default=100, help="moves per side-by-side round")
    parser.add_argument(
        "--tile-clock-moves", type=int, default=900, help="random moves timed by --only tile-clock"
    )
    parser.add_argument(
        "--only",
        choices=("side-by-side", "baselines", "followers", "odometry-fit", "tile-clock"),
        help="run one part only: the side-by-side speed, the followers' times (all three, "
        "or the exact one), or the odometry noise fit",
    )
    add_arguments(parser)
    args = parser.parse_args()
    layouts = tuple(args.layouts.split(","))
    if unknown := [name for name in layouts if name not in EPISODE_LIMITS]:
        parser.error(f"--layouts: unknown {unknown}; choose from {', '.join(EPISODE_LIMITS)}")
    if args.only in (None, "side-by-side"):
        bench_side_by_side(
            args.steps // 4,
            args.tile_moves,
            args.rounds,
            args.seed,
            args.baseline,
            args.tiles_baseline,
        )
    if args.only == "side-by-side":
        return
    if args.only == "baselines":
        bench_baselines(args.seed, layouts=layouts)
        return
    if args.only == "followers":
        bench_baselines(args.seed, ("exact",), layouts)
        return
    if args.only == "odometry-fit":
        bench_odometry_fit(args.seed)
        return
    if args.only == "tile-clock":
        bench_tile_clock(args.tile_clock_moves, args.seed)
        return
    bench_cleaner_steps(args.steps, args.seed)
    bench_gridroom_steps(args.steps * 5, args.seed)
    bench_planner()
    bench_baselines(args.seed, layouts=layouts)


if __name__ == "__main__":
    main()
