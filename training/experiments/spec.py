"""What a sweep spec and an estimator sweep's spec share: their error, their size limit and
how a value becomes an axis of choices."""

from __future__ import annotations

import json
from typing import Any

from robolab.training.config import ConfigError

__all__ = ["MAX_TRIALS", "SpecError", "axis"]

# A sweep's size: trials.csv is rewritten as each trial ends and every trial is checked
# before the first runs, so a sweep of more is several sweeps (or a typo: seeds: 100000000).
MAX_TRIALS = 10_000


class SpecError(ConfigError):
    """A sweep spec that cannot run: named key, what is wrong, what to do."""


def axis(name: str, value: Any) -> list[Any]:
    """A spec value as a list of choices (a scalar is one choice); an empty list is refused."""
    choices = list(value) if isinstance(value, list) else [value]
    if not choices:
        raise SpecError(f"{name} is an empty list; give at least one value")
    if len(choices) > MAX_TRIALS:
        raise SpecError(
            f"{name} lists {len(choices)} values, and a sweep runs at most {MAX_TRIALS} trials; "
            "give fewer values or split the sweep into several specs"
        )
    seen: set[str] = set()
    for choice in choices:
        text = json.dumps(choice, sort_keys=True, default=str)
        if text in seen:
            raise SpecError(f"{name} lists {choice!r} twice; give each value once")
        seen.add(text)
    return choices
