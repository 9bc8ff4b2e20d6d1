"""Argument checks shared by every package: one message shape for a number out of range,
and one for a name that does not exist (with the nearest, "did you mean ...?")."""

from __future__ import annotations

import difflib
import inspect
import math
import os
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

__all__ = [
    "MAX_EPISODE_STEPS",
    "MAX_SEED",
    "accepted_arguments",
    "check_count",
    "check_in_memory",
    "check_kwargs",
    "check_names",
    "check_number",
    "check_rewards",
    "check_seed",
    "did_you_mean",
    "format_bytes",
    "is_real",
    "memory_limit",
]


def did_you_mean(name: Any, known: Iterable[Any]) -> str:
    """`` (did you mean 'x'?)`` for the nearest of ``known`` to ``name``, or ``""``."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_names(given: Iterable[Any], known: Iterable[Any], owner: str, noun: str = "key") -> None:
    """A ValueError for the first of ``given`` that is not in ``known``, with the nearest
    and the full list::

        check_names({"bin": 3}, ["low", "high", "bins", "edges"], "bins")
        # ValueError: bins has no key 'bin' (did you mean 'bins'?); it takes low, high, bins, edges
    """
    known = list(known)
    for name in given:
        if name not in known:
            raise ValueError(
                f"{owner} has no {noun} {name!r}{did_you_mean(name, known)}; it takes "
                f"{', '.join(str(k) for k in known) or 'none'}"
            )


def accepted_arguments(target: Callable[..., Any]) -> list[str] | None:
    """The keyword arguments a class or function takes, in order; None when it takes any.

    A class whose ``__init__`` passes ``**kwargs`` on to its base's is followed up its bases
    (an env that forwards to the env it refines takes that one's arguments too).
    """
    chain: list[Any] = [target]
    if inspect.isclass(target):
        chain = [c.__init__ for c in target.__mro__ if "__init__" in vars(c)]
    names: list[str] = []
    for function in chain:
        try:
            parameters = inspect.signature(function).parameters.values()
        except (TypeError, ValueError):  # a builtin without a signature
            return None
        more = False
        for p in parameters:
            if p.kind is p.VAR_KEYWORD:
                more = True
            elif p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self":
                if p.name not in names:
                    names.append(p.name)
        if not more:
            return names
        if function is object.__init__:
            break
    return None


def check_kwargs(
    target: Callable[..., Any],
    kwargs: Any,
    owner: str,
    supplied: Iterable[str] = (),
    also: Iterable[str] = (),
) -> None:
    """A ValueError unless ``kwargs`` is a mapping of arguments that ``target`` takes, besides
    the ``supplied`` ones its caller passes itself, or of ``also`` (what the caller takes on
    its behalf); ``owner`` names the setting."""
    if not isinstance(kwargs, dict):
        raise ValueError(f"{owner} must be a mapping of keyword arguments, got {kwargs!r}")
    names = accepted_arguments(target)
    if names is None:
        return
    taken = set(supplied)
    known = [n for n in names if n not in taken] + [n for n in also if n not in names]
    check_names(kwargs, known, owner, "argument")

# Seeds go to NumPy's legacy seeding and to stable-baselines3, which take 0 .. 2**32 - 1.
MAX_SEED = 2**32 - 1
# An episode's time limit (env steps): a day of the cart-pole's 20 ms steps is 4.3 million.
MAX_EPISODE_STEPS = 10_000_000


def is_real(value: Any) -> bool:
    """A real scalar (Python or NumPy int or float, or a 0-d array of one), not a bool."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, float, np.integer, np.floating)):
        return True
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.dtype.kind in "iuf"
    return False


def _as_int(value: Any) -> int | None:
    """``value`` as an int if it is an integer (of any size), else None."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        return int(value)
    return None


def _as_float(value: Any) -> float | None:
    """``value`` as a finite float if it is a real number, else None."""
    if not is_real(value):
        return None
    try:
        x = float(value)
    except OverflowError:  # an int too large for a float
        return None
    return x if math.isfinite(x) else None


def _shown(value: Any) -> str:
    """``repr(value)``, short: a huge integer by its number of digits."""
    text = repr(value)
    if len(text) <= 40:
        return text
    if isinstance(value, int):
        return f"a {len(str(abs(value)))}-digit integer"
    return text[:30] + "..."


def _num(x: float) -> str:
    """A bound as written: whole numbers in full (4294967295, not 4.29497e+09)."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e18 else f"{x:g}"


def _bound_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{_num(low)}, {_num(high)}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {_num(low)}"
    if high is not None:
        return f"{'<' if high_open else '<='} {_num(high)}"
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
    expected = (
        ("an integer" if integer else "a finite number")
        if not bounds
        else (f"{'an integer' if integer else 'a number'} {bounds}")
    )
    x: float | int | None = _as_int(value) if integer else _as_float(value)
    ok = x is not None
    if ok:
        # An int is compared as an int: 10**400 is out of range, not an overflow.
        ok = not (
            (low is not None and (x <= low if low_open else x < low))
            or (high is not None and (x >= high if high_open else x > high))
        )
    if not ok:
        raise ValueError(f"{name} must be {expected}, got {_shown(value)}")
    return x  # type: ignore[return-value]


def check_count(name: str, value: Any, high: int, low: int = 1, *, what: str = "") -> int:
    """``value`` as an int in ``[low, high]``: below ``low`` as :func:`check_number` says it,
    above ``high`` with the bound and why it is there (``what``)::

        check_count("frame_skip", 10**9, 1000, what="physics steps per env step")
        # ValueError: frame_skip must be at most 1000 (physics steps per env step),
        # got 1000000000
    """
    count = int(check_number(name, value, low, integer=True))
    if count > high:
        why = f" ({what})" if what else ""
        raise ValueError(f"{name} must be at most {high}{why}, got {_shown(value)}")
    return count


def check_seed(value: Any, name: str = "seed") -> int:
    """A seed: an integer in [0, :data:`MAX_SEED`]."""
    return check_count(
        name, value, MAX_SEED, 0, what="NumPy and stable-baselines3 take seeds below 2**32"
    )


def check_rewards(rewards: Any, defaults: dict[str, float]) -> dict[str, float]:
    """``defaults`` with the weights ``rewards`` (a dict, or None) overrides, each a finite
    number; a name not in ``defaults`` is refused with the names there are."""
    if rewards is not None and not isinstance(rewards, dict):
        raise ValueError(f"rewards must be a dict of reward weights, got {rewards!r}")
    unknown = sorted(set(rewards or {}) - set(defaults), key=str)
    if unknown:
        raise ValueError(
            f"unknown reward weight {unknown[0]!r}{did_you_mean(unknown[0], defaults)}; the "
            f"weights are {', '.join(sorted(defaults))}"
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
