"""Child processes of a process, read from Linux's /proc: for tests that check that every
process a command starts ends with it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def descendants(pid: int) -> list[int]:
    """Every living process below ``pid`` (children, theirs, ...)."""
    found: list[int] = []
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = list(Path(f"/proc/{parent}/task").iterdir())
        except FileNotFoundError:
            continue
        for task in tasks:
            try:
                kids = [int(p) for p in (task / "children").read_text().split()]
            except FileNotFoundError:
                continue
            found += kids
            todo += kids
    return found


def command_line(pid: int) -> str:
    """The process's command line ('' once it has gone)."""
    try:
        return (Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")).decode()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not count)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def start_robolab(*argv: str, cwd: Path) -> subprocess.Popen:
    """``robolab ARGV`` in a new process, this checkout first on the path, with Ctrl-C's
    default action (a suite started in the background of a shell ignores SIGINT, and a
    child would inherit that: a test's Ctrl-C would then do nothing)."""
    return subprocess.Popen(
        [sys.executable, "-m", "robolab.cli", *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        preexec_fn=default_sigint,
    )


def default_sigint() -> None:
    """Give this (child) process Ctrl-C's default action: for a Popen's preexec_fn."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_until(proc: subprocess.Popen, ready: Callable[[], bool], what: str) -> None:
    """Poll ``ready`` until it holds; fail with the process's stderr if the process ends
    first. The deadline only catches a hang: a busy CI machine can take minutes."""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if ready():
            return
        time.sleep(0.05)
    proc.kill()
    _, err = proc.communicate()
    raise AssertionError(f"never saw {what}: {err[-3000:]}")


def eventually(condition: Callable[[], bool], what: str) -> None:
    """Poll ``condition`` until it holds; the deadline only catches a process that never
    ends (a busy machine can take minutes)."""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"{what} did not happen within 300 s")
