"""``robolab train``: a learner into a run directory, or ``--resume RUN``
(:mod:`robolab.training.train`)."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import CLIError, add_json, add_trust, check_seed, log


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a learner headless into a run directory")
    p.add_argument("--env", default=None, help="environment id, e.g. robolab/CartPole-v0")
    p.add_argument(
        "--algo",
        default=None,
        help="tabular: q-learning, sarsa, expected-sarsa, n-step-sarsa, mc, mc-off-policy; "
        "deep: ppo, a2c, dqn, sac, td3",
    )
    p.add_argument(
        "--episodes", type=int, default=None, help="tabular: episodes (default: the config's)"
    )
    p.add_argument(
        "--timesteps", type=int, default=None, help="deep: timesteps (default: the config's)"
    )
    p.add_argument(
        "--resume",
        default=None,
        metavar="RUN",
        help="continue a run (tabular or deep) from its newest intact checkpoint; a deep "
        "run resumes from SB3's pickled files (model, replay buffer, statistics), which runs "
        "the run's code: resume only your own runs or ones you trust",
    )
    p.add_argument("--seed", type=int, default=None, help="seed (default 0)")
    p.add_argument("--config", default=None, help="YAML file of settings")
    p.add_argument("--runs", default="runs", help="where run directories go")
    add_json(p, "print one JSON object (no progress bar)")
    p.add_argument("--report", action="store_true", help="write the run's report.html at the end")
    add_trust(p)
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="settings, e.g. alpha=0.5 env_kwargs.layout=seed-room-b",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    trained = _train(args)
    print(json.dumps(trained.to_dict()) if args.json else trained.text())
    if args.report:
        from robolab.training.experiments.report import write_report

        page = write_report(trained.run, progress=log, trust_pickles=args.trust_pickles)
        log(f"train: wrote {page}")
    return 0


def _train(args: argparse.Namespace):
    from robolab.fileio import check_output
    from robolab.training.train import resume, train

    check_seed(args.seed)
    if args.resume is not None:
        given = (args.env, args.algo, args.config, args.overrides, args.episodes, args.timesteps)
        if any(given) or args.seed is not None:
            raise CLIError(
                "--resume continues a run with its own config; drop --env, --algo, --config, "
                "--episodes, --timesteps, --seed and key=value"
            )
        return resume(args.resume, progress=not args.json)
    if not args.env or not args.algo:
        raise CLIError("give --env and --algo (or --resume RUN)")
    check_output(args.runs, "directory", "--runs")
    return train(
        args.env,
        args.algo,
        episodes=args.episodes,
        timesteps=args.timesteps,
        config_file=args.config,
        overrides=args.overrides,
        seed=args.seed,
        runs_root=args.runs,
        progress=not args.json,
        trust_pickles=args.trust_pickles,
    )
