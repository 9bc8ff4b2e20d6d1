"""``robolab analyze``: the Markov chain of a policy on GridRoom (:mod:`robolab.training.markov`)."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import CLIError, add_final, add_json, log, which


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze", help="the Markov chain of a policy on GridRoom: moves to finish, steady state"
    )
    p.add_argument(
        "--policy", required=True, help="a GridRoom tabular run (or its .npz) or 'random'"
    )
    p.add_argument(
        "--layout", default=None, help="the room of a built-in policy (default seed-room-a)"
    )
    p.add_argument(
        "--task", default=None, choices=("coverage", "goal"), help="of that room (default coverage)"
    )
    p.add_argument("--push-prob", type=float, default=None, help="of that room (default 0.5)")
    p.add_argument("--sensing-error", type=float, default=None, help="of that room (default 0)")
    p.add_argument(
        "--max-episode-steps", type=int, default=None, help="the time limit (default: the env's)"
    )
    p.add_argument(
        "--max-states", type=int, default=None, help="refuse larger chains (default 500000)"
    )
    p.add_argument(
        "--horizon", type=int, default=None, help="P(T = k) up to k = this (default 1000)"
    )
    add_final(p)
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from robolab.training.markov import analyze_policy
    from robolab.training.policies import load_policy, policy_source

    room = {"layout": args.layout, "task": args.task}
    room |= {"push_prob": args.push_prob, "sensing_error": args.sensing_error}
    room = {k: v for k, v in room.items() if v is not None}
    limit = {}
    if args.max_episode_steps is not None:
        if args.max_episode_steps < 1:
            raise CLIError(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
        limit["max_episode_steps"] = args.max_episode_steps
    from robolab.controllers import BUILTIN_POLICIES

    if args.policy in BUILTIN_POLICIES:
        env, policy = load_policy(args.policy, "robolab/GridRoom-v0", **room, **limit)
    elif room:
        flags = ", ".join("--" + k.replace("_", "-") for k in room)
        raise CLIError(f"a run acts in the room it was trained in; drop {flags}")
    else:
        env, policy = load_policy(args.policy, which=which(args), **limit)
    options = {"horizon": args.horizon, "progress": log}
    if args.max_states is not None:
        options["max_states"] = args.max_states
    start = time.perf_counter()
    analysis = analyze_policy(env, policy, **options)
    source = policy_source(args.policy, which(args))
    result = {
        "policy": args.policy,
        "policy_file": None if source is None else str(source),
        **analysis.to_dict(),
        "seconds": round(time.perf_counter() - start, 3),
    }
    print(json.dumps(result) if args.json else analysis.summary())
    return 0
