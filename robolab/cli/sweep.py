"""``robolab sweep``: the product of envs, algorithms, seeds and settings, on local workers or
a Ray cluster (:mod:`robolab.training.experiments.sweep`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from robolab.cli.common import add_json, log
from robolab.fileio import check_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="train the product of envs, algos, seeds and settings (local or Ray)"
    )
    p.add_argument(
        "spec",
        help="a YAML spec: env, algo, seeds, overrides (lists are axes), or estimate "
        "(robolab estimate settings) and seeds",
    )
    p.add_argument(
        "--out",
        default=None,
        help="sweep directory (default runs/sweeps/<spec name>); rerun resumes",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: the cores)"
    )
    p.add_argument(
        "--address", default=None, metavar="HOST:PORT", help="run the trials on this Ray cluster"
    )
    p.add_argument(
        "--report", action="store_true", help="write DIR/report.html (robolab report) at the end"
    )
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Exit 0 when every trial is done, 1 when some failed (listed) or a Ray cluster went
    away, 130 when interrupted; rerunning the command runs what is left."""
    from robolab.training.experiments.sweep import default_out, load_spec, run_sweep

    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else default_out(args.spec)
    check_output(out, "directory")
    result = run_sweep(spec, out, workers=args.workers, address=args.address)
    page = None
    if args.report and not result.interrupted and result.done:
        from robolab.training.experiments.report import write_report

        page = write_report(result.out, progress=None if args.json else log)
    summary = {
        "out": str(result.out),
        "trials": result.trials,
        "done": result.done,
        "kept": result.kept,
        "ran": result.ran,
        "failed": result.failed,
        "failed_trials": result.failed_trials,
        "interrupted": result.interrupted,
        "stopped": result.stopped,
        "seconds": round(result.seconds, 3),
        "report": None if page is None else str(page),
    }
    left = result.trials - result.done
    if args.json:
        print(json.dumps(summary))
    else:
        if result.stopped:
            print(f"sweep stopped: {result.stopped}")
        print(
            f"wrote {result.out}: {result.done} of {result.trials} trials done "
            f"({result.kept} kept from before, {result.ran} run now, {result.failed} failed; "
            f"{result.seconds:.1f} s); trials.csv lists them"
        )
        for failed in result.failed_trials:
            print(f"failed: {failed['trial']}: {failed['error']}")
        if left:
            print(f"run the same command again to resume: it runs the {left} left")
        if page is not None:
            print(f"wrote {page}")
    if result.interrupted:
        return 130
    return 1 if result.failed or result.stopped else 0
