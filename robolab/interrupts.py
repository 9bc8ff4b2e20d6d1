"""SIGTERM as an interrupt: while a ``robolab`` command runs, SIGTERM raises
:class:`Terminated` (a KeyboardInterrupt) in the main thread, so the command stops as it does
on Ctrl-C: its context managers end the processes it started (ffmpeg, the plot drawer, the
worker pool) and keep what was written. Without a handler SIGTERM ends Python at once,
cleaning nothing up: ffmpeg would go on writing its temporary file, and a forked child that
holds both ends of its pipe would wait for ever.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["Terminated", "sigterm_as_interrupt"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread where Ctrl-C raises KeyboardInterrupt."""


_FORKS = {"watched": False, "handler": None}


def _fork_with_default_sigterm() -> None:
    """While a command runs, the children it forks (compare's drawer, the sweep's pool) get
    SIGTERM's default action back, so that terminating one ends it. SIGTERM is blocked across
    the fork: one sent before the child has reset it stays pending in the kernel (Python's
    own pending flags, which a new child clears, would lose it) and then ends the child."""

    def active() -> bool:  # inside sigterm_as_interrupt
        return _FORKS["handler"] is not None

    def before() -> None:
        if active():
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})

    def in_parent() -> None:
        if active():
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})

    def in_child() -> None:
        if active():
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})

    if not _FORKS["watched"]:
        os.register_at_fork(before=before, after_in_parent=in_parent, after_in_child=in_child)
        _FORKS["watched"] = True


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` while the block runs (in the main thread; elsewhere
    nothing changes); the handler before is back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return

    def handler(signum: int, frame: Any) -> None:
        signal.signal(signum, signal.SIG_IGN)  # once: the clean-up is not cut short
        raise Terminated

    _fork_with_default_sigterm()
    old = signal.signal(signal.SIGTERM, handler)
    _FORKS["handler"], previous = handler, _FORKS["handler"]
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
        _FORKS["handler"] = previous
