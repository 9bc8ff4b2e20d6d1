"""The Markov chain of a policy on GridRoom against the env, one JSON object per measurement
(stdout and ``benchmarks/results/markov.jsonl``).

The exact figures are ``robolab analyze``'s (:func:`robolab.training.markov.analyze_policy`, timed);
the Monte Carlo ones step ``robolab/GridRoom-v0`` with the same policy (``--episodes``,
default 10,000, the i-th reset with seed i). Target: the mean episode length within 3
standard errors of the chain's ``E min(T, L)`` (``L`` the time limit).

* ``greedy_q_learning``: the greedy policy of a Q-learning run on ``seed-room-wind`` (push
  tiles pushing with probability 0.5), trained by ``robolab train`` with the frontier
  observation and plain Q-learning (Dyna, the coverage default, stops planning in a room that
  is not deterministic), 12,000 episodes, time limit 300; ``--run DIR`` analyses a run made
  before.
* ``random_generated_wind``: the built-in ``random`` policy on ``random-4x4@13`` (13 free
  tiles, 4 push tiles).
* ``random_maze``: ``random`` on ``seed-maze``'s goal task with sensing errors (0.1): the
  tile is the state, and the registered limit of 1000 moves cuts 40 % of the walks short.
* ``random_seed_room_wind``: ``random`` on ``seed-room-wind``: its chain passes
  ``--max-states`` and the analysis refuses it (the time that takes); the episodes with the
  registered limit of 1000 moves and without a limit.
* ``random_table_seed_room_wind``: a deterministic policy drawn at random (on each tile one of
  its unblocked moves, seed 0) on ``seed-room-wind``: it never finishes, and a push decides
  which loop it ends in; the loops' probabilities against where episodes of 100 moves end, and
  the stationary distribution against the visit frequencies of one episode of 100,000 moves.

Run: ``python benchmarks/markov.py`` (``--only greedy`` for one part).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time

import gymnasium as gym
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401
from robolab.cli import run_json
from robolab.controllers import RandomPolicy
from robolab.layouts import MOVES
from robolab.training.evaluate import play
from robolab.training.markov import DEFAULT_MAX_STATES, analyze_policy, compare_episodes
from robolab.training.policies import load_policy

TRAIN = (
    "env_kwargs.task=coverage env_kwargs.layout=seed-room-wind env_kwargs.observation=frontier "
    "planning=none episodes=12000 alpha=0.5 q_init=0 epsilon=1.0 epsilon_end=0.01 "
    "epsilon_schedule=exponential epsilon_decay=0.999 max_episode_steps=300 eval_every=250 "
    "eval_episodes=20"
).split()
PARTS = ("greedy", "generated", "maze", "random", "table")


def _episodes(env: gym.Env, policy, episodes: int) -> tuple[np.ndarray, np.ndarray, float]:
    start = time.perf_counter()
    played = list(play(env, policy, episodes))
    lengths = np.array([e.steps for e in played])
    return lengths, np.array([e.terminated for e in played]), time.perf_counter() - start


def _exact_and_monte_carlo(name: str, env: gym.Env, policy, episodes: int, **extra) -> None:
    start = time.perf_counter()
    analysis = analyze_policy(env, policy)
    seconds = time.perf_counter() - start
    r = analysis.result
    lengths, terminated, mc_seconds = _episodes(env, policy, episodes)
    check = compare_episodes(r, lengths, terminated)
    record(
        "markov",
        measurement=name,
        **extra,
        layout=analysis.chain.env.layout.name,
        states=r.n_states,
        p_never=r.p_never,
        expected_moves=None if math.isinf(r.expected_moves) else round(r.expected_moves, 4),
        std_moves=None if math.isinf(r.std_moves) else round(r.std_moves, 4),
        time_limit=r.time_limit,
        p_terminated=r.p_terminated,
        expected_length=round(r.expected_length, 4),
        analysis_seconds=round(seconds, 3),
        mc_episodes=episodes,
        mc_mean_length=round(check["mean_length"], 4),
        mc_se=round(check["se_length"], 4),
        z=round(check["z"], 3),
        mc_terminated=check["terminated"],
        chi2_bins=check["chi2_bins"],
        chi2_pvalue=check["chi2_pvalue"],
        mc_seconds=round(mc_seconds, 2),
        target="|z| < 3",
        met=abs(check["z"]) < 3,
    )


def bench_greedy(episodes: int, run: str | None) -> None:
    if run is not None:
        _greedy(episodes, run, None)
        return
    with tempfile.TemporaryDirectory(prefix="markov-") as root:
        start = time.perf_counter()
        out = run_json(
            "train", "--env", "robolab/GridRoom-v0", "--algo", "q-learning", *TRAIN,
            "--seed", "0", "--runs", root,
        )  # fmt: skip
        _greedy(episodes, out["run"], round(time.perf_counter() - start, 1))


def _greedy(episodes: int, run: str, train_seconds: float | None) -> None:
    env, policy = load_policy(run)
    _exact_and_monte_carlo(
        "greedy_q_learning",
        env,
        policy,
        episodes,
        train_command="robolab train --env robolab/GridRoom-v0 --algo q-learning "
        + " ".join(TRAIN)
        + " --seed 0",
        train_seconds=train_seconds,
        analyze_command="robolab analyze --policy RUN --json",
    )


def bench_generated(episodes: int) -> None:
    env = gym.make("robolab/GridRoom-v0", layout="random-4x4@13")
    _exact_and_monte_carlo(
        "random_generated_wind",
        env,
        RandomPolicy(env, seed=0),
        episodes,
        analyze_command="robolab analyze --policy random --layout random-4x4@13 --json",
    )


def bench_maze(episodes: int) -> None:
    env = gym.make("robolab/GridRoom-v0", layout="seed-maze", task="goal", sensing_error=0.1)
    _exact_and_monte_carlo(
        "random_maze",
        env,
        RandomPolicy(env, seed=0),
        episodes,
        analyze_command="robolab analyze --policy random --layout seed-maze --task goal "
        "--sensing-error 0.1 --json",
    )


def bench_random(episodes: int) -> None:
    env = gym.make("robolab/GridRoom-v0", layout="seed-room-wind")
    start = time.perf_counter()
    try:
        analyze_policy(env, RandomPolicy(env, seed=0))
        refused = None
    except ValueError as err:
        refused = str(err)
    seconds = time.perf_counter() - start
    lengths, terminated, mc_seconds = _episodes(env, RandomPolicy(env, seed=0), episodes)
    endless = gym.make("robolab/GridRoom-v0", layout="seed-room-wind", max_episode_steps=10**6)
    t, done, endless_seconds = _episodes(endless, RandomPolicy(endless, seed=0), episodes)
    record(
        "markov",
        measurement="random_seed_room_wind",
        layout="seed-room-wind",
        analyze_command="robolab analyze --policy random --layout seed-room-wind",
        max_states=DEFAULT_MAX_STATES,
        refused=refused,
        analysis_seconds=round(seconds, 2),
        mc_episodes=episodes,
        time_limit=1000,
        mc_mean_length=round(float(lengths.mean()), 3),
        mc_se=round(float(lengths.std(ddof=1) / math.sqrt(episodes)), 3),
        mc_terminated=float(terminated.mean()),
        mc_seconds=round(mc_seconds, 1),
        no_limit_all_finished=bool(done.all()),
        no_limit_mean_moves=round(float(t.mean()), 3),
        no_limit_se=round(float(t.std(ddof=1) / math.sqrt(episodes)), 3),
        no_limit_std_moves=round(float(t.std(ddof=1)), 2),
        no_limit_seconds=round(endless_seconds, 1),
    )


def _random_table(env: gym.Env, seed: int) -> list[int]:
    """Per tile (the position observation), one of its unblocked moves, drawn with ``seed``."""
    rng, lay = np.random.default_rng(seed), env.unwrapped.layout
    table = []
    for r, c in lay.free_tiles:
        free = [a for a, (dr, dc) in enumerate(MOVES) if lay.is_free((r + dr, c + dc))]
        table.append(int(rng.choice(free)))
    return table


def bench_table(episodes: int, steps: int = 100_000) -> None:
    env = gym.make("robolab/GridRoom-v0", layout="seed-room-wind", max_episode_steps=100)
    table = _random_table(env, seed=0)

    def policy(obs: int) -> int:
        return table[obs]

    start = time.perf_counter()
    analysis = analyze_policy(env, policy)
    seconds = time.perf_counter() - start
    r, chain = analysis.result, analysis.chain
    # Each loop's (tile, cleaned tiles) pairs: where an episode that ended in it stands.
    where = {
        (chain.env.layout.free_tiles[chain.p[s]], chain.masks[s].bit_count()): k
        for k, loop in enumerate(r.loops)
        for s in loop.states
    }
    ends = np.zeros(len(r.loops) + 1)  # the last: not in a loop after 100 moves
    for e in play(env, policy, episodes):
        ends[where.get((tuple(e.info["tile"]), e.info["cleaned"]), len(r.loops))] += 1
    long = gym.make("robolab/GridRoom-v0", layout="seed-room-wind", max_episode_steps=steps)
    raw = long.unwrapped
    obs, _ = long.reset(seed=0)
    visits: dict[tuple[int, int], int] = {}
    for _ in range(steps):
        obs, *_ = long.step(policy(obs))
        visits[raw.position()] = visits.get(raw.position(), 0) + 1
    entered = where[(raw.position(), int(raw.cleaned_mask().sum()))]
    pi = analysis.tile_distribution(r.loops[entered].states, r.loops[entered].stationary)
    record(
        "markov",
        measurement="random_table_seed_room_wind",
        layout="seed-room-wind",
        policy="per tile one unblocked move, numpy default_rng(0)",
        states=r.n_states,
        p_never=r.p_never,
        expected_steps_to_loop=r.expected_steps_to_closed,
        loops=[
            {
                "states": int(loop.states.size),
                "probability": loop.probability,
                "period": loop.period,
            }
            for loop in r.loops
        ],
        analysis_seconds=round(seconds, 4),
        mc_episodes=episodes,
        mc_loop_fractions=(ends[:-1] / episodes).tolist(),
        mc_not_in_a_loop=ends[-1] / episodes,
        long_run_steps=steps,
        stationary_by_tile=pi,
        long_run_by_tile=[
            {"tile": list(t), "fraction": n / steps}
            for t, n in sorted(visits.items(), key=lambda kv: -kv[1])
        ],
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--run", default=None, help="a Q-learning run on seed-room-wind to analyse")
    parser.add_argument("--only", choices=PARTS, default=None, help="one part")
    add_arguments(parser)
    args = parser.parse_args()
    if args.only in (None, "greedy"):
        bench_greedy(args.episodes, args.run)
    if args.only in (None, "generated"):
        bench_generated(args.episodes)
    if args.only in (None, "maze"):
        bench_maze(args.episodes)
    if args.only in (None, "random"):
        bench_random(args.episodes)
    if args.only in (None, "table"):
        bench_table(args.episodes)


if __name__ == "__main__":
    main()
