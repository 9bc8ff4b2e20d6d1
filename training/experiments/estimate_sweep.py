"""Estimator sweeps: ``robolab estimate`` settings with lists, each combination one trial.

A spec with an ``estimate:`` mapping (instead of ``env``/``algo``/``overrides``) sweeps
estimator comparisons::

    estimate:
      env: robolab/CartPoleContinuous-v0   # one id or a list (a cart-pole or robolab/Cleaner-v0)
      estimators: kf,ukf,fd                # the set each trial compares (a list of names is
                                           # also one set; a list of sets is an axis)
      runs: 20                             # Monte Carlo runs (robolab estimate --runs)
      steps: 200
      noise_scale: [0.5, 1.0, 2.0]         # a list is an axis
      mode: open-loop                      # cart-pole only: open-loop or closed-loop
      sigma_force: 1.0                     # cart-pole only (N)
      lmmse_controls: true                 # cart-pole only (false: --lmmse-no-controls)
      layout: seed-room-a                  # robolab/Cleaner-v0 only
    seeds: 5                               # robolab estimate --seed: a count or a list

The keys are ``robolab estimate``'s options (with underscores); a key left out takes the
command's default (:data:`DEFAULTS`). A trial runs the code of ``robolab estimate`` (the
entry points below, named as strings: ``training`` does not import ``estimation``) into its
directory of the sweep, ``<env>__estimate__<seed>__<h>``, which then holds what
``robolab estimate --out`` writes (``comparison.json``, ``comparison.csv``, the plots) and
``trial.json``. Its row in ``trials.csv`` has the usual columns (``algo`` is ``estimate``,
``overrides`` the trial's ``robolab estimate`` options) and, per estimator ``E`` and state
component ``c``, ``rmse.E.c`` and ``anees.E``.

Everything is checked before any trial runs: unknown keys and estimators (with the nearest
name), empty lists, numbers out of range, a setting that does not apply to the env.
"""

from __future__ import annotations

import contextlib
import importlib
from pathlib import Path
from typing import Any

import robolab
from robolab.checks import check_number, did_you_mean
from robolab.fileio import DirectoryLock
from robolab.training import runs
from robolab.training.experiments.spec import SpecError, axis

__all__ = [
    "ALGO",
    "CLEANER",
    "DEFAULTS",
    "KEYS",
    "check",
    "command_words",
    "parse_estimate",
    "result_columns",
    "run",
    "summarize",
]

ALGO = "estimate"  # the algo column of an estimator trial
CLEANER = "robolab/Cleaner-v0"
KEYS = (
    "env",
    "estimators",
    "runs",
    "steps",
    "noise_scale",
    "mode",
    "sigma_force",
    "lmmse_controls",
    "layout",
)
# robolab estimate's defaults (robolab/cli.py; tests/training/test_estimate_sweep.py checks).
DEFAULTS: dict[str, Any] = {
    "env": "robolab/CartPoleContinuous-v0",
    "runs": 50,
    "steps": 500,
    "noise_scale": 1.0,
    "mode": "open-loop",
    "layout": "seed-room-a",
}
_CARTPOLE_ONLY = ("mode", "sigma_force", "lmmse_controls")
_CLEANER_ONLY = ("layout",)
# Entry points in estimation, named as strings (see DESIGN.md: sweep imports no estimation).
_COMPARE = "robolab.estimation.compare:compare"
_COMPARE_CLEANER = "robolab.estimation.compare:compare_cleaner"
_MODES = "robolab.estimation.compare:MODES"
_CHECK_MEMORY = "robolab.estimation.metrics:check_memory"
_CARTPOLE_ESTIMATORS = "robolab.estimation.filters:ESTIMATORS"
_CARTPOLE_DEFAULT_ESTIMATORS = "robolab.estimation.compare:DEFAULT_ESTIMATORS"
_CLEANER_ESTIMATORS = "robolab.estimation.localization:LOCALIZERS"
_CARTPOLE_STATES = "robolab.estimation.models:STATE_NAMES"
_CLEANER_STATES = "robolab.estimation.localization:STATE_NAMES"
_CLEANER_DEFAULT_ESTIMATORS = ("dr", "ekf", "ukf")  # compare_cleaner's default


def entry(name: str) -> Any:
    """``"module:attribute"`` imported."""
    module, _, attribute = name.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _cartpoles() -> list[str]:
    return [i for i, (e, _, _) in robolab.ENV_IDS.items() if e.endswith(":CartPoleEnv")]


def _estimator_set(value: Any) -> str | None:
    """A set of estimator names as one comma-separated string, or None if it is not one."""
    if isinstance(value, str):
        names = [s.strip() for s in value.split(",")]
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        names = [s.strip() for s in value]
    else:
        return None
    return ",".join(names)


def parse_estimate(raw: dict[str, Any], where: str) -> tuple[list[str], dict[str, list[Any]]]:
    """The ``estimate:`` mapping as (envs, settings): each key's list of choices, in the
    spec's order (``estimators`` as comma-separated sets). Shapes only; :func:`check` checks
    the values."""

    if not isinstance(raw, dict) or not raw:
        raise SpecError(
            f"{where}: estimate is a mapping of robolab estimate settings ({', '.join(KEYS)})"
        )
    for key in raw:
        if key not in KEYS:
            raise SpecError(
                f"{where}: estimate.{key}: robolab estimate has no setting {key!r}"
                f"{did_you_mean(str(key).replace('-', '_'), KEYS)}; its settings are {', '.join(KEYS)}"
            )
    envs = axis("estimate.env", raw.get("env", DEFAULTS["env"]))
    settings: dict[str, list[Any]] = {}
    for key, value in raw.items():
        if key == "env":
            continue
        if key == "estimators":
            one = _estimator_set(value)
            if one is not None:
                choices = [one]
            else:  # a list of sets: an axis
                choices = axis("estimate.estimators", value)
                sets = [_estimator_set(c) for c in choices]
                if any(s is None for s in sets):
                    raise SpecError(
                        f"{where}: estimate.estimators is a set of names (kf,ukf or [kf, ukf]) "
                        f"or a list of such sets, got {value!r}"
                    )
                choices = axis("estimate.estimators", sets)
            settings[key] = choices
        else:
            settings[key] = axis(f"estimate.{key}", value)
    return envs, settings


def _known_estimators(env: str) -> tuple[str, ...]:
    return tuple(entry(_CLEANER_ESTIMATORS if env == CLEANER else _CARTPOLE_ESTIMATORS))


def default_estimators(env: str) -> tuple[str, ...]:
    if env == CLEANER:
        return _CLEANER_DEFAULT_ESTIMATORS
    return tuple(entry(_CARTPOLE_DEFAULT_ESTIMATORS))


def _estimators_of(env: str, settings: dict[str, Any]) -> list[str]:
    given = settings.get("estimators")
    return list(default_estimators(env)) if given is None else given.split(",")


def check(envs: list[str], settings: dict[str, list[Any]], where: str) -> None:
    """Refuse, before anything runs, what ``robolab estimate`` would refuse for any
    combination (the product is checked value by value: each check concerns one key)."""

    ids = [*_cartpoles(), CLEANER]
    for env in envs:
        if env not in ids:
            raise SpecError(
                f"{where}: estimate.env: {env!r} is not an env robolab estimate compares "
                f"estimators on{did_you_mean(str(env), ids)}; those are {', '.join(ids)}"
            )
        cleaner = env == CLEANER
        for key in settings:
            if key in (_CARTPOLE_ONLY if cleaner else _CLEANER_ONLY):
                what = "the cart-pole" if cleaner else CLEANER
                raise SpecError(
                    f"{where}: estimate.{key} applies to {what} only, and this sweep compares "
                    f"on {env}; drop it or sweep that env in a spec of its own"
                )
        known = _known_estimators(env)
        for chosen in settings.get("estimators", [None]):
            names = list(default_estimators(env)) if chosen is None else chosen.split(",")
            if not all(names):
                raise SpecError(f"{where}: estimate.estimators has an empty name in {chosen!r}")
            for name in names:
                if name not in known:
                    raise SpecError(
                        f"{where}: estimate.estimators: unknown estimator {name!r}"
                        f"{did_you_mean(name, known)}; on {env} they are {', '.join(known)}"
                    )
            repeated = sorted({n for n in names if names.count(n) > 1})
            if repeated:
                raise SpecError(
                    f"{where}: estimate.estimators lists {', '.join(repeated)} twice in {chosen!r}"
                )
    rules = {
        "runs": {"low": 1, "integer": True},
        "steps": {"low": 1, "integer": True},
        "noise_scale": {"low": 0, "low_open": True},
        "sigma_force": {"low": 0, "low_open": True},
    }
    for key, values in settings.items():
        for value in values:
            try:
                if key in rules:
                    if isinstance(value, bool):
                        raise ValueError(f"{key} must be a number, got {value!r}")
                    check_number(key, value, **rules[key])
                elif key == "mode":
                    modes = tuple(entry(_MODES))
                    if value not in modes:
                        raise ValueError(
                            f"unknown mode {value!r}{did_you_mean(str(value), modes)}; the modes "
                            f"are {', '.join(modes)}"
                        )
                elif key == "lmmse_controls":
                    if not isinstance(value, bool):
                        raise ValueError(f"lmmse_controls is true or false, got {value!r}")
                elif key == "layout":
                    from robolab.generate import load_layout

                    if not isinstance(value, str):
                        raise ValueError(f"layout is a room's name or map, got {value!r}")
                    load_layout(value)
            except (ValueError, OSError) as err:
                raise SpecError(f"{where}: estimate.{key}: {' '.join(str(err).split())}") from None
    _check_memory(envs, settings, where)


def _check_memory(envs: list[str], settings: dict[str, list[Any]], where: str) -> None:
    """The largest trial's runs x steps against the machine's memory, as ``robolab estimate``
    checks them when it starts (here before any trial does), by the least it records per run
    and step: the cart-pole's trajectories and one estimator (38 floats); on the cleaner the
    true pose and each estimator's x, P and NIS."""

    runs = max(settings.get("runs", [DEFAULTS["runs"]]))
    steps = max(settings.get("steps", [DEFAULTS["steps"]]))
    for env in envs:
        if env == CLEANER:
            most = max(
                len(_estimators_of(env, {"estimators": e}))
                for e in settings.get("estimators", [None])
            )
            floats = 3 + 14 * most
        else:
            floats = 38
        try:
            entry(_CHECK_MEMORY)(runs, steps, floats)
        except ValueError as err:
            raise SpecError(f"{where}: estimate on {env}: {err}") from None


def command_words(settings: dict[str, Any]) -> list[str]:
    """A trial's settings as ``robolab estimate`` options (env and seed aside)."""
    words = []
    for key, value in settings.items():
        if key == "lmmse_controls":
            if not value:
                words.append("--lmmse-no-controls")
            continue
        words.append(f"--{key.replace('_', '-')} {value}")
    return words


def result_columns(envs: list[str], settings: dict[str, list[Any]]) -> list[str]:
    """``rmse.E.c`` per estimator and component, then ``anees.E``, for every env and set."""
    rmse: list[str] = []
    anees: list[str] = []
    for env in envs:
        states = entry(_CLEANER_STATES if env == CLEANER else _CARTPOLE_STATES)
        for chosen in settings.get("estimators", [None]):
            names = default_estimators(env) if chosen is None else chosen.split(",")
            for name in names:
                rmse += [c for c in (f"rmse.{name}.{s}" for s in states) if c not in rmse]
                anees += [c for c in [f"anees.{name}"] if c not in anees]
    return rmse + anees


def run(env: str, seed: int, settings: dict[str, Any], run_dir: Path) -> None:
    """``robolab estimate --env ENV --seed SEED <settings> --out RUN_DIR``, in this process;
    the directory is locked while it is written (so a rerun cannot clear it under us)."""
    chosen = dict(DEFAULTS) | dict(settings)
    chosen.pop("env")
    kwargs: dict[str, Any] = {
        "runs": chosen["runs"],
        "steps": chosen["steps"],
        "noise_scale": chosen["noise_scale"],
        "seed": seed,
    }
    if "estimators" in chosen:
        kwargs["estimators"] = chosen["estimators"]
    run_dir.mkdir(parents=True, exist_ok=True)
    with DirectoryLock(run_dir, what="estimator trial"):
        if env == CLEANER:
            result = entry(_COMPARE_CLEANER)(chosen["layout"], **kwargs)
        else:
            if "sigma_force" in chosen:
                kwargs["sigma_force"] = chosen["sigma_force"]
            result = entry(_COMPARE)(
                env,
                **kwargs,
                mode=chosen["mode"],
                lmmse_controls=chosen.get("lmmse_controls", True),
            )
        result.write(run_dir)


def summarize(run_dir: str | Path) -> dict[str, Any]:
    """The row's figures from a trial's ``comparison.json``: RMSE per estimator and
    component, ANEES per estimator."""
    data = runs.read_json(Path(run_dir) / "comparison.json", "run the trial again")
    row: dict[str, Any] = {}
    anees: dict[str, Any] = {}
    for name, result in (data.get("estimators") or {}).items():
        for component, value in (result.get("rmse") or {}).items():
            row[f"rmse.{name}.{component}"] = value
        anees[f"anees.{name}"] = result.get("anees")
    return row | anees


def preload() -> None:
    """Import the comparison code once, before a pool forks its workers."""
    with contextlib.suppress(ImportError):
        entry(_COMPARE)
