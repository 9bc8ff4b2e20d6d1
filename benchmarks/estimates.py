"""Learning and acting from estimates, not the truth, one JSON object per measurement (stdout
and ``benchmarks/results/estimates.jsonl``), all in this process.

* ``cartpole_observe``: per observation mode and seed, what a user gets from
  ``robolab train --env robolab/CartPole-v0 --algo q-learning --episodes E --seed S
  env_wrapper=robolab.estimation.observe:<Wrapper>`` followed by ``robolab evaluate RUN --episodes
  N`` (through ``robolab.cli.main`` itself, so the run's best policy is evaluated in the
  same observation mode it was trained in): ``raw`` (``RawObservation``: the encoder
  readings with finite-difference velocities), ``kf`` (``KalmanObservation``: the Kalman
  filter's estimate from the same readings) and ``true`` (no wrapper: the simulator's
  state, for reference). The settings are the Training guide's (tabular.yaml) but for
  ``episodes``. A ``cartpole_observe_summary`` line per mode follows (the mean and the
  per-seed greedy returns). ``--only cartpole``.
* ``cleaner_pose_source`` (``--only cleaner``): on each layout, a policy (``--policy``: a built-in such as
  ``exact``, the follower of the exact minimum covering walk, which steers from the pose in
  its observation; or a run directory, whose env is then wrapped the same way) driven with
  the pose from ``true``, ``ekf`` and ``dead-reckoning``
  (:class:`robolab.estimation.observe.CleanerPoseEstimate`), ``coverage_goal=1`` so the episode
  runs until the walk ends or the time limit (``--max-steps``; the registered 3000 steps
  of 0.05 s end the exact walk of seed-office before it is done): coverage at the end,
  seconds to 95 % coverage (None if never), pose RMSE (position m, heading rad) over the
  episode, final position error, collisions.
* ``tiles_pose_source`` (``--only tiles``): the tile cleaner (``robolab/CleanerTiles-v0``, MuJoCo) acting on its own pose
  estimate (:class:`robolab.estimation.observe.TilePoseEstimate`: the localiser runs every control
  step, the tile moves steer by it, the robot's coverage map and maps are its own) with
  ``pose_source`` ``true``, ``ekf``, ``dead-reckoning`` and ``pf`` on each layout
  (``--sources`` to choose). The particle filter is not told the start (it starts from the
  uniform belief over the free floor and finds the robot itself); the others are. The policy is
  ``--tiles-policy``: a run directory (its best policy, its env config with the layout
  replaced; the episode ends at the run's coverage goal or its time limit), or by default
  ``exact``, the exact minimum covering walk driven as tile moves (:class:`WalkMoves`,
  ``coverage_goal=1`` so it runs to the end of the walk). Per layout and source: coverage at
  the end (true, and believed), simulated seconds to 95 % true coverage (None if never), the
  position error at the end of each move (mean, max, after the first move; m), collisions,
  moves. Every line is also appended to ``benchmarks/results/estimates.jsonl`` with the
  date, commit, machine and command (``benchmarks/_record.py``).

Run: ``python benchmarks/estimates.py`` (or ``make bench``); ``--only`` for one part;
``--episodes``, ``--seeds``, ``--eval-episodes``, ``--layouts`` to size it.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401
from robolab import planning
from robolab.cli import run_json
from robolab.controllers import BUILTIN_POLICIES, TileWalkFollower, builtin_policy
from robolab.estimation.observe import CleanerPoseEstimate, TilePoseEstimate
from robolab.layouts import Tile
from robolab.training.policies import load_policy

CARTPOLE_MODES = {
    "true": None,
    "raw": "robolab.estimation.observe:RawObservation",
    "kf": "robolab.estimation.observe:KalmanObservation",
}
POSE_SOURCES = ("true", "ekf", "dead-reckoning", "pf")
# The exact walk's MILP under a wall-clock limit: seed-office's proof takes 0.4 s on an idle
# machine and can take longer than builtin_policy's 60 s on a loaded one; the walk does not
# depend on the limit.
PLAN_SECONDS = 1800.0


def _emit(**measurement: object) -> None:
    record("estimates", **measurement)


def bench_cartpole(
    modes: list[str], seeds: int, episodes: int, eval_episodes: int, runs_root: Path
) -> None:
    for mode in modes:
        returns = []
        for seed in range(seeds):
            argv = ["train", "--env", "robolab/CartPole-v0", "--algo", "q-learning"]
            argv += ["--episodes", str(episodes), "--seed", str(seed), "--runs", str(runs_root)]
            if CARTPOLE_MODES[mode]:
                argv.append(f"env_wrapper={CARTPOLE_MODES[mode]}")
            t0 = time.perf_counter()
            summary = run_json(*argv)
            train_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            result = run_json("evaluate", summary["run"], "--episodes", str(eval_episodes))
            returns.append(result["mean_return"])
            _emit(
                measurement="cartpole_observe",
                observe=mode,
                seed=seed,
                episodes=episodes,
                eval_episodes=eval_episodes,
                mean_return=result["mean_return"],
                std_return=result["std_return"],
                train_timesteps=summary.get("timesteps"),
                train_seconds=round(train_s, 1),
                eval_seconds=round(time.perf_counter() - t0, 1),
            )
        _emit(
            measurement="cartpole_observe_summary",
            observe=mode,
            seeds=seeds,
            episodes=episodes,
            mean_return=float(np.mean(returns)),
            returns=returns,
        )


def run_cleaner(
    layout: str,
    source: str,
    policy_spec: str = "exact",
    seed: int = 0,
    max_steps: int | None = None,
) -> dict:
    """One episode of ``policy_spec`` on ``layout`` seeing the pose from ``source``
    (``max_steps``: the time limit, default the registered 3000 control steps)."""
    make = {"layout": layout, "coverage_goal": 1.0}
    if max_steps:
        make["max_episode_steps"] = max_steps
    if policy_spec in BUILTIN_POLICIES:
        base = gym.make("robolab/Cleaner-v0", **make)
        env = CleanerPoseEstimate(base, pose_source=source)
        if policy_spec == "exact":
            walk = planning.exact_coverage(base.unwrapped.layout.without_push_tiles(), PLAN_SECONDS)
            policy = TileWalkFollower(env, walk.tiles)
        else:
            policy = builtin_policy(policy_spec, env, seed=seed)
    else:
        base, policy = load_policy(policy_spec, **make)
        env = CleanerPoseEstimate(base, pose_source=source)
    dt = env.unwrapped.dt
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    errors, t95, steps = [], None, 0
    t0 = time.perf_counter()
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        if "estimate_error" in info:
            errors.append(info["estimate_error"])
        if t95 is None and info["coverage"] >= 0.95:
            t95 = steps * dt
        done = terminated or truncated or bool(getattr(policy, "finished", False))
    err = np.array(errors) if errors else None  # None: the true pose, nothing estimated
    return {
        "measurement": "cleaner_pose_source",
        "layout": layout,
        "pose_source": source,
        "policy": policy_spec,
        "seed": seed,
        "steps": steps,
        "walk_finished": bool(getattr(policy, "finished", False)),
        "coverage": round(float(info["coverage"]), 4),
        "seconds_to_95": None if t95 is None else round(t95, 2),
        "rmse_position": None
        if err is None
        else float(math.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2))),
        "rmse_heading": None if err is None else float(math.sqrt(np.mean(err[:, 2] ** 2))),
        "final_position_error": None if err is None else float(math.hypot(*err[-1, :2])),
        "collisions": int(info["collisions"]),
        "estimate_failed": info.get("estimate_failed"),
        "wall_seconds": round(time.perf_counter() - t0, 1),
    }


def bench_cleaner(
    layouts: list[str], policy: str, seeds: int, max_steps: int | None, sources: list[str]
) -> None:
    for layout in layouts:
        for source in sources:
            for seed in range(seeds):
                _emit(**run_cleaner(layout, source, policy, seed, max_steps))


# The cardinal heading (0 east, 1 north, 2 west, 3 south) of a (d_row, d_col) step, and the
# tile move (robolab.envs.cleaner.TILE_MOVES) that turns by a number of quarter turns left.
_CARDINAL = {(0, 1): 0, (-1, 0): 1, (0, -1): 2, (1, 0): 3}
_MOVE_OF_TURN = {0: 0, 1: 1, 2: 3, 3: 2}  # forward, left, back, right


class WalkMoves:
    """The tile cleaner's policy along a walk of tiles (the exact minimum covering walk).

    Closed loop on the robot's own book-keeping (``move_tile``, ``move_heading``: where its
    moves took it, as it believes): the move towards the walk's next tile, again if a move
    was blocked (three tries, then that tile is skipped); off the walk (pushed), the first
    step of a shortest path back to it. ``finished`` once the walk's last tile is reached.
    """

    def __init__(self, env: gym.Env, tiles: list[Tile]) -> None:
        self.raw = env.unwrapped
        self.tiles = [tuple(t) for t in tiles]
        self.reset()

    def reset(self) -> None:
        self.i = 0  # the walk's tile the robot is on
        self.tries = 0
        self.finished = len(self.tiles) < 2

    def _step_towards(self, here: Tile, goal: Tile) -> Tile:
        if abs(here[0] - goal[0]) + abs(here[1] - goal[1]) == 1:
            return goal
        distances = self.raw.layout.distances_from(goal)
        return min(self.raw.layout.neighbours(here), key=lambda t: distances.get(t, 10**9))

    def __call__(self, obs: object) -> int:
        here = self.raw.move_tile
        while self.i + 1 < len(self.tiles) and here == self.tiles[self.i + 1]:
            self.i += 1
            self.tries = 0
        if self.i + 1 >= len(self.tiles):
            self.finished = True
            return 0
        self.tries += 1
        if self.tries > 3:  # blocked three times: skip that tile
            self.i += 1
            self.tries = 0
            return self(obs)
        nxt = self._step_towards(here, self.tiles[self.i + 1])
        heading = _CARDINAL[(nxt[0] - here[0], nxt[1] - here[1])]
        return _MOVE_OF_TURN[(heading - self.raw.move_heading) % 4]


def run_tiles(
    layout: str,
    source: str,
    policy_spec: str | None = None,
    seed: int = 0,
    max_moves: int | None = None,
) -> dict:
    """One episode of the tile cleaner on ``layout`` acting on the pose from ``source``
    (``max_moves``: the time limit, default the registered 1000 moves)."""
    make: dict = {"layout": layout}
    if max_moves:
        make["max_episode_steps"] = max_moves
    if policy_spec is None or policy_spec == "exact":
        base = gym.make("robolab/CleanerTiles-v0", coverage_goal=1.0, **make)
        env = TilePoseEstimate(base, pose_source=source)
        tiles = planning.exact_coverage(env.unwrapped.layout.without_push_tiles()).tiles
        policy = WalkMoves(env, tiles)
    else:
        base, policy = load_policy(policy_spec, **make)
        env = TilePoseEstimate(base, pose_source=source)
    raw = env.unwrapped
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    errors, t95, moves, done = [], None, 0, False
    t0 = time.perf_counter()
    while not done:
        action = policy(obs)
        if getattr(policy, "finished", False):
            break
        obs, _, terminated, truncated, info = env.step(action)
        moves += 1
        errors.append(info["position_error"])
        if t95 is None and info["coverage"] >= 0.95:
            t95 = float(raw.data.time)
        done = terminated or truncated
    return {
        "measurement": "tiles_pose_source",
        "layout": layout,
        "pose_source": source,
        "policy": policy_spec or "exact",
        "seed": seed,
        "moves": moves,
        "walk_finished": bool(getattr(policy, "finished", False)),
        "coverage": round(float(info["coverage"]), 4),
        "coverage_believed": round(float(info.get("coverage_believed", info["coverage"])), 4),
        "seconds_to_95": None if t95 is None else round(t95, 2),
        "simulated_seconds": round(float(raw.data.time), 2),
        "position_error_mean": float(np.mean(errors)) if errors else 0.0,
        "position_error_max": float(np.max(errors)) if errors else 0.0,
        "position_error_first_move": float(errors[0]) if errors else 0.0,
        "collisions": int(info["collisions"]),
        "estimate_failed": info.get("estimate_failed"),
        "wall_seconds": round(time.perf_counter() - t0, 1),
    }


def bench_tiles(
    layouts: list[str],
    policy: str | None,
    seeds: int,
    max_moves: int | None = None,
    sources: tuple[str, ...] = POSE_SOURCES,
) -> None:
    for layout in layouts:
        for source in sources:
            for seed in range(seeds):
                _emit(**run_tiles(layout, source, policy, seed, max_moves))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("cartpole", "cleaner", "tiles"), default=None)
    parser.add_argument("--seeds", type=int, default=3, help="cart-pole training seeds 0..n-1")
    parser.add_argument("--episodes", type=int, default=1000, help="cart-pole training episodes")
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--modes", default="raw,kf,true", help="cart-pole observation modes")
    parser.add_argument("--layouts", default="seed-room-a,seed-office")
    parser.add_argument("--policy", default="exact", help="cleaner policy: built-in or run dir")
    parser.add_argument("--cleaner-seeds", type=int, default=1)
    parser.add_argument("--max-steps", type=int, default=None, help="cleaner time limit (steps)")
    parser.add_argument("--runs", default=None, help="keep the cart-pole runs here")
    parser.add_argument(
        "--tiles-policy",
        default=None,
        help="tile cleaner policy: a run directory, or (default) the exact walk as tile moves",
    )
    parser.add_argument(
        "--tiles-max-moves", type=int, default=None, help="tile cleaner time limit (moves)"
    )
    parser.add_argument(
        "--sources",
        default=",".join(POSE_SOURCES),
        help="cleaner pose sources (pf starts knowing nothing of the start; the rest are told)",
    )
    add_arguments(parser)
    args = parser.parse_args()
    sources = args.sources.split(",")
    if args.only in (None, "tiles"):
        import torch

        torch.set_num_threads(1)
        bench_tiles(
            args.layouts.split(","),
            args.tiles_policy,
            args.cleaner_seeds,
            args.tiles_max_moves,
            sources,
        )
    if args.only in (None, "cleaner"):
        bench_cleaner(
            args.layouts.split(","), args.policy, args.cleaner_seeds, args.max_steps, sources
        )
    if args.only in (None, "cartpole"):
        modes = args.modes.split(",")
        unknown = [m for m in modes if m not in CARTPOLE_MODES]
        if unknown:
            parser.error(f"unknown modes {unknown}; choose from {', '.join(CARTPOLE_MODES)}")
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(args.runs) if args.runs else Path(tmp)
            bench_cartpole(modes, args.seeds, args.episodes, args.eval_episodes, root)


if __name__ == "__main__":
    main()
