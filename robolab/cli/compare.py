"""``robolab compare``: statistics across seeds with rliable (:mod:`robolab.training.experiments.stats`)."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path
from typing import Any

from robolab.cli.common import CLIError, add_json, log, print_written
from robolab.fileio import check_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="statistics across seeds (rliable): IQM, intervals, P(improvement)"
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep, run or 'estimate' directories")
    p.add_argument(
        "--by",
        action="append",
        metavar="KEY",
        help="group by this setting (repeatable), e.g. alpha, env_kwargs.layout; default env and algo",
    )
    p.add_argument(
        "--score",
        default="return",
        choices=("return", "coverage", "success"),
        help="what a run is scored by: its evaluation's return, coverage or success rate",
    )
    p.add_argument(
        "--best", action="store_true", help="score a run by its best evaluation, not its last"
    )
    p.add_argument(
        "--target",
        type=float,
        default=None,
        help="optimality gap threshold and level for steps to target (default: the runs' target_return)",
    )
    p.add_argument(
        "--component", default=None, help="estimators: the RMSE component (default the first)"
    )
    # robolab.training.experiments.stats.REPS and POI_REPS, spelt out so that building the parser imports no rliable
    p.add_argument(
        "--reps",
        type=int,
        default=1000,
        help="bootstrap resamples per aggregate interval (100 up to what memory holds)",
    )
    p.add_argument(
        "--poi-reps",
        type=int,
        default=None,
        help="bootstrap resamples per probability of improvement (default: reps, at most 1000)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    p.add_argument(
        "--skip-bad",
        action="store_true",
        help="leave out the runs that cannot be scored (a damaged or missing eval.csv or "
        "config.yaml, a copy of another run...), each listed on stderr, instead of stopping",
    )
    p.add_argument(
        "--normalize",
        choices=("min-max",),
        default=None,
        help="pool envs as rliable's tasks, each env's scores mapped to (x - low) / (high - "
        "low), low and high its runs' lowest and highest (without it a group never mixes "
        "envs); --target is then on that scale",
    )
    p.add_argument(
        "--normalize-range",
        action="append",
        metavar="ENV=LOW:HIGH",
        help="with --normalize: this env's low and high (e.g. a random policy's score and "
        "the best possible) instead of its runs' (repeatable)",
    )
    p.add_argument(
        "--plots",
        default="aggregates,profiles,curves",
        help="comma-separated plots to write: aggregates, profiles, curves (the learning "
        "curves' bootstrap is skipped without it), or none",
    )
    p.add_argument(
        "--out", default=None, help="where compare.json, .csv and plots go (default DIR)"
    )
    add_json(p)
    p.set_defaults(func=run)


def _plots(text: str) -> tuple[str, ...]:
    """``--plots``: comma-separated names of robolab.training.experiments.stats.PLOTS, or none."""
    from robolab.training.experiments.stats import PLOTS

    chosen = tuple(p.strip() for p in text.split(",") if p.strip())
    if chosen in ((), ("none",)):
        return ()
    for plot in chosen:
        if plot not in PLOTS:
            import difflib

            close = difflib.get_close_matches(plot, PLOTS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise CLIError(
                f"--plots: unknown plot {plot!r}{hint}; give some of {', '.join(PLOTS)}, or none"
            )
    return chosen


def _normalize_ranges(words: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--normalize-range ENV=LOW:HIGH`` words as ``{env: (low, high)}``."""
    ranges: dict[str, tuple[float, float]] = {}
    for word in words or []:
        env, _, span = word.rpartition("=")
        low, _, high = span.partition(":")
        try:
            pair = (float(low), float(high))
        except ValueError:
            pair = None
        if not env or pair is None:
            raise CLIError(f"--normalize-range {word!r}: give ENV=LOW:HIGH, e.g. CartPole-v0=0:500")
        ranges[env] = pair
    return ranges


def _tell_left_out(result: Any) -> None:
    """Every trial a comparison left out, with its reason, on stderr."""
    bad = [item for item in result.left_out if item["kind"] == "cannot be scored"]
    unfinished = [item for item in result.left_out if item["kind"] != "cannot be scored"]
    for items, what in ((bad, "warning: left out"), (unfinished, "note: left out")):
        if items:
            kind = "cannot be scored" if items is bad else "did not finish"
            trials = "trial that" if len(items) == 1 else "trials that"
            log(f"robolab compare: {what} {len(items)} {trials} {kind}:")
            for item in items:
                log(f"  {item['reason']}")
    for folder in result.unscored_dirs:
        log(f"robolab compare: warning: {folder} yields no trial that could be scored")


def run(args: argparse.Namespace) -> int:
    from robolab.training.experiments.compare_inputs import Unscorable
    from robolab.training.experiments.compare_plots import write as write_comparison
    from robolab.training.experiments.stats import compare

    plots = _plots(args.plots)
    ranges = _normalize_ranges(args.normalize_range)
    if ranges and args.normalize is None:
        raise CLIError("--normalize-range needs --normalize min-max")
    out = (
        Path(args.out)
        if args.out
        else (Path(args.dirs[0]) if len(args.dirs) == 1 else Path("runs/compare"))
    )
    if args.out or len(args.dirs) > 1:  # (the default DIR is an input compare checks itself)
        check_output(out, "directory")
    with contextlib.ExitStack() as stack:
        drawer = None
        if plots:
            from robolab.training.experiments.compare_plots import Drawer

            # draws each plot while the statistics after it are computed
            drawer = stack.enter_context(Drawer(out, plots))
        try:
            result = compare(
                args.dirs,
                by=args.by or (),
                score=args.score,
                which="best" if args.best else "final",
                target=args.target,
                component=args.component,
                reps=args.reps,
                poi_reps=args.poi_reps,
                seed=args.seed,
                curves="curves" in plots,
                profiles="profiles" in plots,
                ready=drawer.submit if drawer else None,
                skip_bad=args.skip_bad,
                normalize=args.normalize,
                ranges=ranges,
                progress=lambda message: log(f"compare: {message}"),
            )
        except Unscorable as err:
            hint = "or give --skip-bad to leave out the runs that cannot be scored"
            raise CLIError(str(Unscorable(err.left_out, hint))) from None
        _tell_left_out(result)
        files = write_comparison(result, out, plots, drawer=drawer)
    return print_written(result, files, args.json)
