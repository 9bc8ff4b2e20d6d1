"""``robolab export``: a deep run's code-free policy from its SB3 files
(:mod:`robolab.training.deep.safe_policy`)."""

from __future__ import annotations

import argparse
import json

from robolab.cli.common import CLIError, add_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write a deep run's code-free policy from its SB3 files (runs their code: only "
        "for runs you trust)",
    )
    p.add_argument("run", help="a deep run directory")
    p.add_argument(
        "--which",
        default="all",
        choices=("best", "final", "all"),
        help="best_model.zip, model.zip, or both and every intact checkpoint (default)",
    )
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.training.config import ConfigError
    from robolab.training.deep.run import export_run

    try:
        written = export_run(args.run, args.which)
    except ConfigError as err:
        raise CLIError(str(err)) from err
    if args.json:
        print(json.dumps({"run": args.run, "written": [str(p) for p in written]}))
        return 0
    for path in written:
        beside = ", ".join(json.loads(path.read_text())["files"].values())
        print(f"wrote {path} ({beside})")
    return 0
