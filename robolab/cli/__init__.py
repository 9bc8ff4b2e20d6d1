"""The ``robolab`` command.

Subcommands (each with ``--help``): ``envs`` (the registered environments and their spaces),
``train`` (tabular learners and stable-baselines3 algorithms into a run directory, ``--resume``
for deep runs), ``evaluate`` (a run, a policy file or a built-in policy; ``--layout`` scores a
cleaner on a room: coverage, time to the goal, collisions per minute, against the followers:
:mod:`robolab.training.cleaning`), ``render`` (episodes of a policy to an MP4 or GIF), ``estimate``
(state estimators compared by Monte Carlo on the cart-pole or the cleaner), ``plan`` (the exact
minimum covering walk of a room, and boustrophedon), ``analyze`` (the Markov chain of a
policy on GridRoom: :mod:`robolab.training.markov`), ``sweep`` (a grid of training trials on
local workers or a Ray cluster), ``compare`` (statistics across seeds with rliable:
:mod:`robolab.training.experiments.stats`), ``report`` (one self-contained HTML page: :mod:`robolab.training.experiments.report`),
``demo`` (what ``make demo`` runs), ``export`` (a deep run's code-free policy from its SB3
files: :mod:`robolab.training.deep.safe_policy`).

A run directory may come from someone else: ``evaluate``, ``render``, ``report`` and
``train``'s ``init_from`` read its policy from files that cannot carry code, and
``--trust-pickles`` lets them read SB3's pickled files (which run the run's code).

Figures go to stdout (``--json``: exactly one JSON object); progress and logs go to stderr.
Bad input (arguments, files, layouts) ends with one line ``robolab CMD: error: ...`` and exit
status 2, never a traceback; Ctrl-C exits 130 keeping what was written, and SIGTERM stops a
command the same way (exit 143): the processes it started (ffmpeg, the plot drawer, worker
pools) end with it. Each subcommand is a module of this package (``register`` adds its parser, ``run`` carries it
out), and each is a thin layer over one library function: what a user names as a policy is
resolved by :func:`robolab.training.policies.resolve`, whatever its kind. This package is the
one part of ``robolab`` that imports ``robolab.training`` and ``robolab.estimation``.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import robolab
from robolab.cli import (
    analyze,
    compare,
    demo,
    envs,
    estimate,
    evaluate,
    export,
    plan,
    pretrained,
    render,
    report,
    sweep,
    train,
)
from robolab.cli.common import CLIError
from robolab.interrupts import Terminated, sigterm_as_interrupt

__all__ = ["COMMANDS", "CLIError", "build_parser", "main", "run_json"]

# The subcommands in the order --help lists them.
COMMANDS = (
    envs,
    pretrained,
    train,
    evaluate,
    render,
    estimate,
    plan,
    analyze,
    sweep,
    compare,
    report,
    export,
    demo,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robolab",
        description="robolab: MuJoCo robots as Gymnasium environments for robot learning.",
    )
    parser.add_argument("--version", action="version", version=f"robolab {robolab.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def _library_errors() -> tuple[tuple[type[BaseException], str], ...]:
    """Errors that bad input (files, arguments) raises from the libraries robolab builds on,
    each with the words that say what kind of input was bad. Bugs (AttributeError, TypeError,
    KeyError in our code) are not among them and stay loud."""
    import pickle
    import zipfile

    import gymnasium
    import yaml

    return (
        (gymnasium.error.Error, ""),
        (yaml.YAMLError, "not valid YAML: "),
        (zipfile.BadZipFile, "a damaged or incomplete zip file (model.zip?): "),
        (EOFError, "a file ended too early (damaged or incomplete?): "),
        (pickle.UnpicklingError, "a damaged file (it could not be unpickled): "),
    )


def _os_error_text(err: BaseException) -> str:
    """An error's line; an OSError's as "FILE: what" (a full disk's message names the
    directory itself), not Python's "[Errno N] what: 'FILE'"."""
    if isinstance(err, OSError) and err.strerror:
        if err.filename is None:
            return err.strerror
        also = "" if err.filename2 is None else f" -> {err.filename2}"
        return f"{err.filename}{also}: {err.strerror}"
    return str(err)


def _library_line(err: BaseException) -> str:
    """A library error in one line; a YAML error with the file (when the parser read one),
    the line and the column, without the parser's excerpt of the text."""
    import yaml

    if isinstance(err, yaml.YAMLError):
        from robolab.training.runs import yaml_reason

        name = str(getattr(getattr(err, "problem_mark", None), "name", "") or "")
        return ("" if name.startswith("<") or not name else f"{name}: ") + yaml_reason(err)
    return _one_line(err)


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__


def run_json(*argv: str) -> dict[str, Any]:
    """``robolab ARGV --json`` in this process, and the one JSON object it prints: how the
    benchmarks measure what a user gets. A command that fails raises RuntimeError."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([*argv, "--json"])
    if code != 0:
        raise RuntimeError(f"robolab {' '.join(argv)} exited with {code}")
    return json.loads(out.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    # key=value settings may come between options (``--env E env_kwargs.robots=2 --algo ppo
    # n_timesteps=2000``): argparse takes only the first run of them as the positional.
    settings = [a for a in extra if "=" in a and not a.startswith("-")]
    if settings and isinstance(getattr(args, "overrides", None), list):
        args.overrides += settings
        extra = [a for a in extra if a not in settings]
    if extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    library = _library_errors()
    try:
        with sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except CLIError as err:
        print(f"robolab {args.command}: error: {err}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError, OSError) as err:
        print(f"robolab {args.command}: error: {_os_error_text(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        how = "terminated" if isinstance(err, Terminated) else "interrupted"
        print(f"robolab {args.command}: {how}; files written so far are kept", file=sys.stderr)
        return 143 if isinstance(err, Terminated) else 130
    except tuple(kind for kind, _ in library) as err:
        what = next(words for kind, words in library if isinstance(err, kind))
        print(f"robolab {args.command}: error: {what}{_library_line(err)}", file=sys.stderr)
        return 2


