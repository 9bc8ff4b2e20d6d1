"""Argument checks shared by every package: one message shape for a number out of range."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

__all__ = [
    "check_in_memory",
    "check_number",
    "check_rewards",
    "format_bytes",
    "is_real",
    "memory_limit",
]


def is_real(value: Any) -> bool:
    """A real scalar (Python or NumPy int or float, or a 0-d array of one), not a bool."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, float, np.integer, np.floating)):
        return True
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.dtype.kind in "iuf"
    return False


def _bound_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}"
    return ""


def check_number(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    integer: bool = False,
    low_open: bool = False,
    high_open: bool = False,
) -> float | int:
    """``value`` as a float (or int with ``integer=True``) if it is finite and within bounds.

    ``low``/``high`` are inclusive unless ``low_open``/``high_open``. Bools, strings,
    complex numbers, NaN and infinities are refused with a :class:`ValueError` that names
    the setting, what it must be and what it got::

        check_number("gamma", 1.5, 0, 1, low_open=True)
        # ValueError: gamma must be a number in (0, 1], got 1.5
    """
    bounds = _bound_text(low, high, low_open, high_open)
    expected = ("an integer" if integer else "a finite number") if not bounds else (
        f"{'an integer' if integer else 'a number'} {bounds}"
    )
    if integer:
        ok = is_real(value) and float(value).is_integer() and np.asarray(value).dtype.kind in "iu"
    else:
        ok = is_real(value) and math.isfinite(float(value))
    if ok:
        x = float(value)
        ok = not (
            (low is not None and (x <= low if low_open else x < low))
            or (high is not None and (x >= high if high_open else x > high))
        )
    if not ok:
        raise ValueError(f"{name} must be {expected}, got {value!r}")
    return int(value) if integer else float(value)


def check_rewards(rewards: Any, defaults: dict[str, float]) -> dict[str, float]:
    """``defaults`` with the weights ``rewards`` (a dict, or None) overrides, each a finite
    number; a name not in ``defaults`` is refused with the names there are."""
    if rewards is not None and not isinstance(rewards, dict):
        raise ValueError(f"rewards must be a dict of reward weights, got {rewards!r}")
    unknown = set(rewards or {}) - set(defaults)
    if unknown:
        raise ValueError(
            f"unknown reward weight(s) {sorted(unknown)}; the weights are {sorted(defaults)}"
        )
    weights = dict(defaults)
    for name, value in (rewards or {}).items():
        weights[name] = check_number(f"rewards[{name!r}]", value)
    return weights


def memory_limit() -> int:
    """The machine's physical memory in bytes: the most one computation may hold."""
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def format_bytes(n: float) -> str:
    """A size in bytes with a binary unit, three significant digits (``29.8 GiB``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TiB"


def check_in_memory(
    name: str,
    value: Any,
    low: int,
    bytes_each: int,
    fixed: int = 0,
    what: str = "its arrays",
    per: str = "each",
) -> int:
    """``value`` checked as an integer count from ``low`` up to the largest whose arrays fit in
    :func:`memory_limit` (``fixed + value * bytes_each`` bytes; ``what`` names them), before
    anything is allocated. The ValueError gives the largest allowed value and why::

        check_in_memory("reps", 10**9, 100, 72, what="the bootstrap's results", per="a resample")
        # ValueError: reps must be an integer from 100 to 351021283, got 1000000000 (the
        # bootstrap's results take 72 bytes a resample: 1000000000 would need 67.1 GiB, more
        # than this machine's 23.5 GiB of memory)
    """
    limit = memory_limit()
    high = max(low, (limit - fixed) // bytes_each)
    try:
        return int(check_number(name, value, low, high, integer=True))
    except ValueError:
        message = f"{name} must be an integer from {low} to {high}, got {value!r}"
        if is_real(value) and float(value) > high:
            need = format_bytes(fixed + float(value) * bytes_each)
            message += (
                f" ({what} take {bytes_each} bytes {per}: {value} would need {need}, more than "
                f"this machine's {format_bytes(limit)} of memory)"
            )
        raise ValueError(message) from None
