"""Sweeps: the product of envs, algorithms, seeds and settings, each trial an ordinary run.

``robolab sweep SPEC.yaml [--out DIR] [--workers N] [--address HOST:PORT]`` reads a spec::

    env: robolab/CartPole-v0            # one id or a list
    algo: [q-learning, sarsa]           # one or a list, tabular and deep alike
    seeds: 5                            # a count (0..4) or a list of seeds >= 0
    config: settings.yaml               # optional, as `robolab train --config` (relative to the spec)
    overrides:                          # the key=value settings of `robolab train`; a list is an axis
      episodes: 300                     # tabular trials (timesteps: for deep ones)
      alpha: [0.1, 0.5]
      env_kwargs.reset_noise_scale: [0.01, 0.05]   # or nested: {env_kwargs: {reset_noise_scale: [...]}}
      bins.bins: [[3, 6, 3, 12]]        # a setting whose value is a list: wrap it in a list

A spec with ``estimate:`` (``robolab estimate``'s settings, lists as axes) and ``seeds``
instead is an estimator sweep: :mod:`robolab.training.experiments.estimate_sweep` has its format, its trials and
its columns; the sweep directory, resume, signals and backends are the same.

The sweep is the product of every list; each combination is a trial. Everything is checked
before any trial runs (unknown keys with the nearest name, empty lists, settings each trial's
``robolab train`` would refuse, an algorithm that cannot act in the env). A trial trains with
the code of ``robolab train`` (``train_tabular``/``train_deep`` into a run directory of the
sweep's choosing), so ``robolab evaluate DIR/<trial>`` and the rest take it as any run.

The sweep directory (``--out``, default ``runs/sweeps/<spec name>``) holds:

- ``sweep.yaml``: the spec resolved (lists of envs, algos and seeds, the overrides flat with
  dotted keys, the config file's absolute path) and the trials in order. Rerunning with a
  different spec into the same directory is refused.
- one run directory per trial, ``<env>__<algo>__<seed>__<h>`` (``h``: 8 hex digits of a hash of
  the trial's settings), the layout of ``robolab train``'s runs (``config.yaml``,
  ``metrics.csv``, ``eval.csv``, policies, checkpoints), plus ``trial.json``, written last
  when the trial ended: the trial's row below. A trial counts as done only with a
  ``trial.json`` whose status is ``done``.
- ``trials.csv``: one row a trial, rewritten (atomically) whenever a trial ends. Columns:

  ========================  ===================================================================
  ``index``                 the trial's place in the product (0-based; envs, algos, settings, seeds)
  ``trial``                 the run directory's name, relative to the sweep directory
  ``env``                   as in ``robolab train``
  ``algo``                  as in ``robolab train``
  ``seed``                  as in ``robolab train``
  ``<key>`` per setting     one column per override key (dotted, e.g. ``alpha``,
                            ``env_kwargs.layout``), the value as JSON (strings unquoted)
  ``overrides``             the trial's ``key=value`` words for ``robolab train``, space-separated
  ``status``                ``pending`` (not run yet), ``done``, ``failed``, ``interrupted``
  ``wall_time``             seconds the trial took (its worker's clock; empty if not run)
  ``train_episodes``        training episodes (rows of ``metrics.csv``)
  ``train_timesteps``       training env steps (``metrics.csv``'s last ``timesteps``)
  ``evaluations``           rows of ``eval.csv`` (periodic greedy/deterministic evaluations)
  ``final_return``          mean return of the last evaluation
  ``final_success_rate``    its success rate (empty when the env has no notion of success)
  ``final_coverage``        its mean coverage (cleaner envs; empty otherwise)
  ``best_return``           the highest evaluation mean return (the policy ``evaluate`` uses)
  ``best_episode``          the episode of that evaluation (deep runs: empty)
  ``best_timesteps``        its training timesteps
  ``error``                 a failed trial's one-line error
  ========================  ===================================================================

Rerunning the same command resumes: done trials are kept; failed, interrupted and pending
ones are run again from scratch (their directories are emptied first), each once. Ctrl-C
(or SIGTERM) stops the trials under way after their current episode (they count as
interrupted), writes ``trials.csv`` and exits 130; a second Ctrl-C stops at once.

Backends. Local (default): ``--workers`` processes on this machine (default: the number of
cores), forked once and fed one trial after another (imports paid once), torch held to one
thread; the queue runs deep and longer trials first, and a worker gets its next trial before
the driver rewrites ``trials.csv``. Ray (``--address
HOST:PORT``, ``pip install robolab[ray]``): every trial one Ray task (one CPU) on an
existing cluster whose nodes have robolab installed. A task writes the run directory in the
sweep directory when it sees that directory (a shared disk); otherwise it trains in a
temporary directory and sends the run directory's files back as its result, and the driver
writes them into the sweep directory (``trial.json`` last). Reaching the cluster is checked
first (nothing listening at ``HOST:PORT`` is said at once) and given
:data:`RAY_CONNECT_TIMEOUT` seconds; a cluster that refuses the driver's authentication token
is said so with how to make and share one. A head that stops answering mid-sweep ends the
sweep: its trials under way and not started count as interrupted, and a rerun runs them.

Limits, checked before anything runs: at most :data:`MAX_TRIALS` trials (the spec's count and
factors are in the message) and :data:`MAX_WORKERS` local workers. A failed trial is its row
and the others go on (``SweepResult.failed_trials`` lists them; ``robolab sweep`` exits 1); a
full disk stops the sweep with one :class:`~robolab.fileio.DiskFullError` from the driver.
A ``sweep.yaml`` that is not whole (cut short, edited) is refused as damaged, with how to
recover: delete it and rerun (finished trials are kept), or give another ``--out``.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import hashlib
import io
import json
import logging
import math
import os
import shutil
import signal
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from robolab.checks import MAX_SEED, check_count, did_you_mean
from robolab.fileio import (
    DirectoryLock,
    DiskFullError,
    atomic_write_bytes,
    atomic_write_text,
    disk_full_error,
    input_file_problem,
    is_disk_full,
)
from robolab.training import runs
from robolab.training.config import (
    DEEP_ALGOS,
    TABULAR_ALGOS,
    ConfigError,
    load_yaml,
    parse_overrides,
    resolve,
    resolve_deep,
)
from robolab.training.experiments.spec import MAX_TRIALS, SpecError, axis
from robolab.training.train import check_trainable, train_config

__all__ = [
    "MAX_TRIALS",
    "MAX_WORKERS",
    "RAY_CONNECT_TIMEOUT",
    "SPEC_KEYS",
    "STATUSES",
    "TRIAL_FILE",
    "TRIALS_CSV",
    "SWEEP_YAML",
    "Spec",
    "SweepResult",
    "LocalRayHead",
    "Trial",
    "check_trials",
    "local_ray_head",
    "default_out",
    "expand",
    "load_spec",
    "parse_spec",
    "read_trials",
    "run_sweep",
    "run_trial",
    "summarize_run",
    "trial_config",
]

SPEC_KEYS = ("env", "algo", "seeds", "config", "overrides", "estimate")
STATUSES = ("pending", "done", "failed", "interrupted")
TRIAL_FILE, TRIALS_CSV, SWEEP_YAML = "trial.json", "trials.csv", "sweep.yaml"
_TOKEN = ".sweep-token"  # tells a Ray task that it sees the driver's sweep directory
_SUMMARY_COLUMNS = (
    "status",
    "wall_time",
    "train_episodes",
    "train_timesteps",
    "evaluations",
    "final_return",
    "final_success_rate",
    "final_coverage",
    "best_return",
    "best_episode",
    "best_timesteps",
    "error",
)
MAX_WORKERS = 256  # local worker processes (each one Python with the training stack)
RAY_CONNECT_TIMEOUT = 30.0  # seconds to reach a Ray cluster before giving up
# Settings that are not fields of a config but arguments of `robolab train`.
_LENGTH_KEYS = {"episodes": "tabular", "timesteps": "deep"}


# -- the spec --------------------------------------------------------------------------------------
@dataclass
class Spec:
    """A sweep spec, resolved: every axis a non-empty list; overrides flat with dotted keys."""

    envs: list[str]
    algos: list[str]
    seeds: list[int]
    overrides: dict[str, list[Any]] = field(default_factory=dict)
    config: str | None = None  # absolute path of a settings file, as `train --config`
    name: str = "sweep"  # the spec file's stem (the default --out)
    # An estimator sweep (robolab.training.experiments.estimate_sweep): algos is ["estimate"] and overrides
    # holds the robolab estimate settings.
    estimate: bool = False

    def to_dict(self) -> dict[str, Any]:
        if self.estimate:
            return {
                "estimate": {"env": list(self.envs)}
                | {k: list(v) for k, v in self.overrides.items()},
                "seeds": list(self.seeds),
            }
        return {
            "env": list(self.envs),
            "algo": list(self.algos),
            "seeds": list(self.seeds),
            "config": self.config,
            "overrides": {k: list(v) for k, v in self.overrides.items()},
        }


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict) and value:
        for key, inner in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), inner, out)
    else:
        out[prefix] = value


def _seeds(raw: Any, where: str) -> list[int]:
    if isinstance(raw, int) and not isinstance(raw, bool):
        if raw < 1:
            raise SpecError(f"{where}: seeds must be a count >= 1 or a list, got {raw}")
        if raw > MAX_TRIALS:  # before the list is made: range(10**8) alone takes seconds
            raise SpecError(
                f"{where}: seeds: {raw} seeds make {raw} trials, and a sweep runs at most "
                f"{MAX_TRIALS}; give fewer seeds or split the sweep into several specs"
            )
        return list(range(raw))
    seeds = axis("seeds", raw)
    for seed in seeds:
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
            raise SpecError(f"{where}: seeds must be integers in [0, {MAX_SEED}], got {seed!r}")
    return seeds


def _check_size(where: str, axes: list[tuple[str, int]]) -> None:
    """Refuse a product of more than MAX_TRIALS trials, with its count and its factors."""
    total = 1
    for _, count in axes:
        total *= count
    if total > MAX_TRIALS:
        factors = " x ".join(f"{count} {name}" for name, count in axes if count > 1)
        raise SpecError(
            f"{where}: this spec makes {total} trials ({factors}), and a sweep runs at most "
            f"{MAX_TRIALS}; give fewer values or split the sweep into several specs"
        )


def _parse_estimate_spec(raw: dict[str, Any], where: str, name: str) -> Spec:
    from robolab.training.experiments import estimate_sweep
    others = [k for k in raw if k not in ("estimate", "seeds")]
    if others:
        hint = " (put env under estimate)" if "env" in others else ""
        raise SpecError(
            f"{where}: an estimator sweep has estimate and seeds only, not "
            f"{', '.join(others)}{hint}; train sweeps go in a spec of their own"
        )
    envs, settings = estimate_sweep.parse_estimate(raw["estimate"], where)
    seeds = _seeds(raw.get("seeds", 1), where)
    axes = [("envs", len(envs))] + [(k, len(v)) for k, v in settings.items()]
    _check_size(where, [*axes, ("seeds", len(seeds))])
    return Spec(envs, [estimate_sweep.ALGO], seeds, settings, None, name, estimate=True)


def parse_spec(
    raw: Any, *, where: str = "spec", base: Path | None = None, name: str = "sweep"
) -> Spec:
    """A :class:`Spec` from a loaded YAML mapping, checked for shape (names are checked by
    :func:`check_trials`)."""
    from robolab.team import check_env_id

    if not isinstance(raw, dict):
        raise SpecError(f"{where}: a sweep spec is a mapping with env, algo, seeds and overrides")
    for key in raw:
        if key not in SPEC_KEYS:
            raise SpecError(
                f"{where}: there is no spec key {key!r}{did_you_mean(str(key), SPEC_KEYS)}; "
                f"a spec has {', '.join(SPEC_KEYS)}"
            )
    if "estimate" in raw:
        return _parse_estimate_spec(raw, where, name)
    for key in ("env", "algo"):
        if key not in raw:
            raise SpecError(f"{where}: {key} is missing; name one or a list")
    envs = axis("env", raw["env"])
    for env in envs:
        try:
            check_env_id(env)  # a Gymnasium id or a team id (robolab.team)
        except ValueError as err:
            raise SpecError(f"{where}: {err}") from None
    algos = axis("algo", raw["algo"])
    known = TABULAR_ALGOS + DEEP_ALGOS
    for algo in algos:
        if algo not in known:
            raise SpecError(
                f"{where}: unknown algorithm {algo!r}{did_you_mean(str(algo), known)}; robolab "
                f"trains {', '.join(known)}"
            )
    seeds = _seeds(raw.get("seeds", 1), where)
    raw_overrides = raw.get("overrides") or {}
    if not isinstance(raw_overrides, dict):
        raise SpecError(
            f"{where}: overrides is a mapping of settings (key: value or key: [values])"
        )
    flat: dict[str, Any] = {}
    if raw_overrides:
        _flatten("", raw_overrides, flat)
    overrides: dict[str, list[Any]] = {}
    for key, value in flat.items():
        if key in ("env", "algo", "seed"):
            raise SpecError(f"{where}: overrides.{key}: give {key} at the top of the spec")
        overrides[key] = axis(f"overrides.{key}", value)
    axes = [("envs", len(envs)), ("algos", len(algos))]
    axes += [(k, len(v)) for k, v in overrides.items()]
    _check_size(where, [*axes, ("seeds", len(seeds))])
    config = raw.get("config")
    if config is not None:
        if not isinstance(config, str):
            raise SpecError(f"{where}: config is the path of a settings file, got {config!r}")
        path = Path(config)
        if not path.is_absolute() and base is not None:
            path = base / path
        load_yaml(path)  # a missing or broken file fails here
        config = str(path.resolve())
    return Spec(envs, algos, seeds, overrides, config, name)


def load_spec(path: str | Path) -> Spec:
    """The spec in a YAML file (relative paths in it are relative to the file)."""
    path = Path(path)
    if problem := input_file_problem(path, "sweep spec"):
        raise SpecError(problem)
    return parse_spec(load_yaml(path), where=str(path), base=path.parent, name=path.stem)


def default_out(spec_path: str | Path) -> Path:
    """Where a sweep goes without ``--out``: the same place each time, so a rerun resumes."""
    return Path("runs") / "sweeps" / Path(spec_path).stem


# -- trials ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Trial:
    """One combination of the product: what ``robolab train`` would be given."""

    index: int
    env: str
    algo: str
    seed: int
    settings: tuple[tuple[str, Any], ...] = ()  # (dotted key, value), in the spec's order
    config: str | None = None

    @property
    def name(self) -> str:
        """The run directory's name: like robolab train's, with a hash of the settings
        where the time would be (stable, so a rerun finds it)."""
        text = json.dumps(
            [self.env, self.algo, self.seed, list(map(list, self.settings)), self.config],
            sort_keys=True,
        )
        digest = hashlib.sha256(text.encode()).hexdigest()[:8]
        return f"{self.env.split('/')[-1]}__{self.algo}__{self.seed}__{digest}"

    @property
    def deep(self) -> bool:
        return self.algo in DEEP_ALGOS

    @property
    def estimate(self) -> bool:
        """An estimator trial (robolab.training.experiments.estimate_sweep), not a training run."""
        return self.algo == "estimate"

    def overrides(self) -> list[str]:
        """``key=value`` words for ``robolab train`` (values as JSON, which is YAML); for an
        estimator trial, its ``robolab estimate`` options."""
        if self.estimate:
            from robolab.training.experiments.estimate_sweep import command_words

            return command_words(dict(self.settings))
        return [f"{k}={json.dumps(v)}" for k, v in self.settings]

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "env": self.env,
            "algo": self.algo,
            "seed": self.seed,
            "settings": [[k, v] for k, v in self.settings],
            "config": self.config,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Trial:
        return cls(
            int(d["index"]),
            d["env"],
            d["algo"],
            int(d["seed"]),
            tuple((k, v) for k, v in d["settings"]),
            d.get("config"),
        )


def expand(spec: Spec) -> list[Trial]:
    """The product, in a fixed order: env, algo, each override's values, then seeds (so the
    seeds of one setting are neighbours)."""
    import itertools

    keys = list(spec.overrides)
    trials: list[Trial] = []
    for env, algo in itertools.product(spec.envs, spec.algos):
        for values in itertools.product(*(spec.overrides[k] for k in keys)):
            settings = tuple(zip(keys, values, strict=True))
            for seed in spec.seeds:
                trials.append(Trial(len(trials), env, algo, seed, settings, spec.config))
    return trials


def trial_config(trial: Trial):
    """The trial's checked config (TabularConfig or DeepConfig), as ``robolab train`` resolves
    it; a refused setting is a ConfigError naming the trial."""
    settings = [(k, v) for k, v in trial.settings if k not in _LENGTH_KEYS]
    length = {k: v for k, v in trial.settings if k in _LENGTH_KEYS}
    # A mixed sweep may give both lengths: each applies to the algorithms it fits.
    what = f"trial {trial.name} ({trial.algo} on {trial.env})"
    try:
        overrides = parse_overrides([f"{k}={json.dumps(v)}" for k, v in settings])
        if trial.deep:
            return resolve_deep(
                trial.env,
                trial.algo,
                config_file=trial.config,
                overrides=overrides,
                seed=trial.seed,
                n_timesteps=length.get("timesteps"),
            )
        return resolve(
            trial.env,
            trial.algo,
            config_file=trial.config,
            overrides=overrides,
            seed=trial.seed,
            episodes=length.get("episodes"),
        )
    except ConfigError as err:
        raise SpecError(f"{what}: {err}") from None
    except TypeError as err:
        raise SpecError(f"{what}: {err}") from None


def check_trials(spec: Spec, trials: list[Trial]) -> None:
    """Refuse, before anything runs, what any trial's ``robolab train`` would refuse: a
    setting (with the nearest name), a length that fits none of the algorithms, an env's
    arguments, an algorithm that cannot act in its env; for an estimator sweep, what
    ``robolab estimate`` would refuse."""
    if spec.estimate:
        from robolab.training.experiments.estimate_sweep import check

        check(spec.envs, spec.overrides, f"spec {spec.name}")
        return
    kinds = {"deep" if a in DEEP_ALGOS else "tabular" for a in spec.algos}
    for key, kind in _LENGTH_KEYS.items():
        if key in spec.overrides and kind not in kinds:
            other = "timesteps" if kind == "tabular" else "episodes"
            raise SpecError(
                f"overrides.{key}: {kind} algorithms train for {key} and this sweep has none; "
                f"use {other}"
            )
    probed: set[str] = set()
    for trial in trials:
        config = trial_config(trial)
        key = json.dumps([trial.algo, config.to_dict() | {"seed": 0}], sort_keys=True, default=str)
        if key in probed:
            continue
        probed.add(key)
        what = f"trial {trial.name} ({trial.algo} on {trial.env})"
        try:
            check_trainable(config)
        except (ValueError, TypeError) as err:
            raise SpecError(f"{what}: {' '.join(str(err).split())}") from None


# -- one trial -------------------------------------------------------------------------------------
def _float(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return None if number != number else number  # NaN is "not there"


def summarize_run(run: str | Path, deep: bool | None = None) -> dict[str, Any]:
    """The trial row's figures from a run directory's ``metrics.csv`` and ``eval.csv``
    (``deep``: whether it is a deep run, read from its ``config.yaml`` when not given)."""
    run = Path(run)
    metrics = runs.read_csv(run / runs.METRICS)
    evals = runs.read_csv(run / runs.EVAL)
    summary: dict[str, Any] = {
        "train_episodes": len(metrics),
        "train_timesteps": int(metrics[-1]["timesteps"]) if metrics else 0,
        "evaluations": len(evals),
    }
    last = evals[-1] if evals else {}
    best = max(evals, key=lambda r: r["mean_return"]) if evals else {}  # first among ties
    if deep is None:  # a YAML parse: the sweep's workers say instead
        deep = False
        with contextlib.suppress(OSError, ValueError):
            deep = runs.load_config(run)["algo"] in DEEP_ALGOS
    summary |= {
        "final_return": _float(last.get("mean_return")),
        "final_success_rate": _float(last.get("success_rate")),
        "final_coverage": _float(last.get("mean_coverage")),
        "best_return": _float(best.get("mean_return")),
        "best_episode": None if deep or not best else int(best["episode"]),
        "best_timesteps": int(best["timesteps"]) if best else None,
    }
    return summary


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _disk_full_text(err: BaseException, run: Path) -> str:
    """A full disk's one line (no "[Errno 28]"), naming the directory as DiskFullError does:
    the innermost one's, as the advice of a wrapper (``robolab train --resume``) is not the
    sweep's (rerun the sweep)."""
    found: DiskFullError | None = None
    seen: set[int] = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, DiskFullError):
            found = err
        err = err.__cause__ or err.__context__  # type: ignore[assignment]
    if found is None:  # a bare ENOSPC from a library: name the trial's directory
        return _one_line(disk_full_error(run / "?").strerror).replace(" while writing ?", "")
    return _one_line(found.strerror or found)


def run_trial(trial: dict[str, Any], run_dir: str | Path) -> dict[str, Any]:
    """Train one trial (``Trial.to_dict()``) into ``run_dir`` with ``robolab train``'s code
    (an estimator trial: ``robolab estimate``'s, :mod:`robolab.training.experiments.estimate_sweep`); write ``trial.json`` last and return its row (status, wall time, figures). Never raises
    for a failing trial: the error is the row's."""
    import robolab  # noqa: F401  (registers the envs in this process)

    t = Trial.from_dict(trial)
    run = Path(run_dir)
    start = time.perf_counter()
    row: dict[str, Any] = {"status": "failed", "error": None}
    try:
        if t.estimate:
            from robolab.training.experiments import estimate_sweep
            estimate_sweep.run(t.env, t.seed, dict(t.settings), run)
            row["status"] = "done"
        else:
            trained = train_config(trial_config(t), run_dir=run, progress=False)
            row["status"] = "interrupted" if trained.result.interrupted else "done"
    except KeyboardInterrupt:
        row["status"] = "interrupted"
    except Exception as err:  # a trial's failure is its row, not the sweep's end
        if is_disk_full(err):  # the driver stops the sweep on it (see run_sweep)
            row["error"], row["disk_full"] = _disk_full_text(err, run), True
        else:
            row["error"] = f"{type(err).__name__}: {_one_line(err)}"
    row["wall_time"] = round(time.perf_counter() - start, 4)
    if run.is_dir():
        with contextlib.suppress(OSError, ValueError):
            if t.estimate:
                from robolab.training.experiments.estimate_sweep import summarize

                row |= summarize(run)
            else:
                row |= summarize_run(run, deep=t.deep)
        try:
            atomic_write_text(run / TRIAL_FILE, json.dumps({"trial": trial} | row, indent=1))
        except OSError as err:  # the row still reaches the driver, which says it once
            if not is_disk_full(err):
                raise
            row |= {"status": "failed", "error": _disk_full_text(err, run), "disk_full": True}
    return row


def _trial_done(run: Path) -> dict[str, Any] | None:
    """The row in ``run/trial.json`` if the trial finished, else None."""
    try:
        saved = json.loads((run / TRIAL_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(saved, dict) or saved.get("status") != "done":
        return None
    return {k: v for k, v in saved.items() if k != "trial"}


# -- trials.csv ------------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, float):
        return repr(value)
    return json.dumps(value)


def _columns(spec: Spec) -> list[str]:
    extra: list[str] = []
    if spec.estimate:
        from robolab.training.experiments.estimate_sweep import result_columns

        extra = result_columns(spec.envs, spec.overrides)
    return [
        "index",
        "trial",
        "env",
        "algo",
        "seed",
        *spec.overrides,
        "overrides",
        *_SUMMARY_COLUMNS,
        *extra,
    ]


def _write_trials_csv(out: Path, spec: Spec, trials: list[Trial], rows: dict[int, dict]) -> None:
    columns = _columns(spec)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for t in trials:
        row = rows.get(t.index) or {"status": "pending"}
        cells = {
            "index": t.index,
            "trial": t.name,
            "env": t.env,
            "algo": t.algo,
            "seed": t.seed,
            "overrides": " ".join(t.overrides()),
            **{k: v for k, v in t.settings},
        }
        cells |= {k: row.get(k) for k in columns if k not in cells}
        writer.writerow({k: _cell(cells.get(k)) for k in columns})
    atomic_write_text(out / TRIALS_CSV, buffer.getvalue())


def read_trials(out: str | Path) -> list[dict[str, str]]:
    """``trials.csv`` of a sweep directory as rows of text (empty if there is none)."""
    path = Path(out) / TRIALS_CSV
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# -- the sweep -------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    out: Path
    trials: int
    done: int  # trials done now (kept from before plus run now)
    kept: int  # done before this invocation
    ran: int  # trials started by this invocation
    failed: int
    interrupted: bool  # stopped by a signal before every trial ran
    seconds: float
    rows: dict[int, dict[str, Any]]
    failed_trials: list[dict[str, Any]] = field(default_factory=list)  # {"trial", "error"}
    # Why the sweep stopped before its trials did (the Ray cluster went away), or None.
    stopped: str | None = None


def _saved_spec(saved: Any) -> Spec:
    """The :class:`Spec` that :meth:`Spec.to_dict` wrote (KeyError, TypeError or ValueError
    when ``saved`` is not one)."""
    if "estimate" in saved:
        settings = dict(saved["estimate"])
        envs = list(settings.pop("env"))
        overrides = {str(k): list(v) for k, v in settings.items()}
        seeds = list(saved["seeds"])
        return Spec(envs, ["estimate"], seeds, overrides, None, estimate=True)
    overrides = {str(k): list(v) for k, v in dict(saved["overrides"]).items()}
    envs, algos, seeds = list(saved["env"]), list(saved["algo"]), list(saved["seeds"])
    return Spec(envs, algos, seeds, overrides, saved["config"])


def _sweep_yaml_damage(saved: Any) -> str | None:
    """Why a loaded ``sweep.yaml`` is not whole, or None: it is a mapping of the spec and the
    trials, and its trials are those its spec makes (a file cut short loses either)."""
    if not isinstance(saved, dict) or "spec" not in saved or "trials" not in saved:
        return "it lacks the spec or the list of trials"
    try:
        spec = _saved_spec(saved["spec"])
        counts = [len(spec.envs), len(spec.algos), len(spec.seeds)]
        counts += [len(v) for v in spec.overrides.values()]
        if math.prod(counts) > MAX_TRIALS:
            return "its spec makes more trials than a sweep runs"
        names = [t.name for t in expand(spec)]
    except (KeyError, TypeError, ValueError, AttributeError):
        return "its spec is incomplete"
    if saved["trials"] != names:
        return f"it lists {len(saved['trials'] or [])} of the {len(names)} trials its spec makes"
    return None


def _prepare(out: Path, spec: Spec, trials: list[Trial]) -> None:
    """Write ``sweep.yaml``, or check that the one there is whole and is this spec."""
    resolved = {"spec": spec.to_dict(), "trials": [t.name for t in trials]}
    path = out / SWEEP_YAML
    if path.is_file():
        try:
            saved = yaml.safe_load(path.read_text())
            damage = _sweep_yaml_damage(saved)
        except (yaml.YAMLError, UnicodeDecodeError):
            damage = "it is not valid YAML"
        if damage is not None:
            raise SpecError(
                f"{path} is damaged ({damage}: cut short or edited); the trials' run "
                f"directories are not affected: delete {path} and run the same command "
                "again to resume (finished trials are kept), or give another --out"
            )
        if saved["spec"] != resolved["spec"]:
            raise SpecError(
                f"{out} holds another sweep (its {SWEEP_YAML} has a different spec); give "
                "another --out, or the spec that made it to resume it"
            )
        return
    atomic_write_text(path, yaml.safe_dump(resolved, sort_keys=False))


def _clear(run: Path) -> None:
    """Empty a trial's directory before it runs again; refuse one that a process still writes."""
    if not run.exists():
        return
    with DirectoryLock(run, what="trial run"):
        pass  # raises DirectoryLockedError (a RuntimeError naming the holder) when held
    shutil.rmtree(run)


def run_sweep(
    spec: Spec,
    out: str | Path,
    *,
    workers: int | None = None,
    address: str | None = None,
    log: Callable[[str], None] | None = None,
    ship_files: bool = False,
    connect_timeout: float = RAY_CONNECT_TIMEOUT,
) -> SweepResult:
    """Run (or resume) the sweep of ``spec`` into ``out``; see the module docstring.

    ``ship_files``: Ray tasks always train in a temporary directory and send the files back
    (what happens when the workers do not share the driver's disk), for tests.
    ``connect_timeout``: seconds to reach the Ray cluster at ``address``.

    A trial that fails is its row (``failed_trials`` lists them) and the others go on; a full
    disk stops the sweep with :class:`~robolab.fileio.DiskFullError`; a Ray cluster that goes
    away ends it with ``stopped`` saying so and the trials left interrupted.
    """
    log = log or (lambda message: print(message, file=sys.stderr, flush=True))
    if workers is not None:
        try:
            check_count("--workers", workers, MAX_WORKERS, what="local worker processes")
        except ValueError as err:
            raise SpecError(str(err)) from None
    address = None if address is None else str(address)  # Ray takes a str, not a subclass
    trials = expand(spec)
    check_trials(spec, trials)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpecError(f"--out {str(out)!r} is a file, not a directory; give a directory")
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with DirectoryLock(out, what="sweep"):
        _prepare(out, spec, trials)
        with contextlib.suppress(OSError):  # left by a driver that was killed: nobody's now
            (out / _TOKEN).unlink()
        rows: dict[int, dict[str, Any]] = {}
        for t in trials:
            row = _trial_done(out / t.name)
            if row is not None:
                rows[t.index] = row
        kept = len(rows)
        todo = [t for t in trials if t.index not in rows]
        for t in todo:
            _clear(out / t.name)
        _write_trials_csv(out, spec, trials, rows)
        log(
            f"sweep: {len(trials)} trials in {out}: {kept} done before, {len(todo)} to run"
            + (f" on the Ray cluster at {address}" if address else "")
        )

        def finished(t: Trial, row: dict[str, Any]) -> None:
            rows[t.index] = row
            if row.get("disk_full"):  # every trial after it would fail the same way
                with contextlib.suppress(OSError):
                    _write_trials_csv(out, spec, trials, rows)
                raise DiskFullError(errno.ENOSPC, row["error"])
            _write_trials_csv(out, spec, trials, rows)
            done = sum(1 for r in rows.values() if r.get("status") == "done")
            extra = f": {row['error']}" if row.get("error") else ""
            log(
                f"sweep: [{done}/{len(trials)}] {t.name} {row['status']} ({row.get('wall_time') or 0:.1f} s){extra}"
            )

        interrupted, stopped = False, None
        if todo:
            if address is None:
                n = min(workers or os.cpu_count() or 1, len(todo))
                interrupted = _run_local(out, todo, n, finished)
            else:
                stopped = _run_ray(out, todo, address, finished, ship_files, connect_timeout)
                interrupted = stopped == "interrupted"
                stopped = None if interrupted else stopped
        _write_trials_csv(out, spec, trials, rows)
    statuses = [r.get("status") for r in rows.values()]
    failed = [
        {"trial": t.name, "error": rows[t.index].get("error")}
        for t in trials
        if rows.get(t.index, {}).get("status") == "failed"
    ]
    result = SweepResult(
        out,
        len(trials),
        statuses.count("done"),
        kept,
        sum(1 for t in todo if t.index in rows),
        statuses.count("failed"),
        interrupted,
        time.perf_counter() - start,
        rows,
        failed,
        stopped,
    )
    return result


# -- local backend: a pool of worker processes ---------------------------------------------------
def _die_with_parent() -> None:
    """Linux: this process gets SIGKILL when the sweep's process dies (even by SIGKILL), so no
    orphan keeps writing a trial that a rerun will run again."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _worker(conn, parent: int) -> None:
    """A pool process: trials in, rows out, until told to stop (None)."""
    _die_with_parent()
    if os.getppid() != parent:  # the sweep died before prctl took effect
        return
    os.setpgrp()  # a terminal's Ctrl-C reaches the sweep, which stops the trials itself
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    while True:
        try:
            job = conn.recv()
        except (EOFError, KeyboardInterrupt):
            return
        if job is None:
            return
        trial, run_dir = job
        try:
            row = run_trial(trial, run_dir)
        except Exception as err:  # the driver reports it, in one line, with the trial's row
            row = {"status": "failed", "error": f"{type(err).__name__}: {_one_line(err)}"}
        conn.send(row)


def _expected_cost(t: Trial) -> tuple[int, float]:
    """A trial's rank in the pool's queue: deep trials, then longer tabular ones first, so
    that the pool does not end with one worker on a long trial and the others idle."""
    settings = dict(t.settings)
    length = settings.get("timesteps" if t.deep else "episodes")
    return (int(t.deep), float(length) if isinstance(length, (int, float)) else 0.0)


def _run_local(
    out: Path, todo: list[Trial], n: int, finished: Callable[[Trial, dict[str, Any]], None]
) -> bool:
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    if ctx.get_start_method() == "fork" and any(not t.deep and not t.estimate for t in todo):
        # Imported once here, the forked workers start warm (seconds each on a busy machine).
        import robolab.training.policies  # noqa: F401
        import robolab.training.tabular.loop  # noqa: F401
    if ctx.get_start_method() == "fork" and any(t.estimate for t in todo):
        from robolab.training.experiments.estimate_sweep import preload

        preload()
    queue = sorted(todo, key=_expected_cost, reverse=True)  # stable: product order among equals
    procs: list[Any] = []
    busy: dict[int, Trial] = {}  # worker slot -> its trial
    conns = []
    for _ in range(n):
        parent_end, child_end = ctx.Pipe()
        p = ctx.Process(target=_worker, args=(child_end, os.getpid()), daemon=True)
        p.start()
        child_end.close()
        procs.append(p)
        conns.append(parent_end)
    alive = set(range(n))

    def assign(slot: int) -> None:
        if queue:
            t = queue.pop(0)
            busy[slot] = t
            conns[slot].send((t.to_dict(), str(out / t.name)))
        else:
            with contextlib.suppress(OSError):
                conns[slot].send(None)

    stopping = False
    try:
        with runs.StopSignals() as stop:
            for slot in range(n):
                assign(slot)
            while busy:
                if stop.requested is not None and not stopping:
                    stopping = True
                    queue.clear()
                    for slot in busy:
                        with contextlib.suppress(ProcessLookupError):
                            os.kill(procs[slot].pid, signal.SIGINT)
                ready = wait([conns[s] for s in busy] + [procs[s].sentinel for s in busy], 0.5)
                for slot in list(busy):
                    if conns[slot] in ready or procs[slot].sentinel in ready:
                        t = busy.pop(slot)
                        try:
                            row = conns[slot].recv()
                        except (EOFError, OSError):
                            # The pipe can close before the process is reaped: wait for it,
                            # or its exit code still reads None.
                            procs[slot].join(timeout=10)
                            code = procs[slot].exitcode
                            row = {
                                "status": "interrupted" if stopping else "failed",
                                "error": f"its worker process died (exit code {code})",
                                "wall_time": None,
                            }
                            alive.discard(slot)
                        try:  # the next trial first: the worker trains while trials.csv is written
                            if slot in alive:
                                assign(slot)
                            elif queue and not stopping:  # replace the dead worker
                                parent_end, child_end = ctx.Pipe()
                                p = ctx.Process(
                                    target=_worker, args=(child_end, os.getpid()), daemon=True
                                )
                                p.start()
                                child_end.close()
                                procs[slot], conns[slot] = p, parent_end
                                alive.add(slot)
                                assign(slot)
                        finally:
                            finished(t, row)
            return stopping
    except KeyboardInterrupt:  # a second Ctrl-C: stop the workers now
        for t in busy.values():
            finished(t, {"status": "interrupted", "error": None, "wall_time": None})
        busy.clear()
        raise
    finally:
        for slot in range(len(procs)):
            with contextlib.suppress(OSError):
                conns[slot].send(None)
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
                p.join()
        for c in conns:
            c.close()


# -- Ray backend -----------------------------------------------------------------------------------
def _collect_files(run: Path) -> dict[str, bytes]:
    return {
        str(path.relative_to(run)): path.read_bytes()
        for path in sorted(run.rglob("*"))
        if path.is_file() and path.name != DirectoryLock.FILE
    }


def _ray_task(trial: dict[str, Any], out: str, token: str, ship: bool) -> dict[str, Any]:
    """A Ray task: the trial in the sweep directory if this node sees it, else in a temporary
    directory whose files come back with the row."""
    import tempfile

    name = Trial.from_dict(trial).name
    shared = False
    if not ship:
        with contextlib.suppress(OSError):
            shared = (Path(out) / _TOKEN).read_text() == token
    if shared:
        return {"row": run_trial(trial, Path(out) / name)}
    with tempfile.TemporaryDirectory(prefix="robolab-trial-") as tmp:
        row = run_trial(trial, Path(tmp) / name)
        files = _collect_files(Path(tmp) / name) if (Path(tmp) / name).is_dir() else {}
    return {"row": row, "files": files}


def _write_back(run: Path, files: dict[str, bytes]) -> None:
    """A shipped run directory into the sweep directory, ``trial.json`` last."""
    run.mkdir(parents=True, exist_ok=True)
    for rel, data in sorted(files.items(), key=lambda item: item[0] == TRIAL_FILE):
        path = run / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)


def _import_ray():
    try:
        import ray
    except ImportError as err:
        raise RuntimeError(
            "--address runs the trials on a Ray cluster and Ray is not installed: "
            "pip install 'robolab[ray]' (or drop --address for this machine's workers)"
        ) from err
    return ray


def _host_port(address: str) -> tuple[str, int]:
    """``HOST:PORT`` (or ``ray://HOST:PORT``) split, else a RuntimeError saying the form."""
    rest = address.split("://", 1)[-1]
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise RuntimeError(
            f"--address {address!r} is not HOST:PORT: give the address that `ray start --head` "
            "printed, e.g. 127.0.0.1:6379"
        )
    return host.strip("[]"), int(port)


def _unreachable(address: str, timeout: float) -> str | None:
    """Why nothing answers at ``address`` (one TCP connection), or None when something does."""
    import socket

    host, port = _host_port(address)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except ConnectionRefusedError:
        return f"nothing is listening at {host}:{port}"
    except socket.gaierror:
        return f"{host} is not a host name this machine can resolve"
    except TimeoutError:
        return (
            f"{host}:{port} did not answer within {timeout:g} s (a firewall, or no machine there)"
        )
    except OSError as err:
        return f"{host}:{port} cannot be reached ({err.strerror or err})"
    return None


_TOKEN_HELP = (
    "Ray (from 2.5x on) asks for an authentication token: make one with "
    "`ray get-auth-token --generate` "
    "(it writes ~/.ray/auth_token), start the head with it, and give the driver the same "
    "token (copy the file to ~/.ray/auth_token on this machine, or point RAY_AUTH_TOKEN_PATH "
    "at it); or set RAY_AUTH_MODE=disabled for the head and the driver alike"
)


def _connect_ray(ray: Any, address: str, timeout: float) -> None:
    """``ray.init`` on the cluster at ``address`` within ``timeout`` seconds, or a RuntimeError
    that names the address and what to do (Ray itself retries for minutes)."""
    import threading

    why = _unreachable(address, min(timeout, 10.0))
    if why is not None:
        raise RuntimeError(
            f"could not reach a Ray cluster: {why}; start one there (ray start --head "
            f"--port {_host_port(address)[1]}), give the address it printed, or drop --address "
            "to run on this machine's workers"
        )
    box: dict[str, BaseException] = {}

    def init() -> None:
        try:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except BaseException as err:  # handed to the caller's thread
            box["error"] = err

    # In a thread, so that the wait has an end; its warning that Ray sets no SIGTERM handler
    # there is moot (the sweep handles its signals itself).
    quiet = logging.getLogger("ray._private.worker")
    hush = _Without("SIGTERM handler is not set")
    quiet.addFilter(hush)
    try:
        thread = threading.Thread(target=init, name="ray-init", daemon=True)
        thread.start()
        thread.join(timeout)
    finally:
        quiet.removeFilter(hush)
    if thread.is_alive():
        raise RuntimeError(
            f"the Ray cluster at {address} did not answer within {timeout:g} s: something "
            "listens there but no Ray head answered (is it the address `ray start --head` "
            f"printed?), or it waits for an authentication token this driver lacks. {_TOKEN_HELP}"
        )
    err = box.get("error")
    if err is None:
        return
    if type(err).__name__ == "AuthenticationError":  # ray.exceptions, on Ray 2.5x
        raise RuntimeError(
            f"the Ray cluster at {address} refused this driver's authentication token (it has "
            f"none, or not the head's). {_TOKEN_HELP}"
        ) from None
    raise RuntimeError(
        f"could not connect to the Ray cluster at {address} ({_one_line(err)}); start one "
        "(ray start --head --port PORT) or drop --address"
    ) from err


class _Without(logging.Filter):
    """Drops the log records whose message holds ``text``."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.text = text

    def filter(self, record: logging.LogRecord) -> bool:
        return self.text not in record.getMessage()


def _cluster_gone(ray: Any, err: BaseException) -> bool:
    """Whether a task's error says that its node, not the trial, died."""
    kinds = tuple(
        getattr(ray.exceptions, name)
        for name in ("NodeDiedError", "LocalRayletDiedError", "RaySystemError")
        if hasattr(ray.exceptions, name)
    )
    return isinstance(err, kinds)


def _run_ray(
    out: Path,
    todo: list[Trial],
    address: str,
    finished: Callable[[Trial, dict[str, Any]], None],
    ship: bool,
    connect_timeout: float = RAY_CONNECT_TIMEOUT,
) -> str | None:
    """The trials as Ray tasks; None when every one ended, ``"interrupted"`` (a signal), or
    why the sweep stopped before them (the cluster went away: its trials count as
    interrupted, so a rerun runs them)."""
    ray = _import_ray()
    owns = not ray.is_initialized()
    if owns:
        _connect_ray(ray, address, connect_timeout)
    token = uuid.uuid4().hex
    atomic_write_text(out / _TOKEN, token)
    stopped: str | None = None
    stopping = False
    pending: dict[Any, Trial] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        pending = {task.remote(t.to_dict(), str(out.resolve()), token, ship): t for t in todo}
        checked = time.monotonic()
        with runs.StopSignals() as stop:
            while pending and stopped is None:
                if stop.requested is not None and not stopping:
                    stopping = True
                    for ref in pending:
                        ray.cancel(ref)
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
                for ref in ready:
                    t = pending.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as err:  # a cancelled or crashed task, or a lost node
                        if stopping or _cluster_gone(ray, err):
                            error = None if stopping else "its Ray node died; rerun to run it"
                            row = {"status": "interrupted", "error": error}
                            if not stopping and stopped is None:
                                # a lost node, or the head itself: the port says which, now
                                # (the trials of a dead head can all fail before the next
                                # look at its port)
                                why = _unreachable(address, 5.0)
                                if why is not None:
                                    stopped = f"the Ray cluster at {address} went away ({why})"
                        else:
                            row = {"status": "failed", "error": _one_line(err)[:300]}
                        finished(t, row | {"wall_time": None})
                        continue
                    if "files" in result:
                        _clear(out / t.name)
                        _write_back(out / t.name, result["files"])
                    finished(t, result["row"])
                # The head's port refusing connections: the cluster is gone, and Ray would
                # end this process a minute later without a word of robolab's.
                if pending and time.monotonic() - checked > 2.0:
                    checked = time.monotonic()
                    why = _unreachable(address, 5.0)
                    if why is not None:
                        stopped = f"the Ray cluster at {address} went away ({why})"
            error = "the Ray cluster went away; rerun to run it"
            while pending:  # the cluster went away: the trials left run on a rerun
                finished(pending.popitem()[1], {"status": "interrupted", "error": error})
        return "interrupted" if stopping else stopped
    except KeyboardInterrupt:
        for ref, t in pending.items():
            ray.cancel(ref, force=True)
            finished(t, {"status": "interrupted", "error": None, "wall_time": None})
        raise
    finally:
        with contextlib.suppress(OSError):
            (out / _TOKEN).unlink()
        if owns:
            ray.shutdown()


class LocalRayHead(str):
    """The ``HOST:PORT`` of a head that :func:`local_ray_head` started, which can also
    :meth:`kill` it (as a crash would: SIGKILL to its own process group, nothing else)."""

    pgid: int

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pgid, signal.SIGKILL)


@contextlib.contextmanager
def local_ray_head(num_cpus: int = 2, *, timeout: float = 600.0):
    """A Ray head of the caller's own on 127.0.0.1, for tests and benchmarks; yields its
    ``HOST:PORT`` (a :class:`LocalRayHead`).

    It has its own temporary directory, free ports and an authentication token (Ray 2.5x
    asks for one; ``RAY_AUTH_TOKEN_PATH`` is set in this process while the head is up, so
    the sweep's driver connects). It is stopped by SIGTERM to the ``ray start --block``
    process started here, which takes down what it started, then SIGKILL to that process's
    own session: never ``ray stop``, which stops every Ray on the machine.
    """
    import secrets
    import socket
    import subprocess
    import tempfile

    def free_port() -> int:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    _import_ray()
    temp = Path(tempfile.mkdtemp(prefix="rl-ray-", dir="/tmp"))  # short: Ray's sockets live here
    token = temp / "token"
    token.write_text(secrets.token_hex(32))
    previous = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    port = free_port()
    command = [
        str(Path(sys.executable).with_name("ray")),
        "start",
        "--head",
        "--block",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        f"--num-cpus={num_cpus}",
        f"--temp-dir={temp}",
        f"--ray-client-server-port={free_port()}",
        f"--dashboard-port={free_port()}",
        f"--dashboard-agent-listen-port={free_port()}",
        "--include-dashboard=false",
        "--include-log-monitor=false",
        "--disable-usage-stats",
    ]
    log = (temp / "ray-start.log").open("a")  # append: a retry truncates it

    def start() -> subprocess.Popen:
        return subprocess.Popen(
            command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )

    head = start()
    try:
        end = time.monotonic() + timeout
        attempts = 1
        while "--block" not in (temp / "ray-start.log").read_text():  # printed once it is up
            if head.poll() is not None:
                # Ray gives its raylet 30 s to register; a busy machine can miss that: retry.
                if (
                    attempts < 3
                    and "timed out during startup" in (temp / "ray-start.log").read_text()
                ):
                    with contextlib.suppress(ProcessLookupError, PermissionError):
                        os.killpg(head.pid, signal.SIGKILL)
                    attempts += 1
                    log.truncate(0)
                    head = start()
                    continue
                raise RuntimeError(
                    f"ray start exited with {head.returncode}: "
                    + " ".join((temp / "ray-start.log").read_text().split()[-40:])
                )
            if time.monotonic() > end:
                raise RuntimeError(f"ray start did not come up within {timeout:.0f} s")
            time.sleep(0.2)
        address = LocalRayHead(f"127.0.0.1:{port}")
        address.pgid = head.pid  # started with start_new_session: it leads its own group
        yield address
    finally:
        head.terminate()
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(head.pid, signal.SIGKILL)  # anything left of the session it led
        log.close()
        if previous is None:
            os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
        else:
            os.environ["RAY_AUTH_TOKEN_PATH"] = previous
        shutil.rmtree(temp, ignore_errors=True)
