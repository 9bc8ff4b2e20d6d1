"""The benchmarks' one writer: a measurement as one JSON line on stdout and appended to
``benchmarks/results/<script>.jsonl`` with when, where and on which commit it was measured.

Imported by the scripts beside it (``from _record import record``); running it does nothing.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from robolab.fileio import atomic_write_text

RESULTS = Path(__file__).resolve().parent / "results"


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=RESULTS.parent, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip()


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def context() -> dict[str, Any]:
    """Date (UTC), commit (``-dirty`` with uncommitted changes), machine and command line."""
    commit = _git("rev-parse", "--short", "HEAD")
    if commit is not None and _git("status", "--porcelain", "--untracked-files=no"):
        commit += "-dirty"
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": commit,
        "machine": {
            "cores": os.cpu_count(),
            "cpu": _cpu_model(),
            "python": platform.python_version(),
        },
        "command": " ".join(["python", *sys.argv]),
    }


def record(script: str, **measurement: Any) -> dict[str, Any]:
    """Print ``measurement`` with :func:`context` as one JSON line and append it to
    ``results/<script>.jsonl`` (the file is replaced whole, never left half-written)."""
    line = json.dumps({"benchmark": script, **measurement, **context()})
    print(line, flush=True)
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{script}.jsonl"
    before = path.read_text() if path.is_file() else ""
    atomic_write_text(path, before + line + "\n")
    return json.loads(line)
