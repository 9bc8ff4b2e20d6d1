"""The benchmarks' one writer: a measurement as one JSON line on stdout and appended to
``benchmarks/results/<script>.jsonl`` with when, where and on which commit it was measured.

Imported by the scripts beside it (``from _record import record``); running it does nothing.
Each line carries, after the measurement's own fields:

* ``date``: when the line was written (UTC, ISO 8601);
* ``started``: when the process that wrote it started, the same for every line of one run
  (``make results`` groups a run's lines by it);
* ``commit``: the short hash of ``HEAD``, with ``-dirty`` when tracked files other than
  ``benchmarks/results/`` differ from it (the results a run appends do not make it dirty);
* ``machine``: logical cores, CPU model, Python version;
* ``command``: the script's command line as run from the repository's top
  (``python benchmarks/<script>.py ARGS``).

Smoke runs and tests print without appending: ``--no-record`` (a script's parser gets it from
:func:`add_arguments`) or ``ROBOLAB_NO_RECORD=1`` in the environment.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from robolab.fileio import atomic_write_text

RESULTS = Path(__file__).resolve().parent / "results"
NO_RECORD = "ROBOLAB_NO_RECORD"
STARTED = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
_disabled = False


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip()


def commit(root: Path) -> str | None:
    """``HEAD``'s short hash in the repository at ``root``, ``-dirty`` when a tracked file
    outside ``benchmarks/results/`` has uncommitted changes; None outside a repository."""
    head = _git(root, "rev-parse", "--short", "HEAD")
    if head is None:
        return None
    changed = _git(
        root,
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
        ":/",
        ":(top,exclude)benchmarks/results",
    )
    return head + "-dirty" if changed else head


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def command(argv: list[str] | None = None) -> str:
    """The command line as typed from the repository's top, whatever the working directory."""
    argv = sys.argv if argv is None else argv
    return shlex.join(["python", f"benchmarks/{Path(argv[0]).name}", *argv[1:]])


@functools.cache
def _where() -> dict[str, Any]:
    # Once per process: the code that runs is the code the process started with.
    return {
        "commit": commit(RESULTS.parent),
        "machine": {
            "cores": os.cpu_count(),
            "cpu": _cpu_model(),
            "python": platform.python_version(),
        },
    }


def context() -> dict[str, Any]:
    """Date (UTC), the process's start, commit, machine and command line."""
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "started": STARTED,
        **_where(),
        "command": command(),
    }


def enabled() -> bool:
    """Whether :func:`record` appends to the results (not under ``--no-record`` or
    ``ROBOLAB_NO_RECORD=1``)."""
    return not _disabled and os.environ.get(NO_RECORD, "") in ("", "0")


class _NoRecord(argparse.Action):
    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=False, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        global _disabled
        _disabled = True
        setattr(namespace, self.dest, True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Give a benchmark's parser ``--no-record``: print the lines, append none."""
    parser.add_argument(
        "--no-record",
        action=_NoRecord,
        help=f"print the JSON lines without appending them to {RESULTS.name}/ (also {NO_RECORD}=1)",
    )


def record(script: str, **measurement: Any) -> dict[str, Any]:
    """Print ``measurement`` with :func:`context` as one JSON line and, unless recording is
    off (:func:`enabled`), append it to ``results/<script>.jsonl`` (the file is replaced
    whole, never left half-written). The context's fields come last and win: a command a
    measurement ran goes under a name of its own (``train_command``)."""
    line = json.dumps({"benchmark": script, **measurement, **context()})
    print(line, flush=True)
    if enabled():
        RESULTS.mkdir(exist_ok=True)
        path = RESULTS / f"{script}.jsonl"
        before = path.read_text() if path.is_file() else ""
        atomic_write_text(path, before + line + "\n")
    return json.loads(line)
