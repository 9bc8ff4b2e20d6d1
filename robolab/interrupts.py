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

__all__ = ["Remembered", "Terminated", "remembered_interrupts", "sigterm_as_interrupt"]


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


class Remembered:
    """The Ctrl-C or SIGTERM that arrived while :func:`remembered_interrupts` was active."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def check(self) -> None:
        """Raise the interrupt that arrived, if one did: KeyboardInterrupt for Ctrl-C,
        :class:`Terminated` for SIGTERM."""
        if self.signum is not None:
            raise Terminated if self.signum == signal.SIGTERM else KeyboardInterrupt


@contextlib.contextmanager
def remembered_interrupts() -> Iterator[Remembered]:
    """Remember each Ctrl-C and SIGTERM while the block runs, then handle it as before.

    Python raises a signal's exception at the next bytecode, wherever that is: inside a
    ``__del__`` or a ctypes callback the exception is printed and dropped ("Exception
    ignored in ...") and the command runs on. A loop that calls :meth:`Remembered.check`
    between steps stops at the next one all the same. In a thread other than the main one
    nothing is remembered (signals reach only the main thread).
    """
    seen = Remembered()
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    previous: dict[int, Any] = {}

    def handler(signum: int, frame: Any) -> None:
        seen.signum = signum
        before = previous[signum]
        if callable(before):
            before(signum, frame)
        elif before == signal.SIG_DFL and signum == signal.SIGINT:
            raise KeyboardInterrupt

    for signum in (signal.SIGINT, signal.SIGTERM):
        before = signal.getsignal(signum)
        if before in (signal.SIG_IGN, None):
            continue  # ignored stays ignored; None: set outside Python
        previous[signum] = before
        signal.signal(signum, handler)
    try:
        yield seen
    finally:
        for signum, before in previous.items():
            if signal.getsignal(signum) is handler:  # not changed since (SIGTERM's once)
                signal.signal(signum, before)
