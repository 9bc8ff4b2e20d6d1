"""What the subcommands share: the user-error type, argument checks, printing and the
options several commands take. Nothing here imports robolab.training or robolab.estimation at
module level, so that building the parser stays quick."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = [
    "CLIError",
    "add_env_settings",
    "add_episode_seed",
    "add_final",
    "add_json",
    "add_mode",
    "add_trust",
    "check_count",
    "check_seed",
    "env_settings",
    "log",
    "print_written",
    "which",
]


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def log(message: str) -> None:
    """A progress or log line: stderr, so that stdout holds only the figures."""
    print(message, file=sys.stderr, flush=True)


def check_seed(seed: int | None, flag: str = "--seed") -> None:
    """gymnasium seeds with a non-negative integer, NumPy's legacy seeding (SB3) below 2**32:
    say so before anything starts (None: not given)."""
    from robolab.checks import check_seed as check

    if seed is not None:
        try:
            check(seed, flag)
        except ValueError as err:
            raise CLIError(str(err)) from None


def check_count(flag: str, value: int | None, high: int, what: str) -> None:
    """A count a user typed (argparse made it an int), in [1, high], before anything starts
    (None: not given)."""
    if value is not None and value < 1:
        raise CLIError(f"{flag} must be >= 1, got {value}")
    if value is not None and value > high:
        raise CLIError(f"{flag} must be at most {high} ({what}), got {value}")


def which(args: argparse.Namespace) -> str:
    """A run's policy the command reads: its best by evaluation, or with ``--final`` its last."""
    return "final" if args.final else "best"


def env_settings(words: list[str]) -> dict[str, Any]:
    """``env_kwargs.NAME=VALUE`` words as the env arguments they set."""
    from robolab.training.config import ConfigError, parse_overrides

    try:
        settings = parse_overrides(words)
    except ConfigError as err:
        raise CLIError(str(err)) from err
    if set(settings) - {"env_kwargs"}:
        raise CLIError(f"only env_kwargs.NAME=VALUE settings go here, got {' '.join(words)}")
    return dict(settings.get("env_kwargs") or {})


def print_written(result: Any, files: dict[str, Path], as_json: bool) -> int:
    """A comparison's table (or one JSON object with its files) and the files it wrote."""
    if as_json:
        print(json.dumps(result.to_dict() | {"files": {k: str(v) for k, v in files.items()}}))
        return 0
    print(result.table())
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0


def add_json(p: argparse.ArgumentParser, help: str = "print one JSON object") -> None:
    p.add_argument("--json", action="store_true", help=help)


def add_env_settings(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="env_kwargs.NAME=VALUE",
        help="env arguments over the run's or the env's own, e.g. env_kwargs.robots=3 "
        "(robolab/TeamCleaner-v0)",
    )


def add_episode_seed(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (then +1 each)")


def add_trust(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--trust-pickles",
        action="store_true",
        help="also read SB3's pickled files (best_model.zip, *.pkl) and any env_wrapper or "
        "class a run names: loading them runs the run's code, so only for runs you trust "
        "(by default a run is read from its code-free policy: training/deep/safe_policy.py)",
    )


def add_mode(p: argparse.ArgumentParser) -> None:
    """``--deterministic`` / ``--sample`` (``args.mode``: True, False, or None for the run's
    own setting)."""
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--deterministic",
        dest="mode",
        action="store_const",
        const=True,
        default=None,
        help="a deep run takes its most likely action (default: the run's own setting)",
    )
    mode.add_argument(
        "--sample",
        dest="mode",
        action="store_const",
        const=False,
        help="a deep run samples its action (seeded by --seed)",
    )


def add_final(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--final",
        action="store_true",
        help="a run's last policy (q_table.npz / policy.json) instead of its best by evaluation",
    )
