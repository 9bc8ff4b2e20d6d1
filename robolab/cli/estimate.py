"""``robolab estimate``: state estimators compared by Monte Carlo (:mod:`robolab.estimation.compare`)."""

from __future__ import annotations

import argparse
from typing import Any

import robolab
from robolab.cli.common import CLIError, add_json, log, print_written
from robolab.fileio import check_output

# robolab.estimation.compare.MODES, spelt out so that building the parser imports no estimation code
# (tests/estimation/test_estimate_cli.py checks that they agree).
ESTIMATE_MODES = ("open-loop", "closed-loop")
# robolab.estimation.compare.CLEANER_POLICIES and robolab.estimation.localization.STARTS, likewise.
ESTIMATE_POLICIES = ("exact", "bounce")
ESTIMATE_STARTS = ("known", "unknown", "random")
# The options of the cleaner's comparison alone: flag -> compare_cleaner's keyword.
CLEANER_OPTIONS = {"--policy": "policy", "--start": "start", "--kidnap-at": "kidnap_at"}
CLEANER = "robolab/Cleaner-v0"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("estimate", help="compare state estimators on the cart-pole (Monte Carlo)")
    p.add_argument("--env", default="robolab/CartPoleContinuous-v0", help="a cart-pole id")
    p.add_argument(
        "--estimators",
        default=None,
        help="comma-separated: fd, kf, sskf, ekf, ukf, lmmse, pf on the cart-pole (default "
        "kf,ukf,lmmse,fd); dr (dead-reckoning), ekf, ukf, pf on robolab/Cleaner-v0 (default "
        "dr,ekf,ukf)",
    )
    p.add_argument("--runs", type=int, default=50, help="Monte Carlo runs")
    p.add_argument("--steps", type=int, default=500, help="control steps per run")
    p.add_argument("--noise-scale", type=float, default=1.0, help="factor on the MJCF sensor noise")
    p.add_argument(
        "--mode",
        default="open-loop",
        choices=ESTIMATE_MODES,
        help="open-loop (LQR on the truth) or closed-loop (LQR on each estimate)",
    )
    p.add_argument(
        "--sigma-force",
        type=float,
        default=None,
        help="force disturbance std (N; default: robolab.estimation.models.DEFAULT_SIGMA_FORCE)",
    )
    p.add_argument(
        "--lmmse-no-controls",
        action="store_true",
        help="lmmse sees only readings (stable in closed loop)",
    )
    p.add_argument("--layout", default="seed-room-a", help="room layout (robolab/Cleaner-v0)")
    p.add_argument(
        "--policy",
        default=None,
        choices=ESTIMATE_POLICIES,
        help="robolab/Cleaner-v0: the robot drives the exact covering walk (default) or a "
        "random bounce",
    )
    p.add_argument(
        "--start",
        default=None,
        choices=ESTIMATE_STARTS,
        help="robolab/Cleaner-v0: the estimators are told the true start (known, default), are "
        "not told it (unknown), or the robot is also put at a random free pose (random)",
    )
    p.add_argument(
        "--kidnap-at",
        type=float,
        default=None,
        metavar="SECONDS",
        help="robolab/Cleaner-v0: move the robot to a random free pose at this time, "
        "without telling the estimators",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/estimate", help="directory for the CSV, JSON and plots")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robolab.estimation.compare import compare

    check_output(args.out, "directory")  # before the estimators run, not after
    if args.env not in robolab.ENV_IDS:
        from robolab.team import check_env_id

        check_env_id(args.env)  # the unknown-id error, with the list of ids
    # Options left unset take the library's defaults (estimators, force disturbance).
    chosen: dict[str, Any] = {} if args.estimators is None else {"estimators": args.estimators}
    # What both comparisons take.
    chosen |= {
        "runs": args.runs,
        "steps": args.steps,
        "noise_scale": args.noise_scale,
        "seed": args.seed,
        "progress": None if args.json else log,
    }
    # The cleaner's options, those given (unset ones take compare_cleaner's defaults).
    cleaner = {
        key: getattr(args, key)
        for key in CLEANER_OPTIONS.values()
        if getattr(args, key) is not None
    }
    if args.env == CLEANER:
        from robolab.estimation.compare import compare_cleaner

        result = compare_cleaner(args.layout, **chosen, **cleaner)
    else:
        if cleaner:
            given = [flag for flag, key in CLEANER_OPTIONS.items() if key in cleaner]
            raise CLIError(f"{', '.join(given)} only apply to --env {CLEANER}, not {args.env}")
        if args.sigma_force is not None:
            chosen["sigma_force"] = args.sigma_force
        result = compare(
            args.env, **chosen, mode=args.mode, lmmse_controls=not args.lmmse_no_controls
        )
    return print_written(result, result.write(args.out), args.json)
