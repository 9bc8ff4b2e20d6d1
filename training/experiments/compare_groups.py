"""The groups of ``robolab compare``: which trials are compared together, and on what scale.

A group is the trials with the same values of the grouping keys: by default env and algo
(estimators: estimator), or the settings ``by`` names. A group never mixes envs on their raw
scales (a cart-pole's return of ~100 beside a grid room's 0.15 would average into a number
that means neither), so when the trials span several envs and the keys do not name ``env``,
``env`` is added to them.

Envs are pooled only on normalised scores, rliable's convention for a suite of tasks: with
``normalize="min-max"`` each env's scores (and the evaluations of its learning curves) are
mapped to ``(x - low) / (high - low)``, where ``low`` and ``high`` are the lowest and highest
score among that env's runs being compared (0 is the worst of them, 1 the best), or a range
given for the env (``ranges``: rliable normalises by a random policy's score and a reference
score). The envs of a group are then rliable's tasks, the default groups are by algo alone,
and every group needs the same number of runs of each env (a runs x tasks matrix). The
normalisation and each env's range are written into the output.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from robolab.training.experiments.compare_inputs import SKIP_HINT, LeftOut, Trial

__all__ = ["NORMALIZATIONS", "equal_runs", "group", "matrix", "normalize"]

NORMALIZATIONS = ("min-max",)


def _short(env: Any) -> str:
    return str(env).split("/")[-1]


def _find_env(name: str, envs: Sequence[str]) -> str:
    """The env of ``envs`` that ``name`` names (its id, or the id without its namespace)."""
    for env in envs:
        if name in (env, _short(env)):
            return env
    close = difflib.get_close_matches(name, [*envs, *map(_short, envs)], n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ValueError(
        f"normalisation range for {name!r}: no compared run is of that env{hint}; the envs "
        f"are {', '.join(envs)}"
    )


def normalize(
    trials: list[Trial],
    method: str,
    ranges: dict[str, tuple[float, float]] | None = None,
) -> tuple[list[Trial], dict[str, Any]]:
    """``trials`` with every score and evaluation normalised per env (see the module
    docstring), and what was done: ``{"method", "ranges": {env: {"low", "high", "from"}}}``."""
    if method not in NORMALIZATIONS:
        raise ValueError(f"normalize must be one of {', '.join(NORMALIZATIONS)}, got {method!r}")
    envs = sorted({t.task for t in trials})
    given = {_find_env(name, envs): pair for name, pair in (ranges or {}).items()}
    spans: dict[str, dict[str, Any]] = {}
    for env in envs:
        scores = [t.score for t in trials if t.task == env]
        if env in given:
            low, high = (float(x) for x in given[env])
            if not (math.isfinite(low) and math.isfinite(high) and high > low):
                raise ValueError(
                    f"normalisation range of {env}: LOW:HIGH must be finite with HIGH > LOW, "
                    f"got {low:g}:{high:g}"
                )
        else:
            low, high = min(scores), max(scores)
            if high <= low:
                raise ValueError(
                    f"min-max normalisation of {env}: its {len(scores)} runs all score "
                    f"{low:g}, so they give no range; give its range with --normalize-range "
                    f"{_short(env)}=LOW:HIGH (e.g. a random policy's score and the best)"
                )
        spans[env] = {"low": low, "high": high, "from": "given" if env in given else "runs"}
    out = []
    for t in trials:
        low, high = spans[t.task]["low"], spans[t.task]["high"]

        def scale(x: float, low: float = low, high: float = high) -> float:
            return (x - low) / (high - low)

        curve = [(ts, ep, scale(v)) for ts, ep, v in t.curve]
        out.append(replace(t, score=scale(t.score), raw_score=t.score, curve=curve))
    return out, {"method": method, "ranges": spans}


def _keys(
    kind: str, by: Sequence[str], tasks: set[str], normalized: bool
) -> tuple[list[str], bool]:
    """The grouping keys, and whether ``env`` was added to keep envs apart."""
    if by:
        keys = list(by)
    elif kind == "estimator":
        keys = ["estimator"]
    else:
        keys = ["algo"] if normalized else ["env", "algo"]
    if kind == "estimator" and "estimator" not in keys:
        keys = ["estimator", *keys]
    split = not normalized and "env" not in keys and len(tasks) > 1
    return (["env", *keys] if split else keys), split


def _label(values: Sequence[Any], keys: Sequence[str], default: bool, split: bool) -> str:
    if default:
        return " ".join(_short(v) for v in values)
    return ", ".join(
        f"{k}={_short(v) if split and i == 0 else v}"
        for i, (k, v) in enumerate(zip(keys, values, strict=True))
    )


def group(
    trials: list[Trial], left_out: list[LeftOut], by: Sequence[str], normalized: bool
) -> tuple[dict[str, list[Trial]], dict[str, int], bool]:
    """The groups (sorted by label), how many trials each found (scored and left out; each
    left-out trial whose settings are known gets its ``group``), and whether ``env`` was
    added to the keys."""
    kind = trials[0].kind
    tasks = {t.task for t in trials} | {i.task for i in left_out if i.task is not None}
    keys, split = _keys(kind, by, tasks, normalized)
    known = sorted({k for t in trials for k in t.settings})
    for key in by:
        if not any(key in t.settings for t in trials):
            close = difflib.get_close_matches(key, known, n=3)
            hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
            raise ValueError(
                f"--by {key}: no trial has that setting{hint}; settings are dotted keys of "
                "config.yaml (e.g. algo, alpha, env_kwargs.layout) or columns of trials.csv"
            )

    def label(settings: dict[str, Any], task: str | None) -> str:
        values = [task if k == "env" and task else settings.get(k, "-") for k in keys]
        return _label(values, keys, not by, split)

    groups: dict[str, list[Trial]] = {}
    for trial in trials:
        groups.setdefault(label(trial.settings, trial.task), []).append(trial)
    found = {name: len(g) for name, g in groups.items()}
    for item in left_out:
        if item.settings is not None:
            item.group = label(item.settings, item.task)
            found[item.group] = found.get(item.group, 0) + 1
    return dict(sorted(groups.items())), found, split


def matrix(group: list[Trial]) -> tuple[np.ndarray, list[str]]:
    """The group's (runs x tasks) matrix, runs in path order (:func:`equal_runs` makes the
    tasks' run counts equal)."""
    tasks: dict[str, list[float]] = {}
    for trial in sorted(group, key=lambda t: str(t.path)):
        tasks.setdefault(trial.task, []).append(trial.score)
    names = sorted(tasks)
    return np.array([tasks[name] for name in names], dtype=float).T, names


def equal_runs(
    groups: dict[str, list[Trial]], skip_bad: bool
) -> tuple[dict[str, list[Trial]], list[LeftOut]]:
    """Each group with the same number of runs of each of its envs (a normalised group's
    runs x tasks matrix): unequal counts are an error, or with ``skip_bad`` the runs beyond
    the smallest count (the last by path) are left out."""
    out: dict[str, list[Trial]] = {}
    left: list[LeftOut] = []
    for name, trials in groups.items():
        per_task: dict[str, list[Trial]] = {}
        for trial in sorted(trials, key=lambda t: str(t.path)):
            per_task.setdefault(trial.task, []).append(trial)
        n = min(len(v) for v in per_task.values())
        if all(len(v) == n for v in per_task.values()):
            out[name] = trials
            continue
        counts = ", ".join(f"{len(v)} of {_short(env)}" for env, v in sorted(per_task.items()))
        if not skip_bad:
            raise ValueError(
                f"group {name!r} has {counts}: a normalised group needs the same number of "
                f"runs of each env (rliable's runs x tasks matrix); compare as many seeds of "
                f"each env, {SKIP_HINT} (the runs beyond the smallest count, last by path)"
            )
        kept = {id(t) for v in per_task.values() for t in v[:n]}
        out[name] = [t for t in trials if id(t) in kept]
        for t in trials:
            if id(t) not in kept:
                reason = (
                    f"{t.path} is beyond the {n} runs of each env that group {name!r} takes "
                    f"({counts})"
                )
                left.append(LeftOut(t.path, reason, "", True, t.settings, t.task, name))
    return out, left
