"""``robolab report``: one self-contained HTML page (:mod:`robolab.training.experiments.report`)."""

from __future__ import annotations

import argparse

from robolab.cli.common import add_trust, log
from robolab.fileio import check_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="one self-contained HTML page for a run, sweep or comparison")
    p.add_argument(
        "path", help="a run directory, a sweep directory or a 'robolab estimate' directory"
    )
    p.add_argument("--out", default=None, help="the HTML file (default PATH/report.html)")
    p.add_argument(
        "--no-video", action="store_true", help="do not record a video if the run has none"
    )
    add_trust(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.training.experiments.report import write_report

    if args.out is not None:
        check_output(args.out, "file", suffixes=(".html",))
    page = write_report(
        args.path,
        args.out,
        video=not args.no_video,
        progress=log,
        trust_pickles=args.trust_pickles,
    )
    print(f"wrote {page}")
    return 0
