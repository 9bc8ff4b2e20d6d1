"""``robolab evaluate``: any policy's episodes and its task's metrics
(:func:`robolab.training.tasks.evaluate_policy`)."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import (
    add_env_settings,
    add_episode_seed,
    add_final,
    add_json,
    add_mode,
    add_trust,
    check_count,
    check_seed,
    env_settings,
    log,
    which,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate", help="a policy's episodes and its task's metrics (return, coverage, ...)"
    )
    p.add_argument(
        "policy",
        help="a run directory or a policy file in one, a shipped policy (pretrained:NAME), "
        "or a built-in policy",
    )
    p.add_argument("--env", default=None, help="environment id (for built-in policies)")
    p.add_argument(
        "--layout",
        default=None,
        help="the room to evaluate in (cleaners: coverage, time to the goal, collisions/min, "
        "against the exact and boustrophedon followers)",
    )
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument(
        "--max-steps", type=int, default=None, help="end each episode after N steps"
    )
    add_env_settings(p)
    add_episode_seed(p)
    add_final(p)
    add_mode(p)
    add_trust(p)
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.checks import MAX_EPISODE_STEPS
    from robolab.training.config import MAX_EVAL_EPISODES
    from robolab.training.policies import resolve
    from robolab.training.tasks import evaluate_policy, summary

    check_count("--episodes", args.episodes, MAX_EVAL_EPISODES, "episodes to evaluate")
    check_count("--max-steps", args.max_steps, MAX_EPISODE_STEPS, "env steps per episode")
    check_seed(args.seed)
    resolved = resolve(
        args.policy,
        args.env,
        layout=args.layout,
        env_kwargs=env_settings(args.overrides),
        which=which(args),
        trust_pickles=args.trust_pickles,
        seed=args.seed,
        deterministic=args.mode,
    )
    result = evaluate_policy(
        resolved,
        args.episodes,
        args.seed,
        max_steps=args.max_steps,
        progress=lambda message: log(f"evaluate: {message}"),
    )
    print(json.dumps(result) if args.json else summary(result))
    return 0
