"""Argument checks shared by every package: one message shape for a number out of range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["check_number", "check_rewards", "is_real"]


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
