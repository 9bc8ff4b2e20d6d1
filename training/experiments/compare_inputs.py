"""What ``robolab compare`` reads, read strictly: every trial under the directories it is
given, and every run it leaves out, with the reason.

A trial is scored or left out with a reason, never dropped. What it reads:

* run directories (``config.yaml`` with ``env`` and ``algo``, as :mod:`robolab.training.runs` writes
  them; a directory with ``eval.csv`` or ``metrics.csv`` but no readable ``config.yaml`` is a
  damaged run): one trial each, scored by its final evaluation (the last row of ``eval.csv``:
  ``mean_return``, ``mean_coverage`` or ``success_rate``) or its best. ``eval.csv`` is read by
  :func:`robolab.training.runs.read_csv_table` (UTF-8, every row ended by its newline, as many
  fields as the header, no blank line), then every row's ``episode`` and ``timesteps`` must
  be finite numbers, in order, and its score a finite number or empty in every row (an env
  that does not report the score: coverage of a cart-pole). A ``nan`` or ``inf`` score is a
  damaged row, not a missing one; a file that is empty, header-only or not an ``eval.csv``
  holds no evaluations.
* estimator comparisons (``comparison.json``, as ``robolab estimate`` writes it, or each
  trial of an estimator sweep): one trial per estimator, scored by its RMSE of one state
  component (a finite number; a missing one, NaN in the file, cannot be scored).
* ``trials.csv`` (written by ``robolab sweep``) beside run directories, read as strictly: its
  columns are settings that ``--by`` can group on; a trial whose ``status`` is not a finished
  one is left out as unfinished (said, not an error); a finished trial whose directory is
  missing, or whose ``eval.csv`` has fewer rows than the sweep recorded, cannot be scored.

Two trials with the same settings (identical ``config.yaml``, or the same ``comparison.json``
settings and estimator) are one run found twice (a copy): the bootstrap would count it as
two seeds, so the second cannot be scored.

A run that cannot be scored is an error (:class:`Unscorable`, naming the file, its line and
what to do) unless ``skip_bad``, which leaves it out and lists it in :attr:`Found.left_out`.
A directory named by the caller that yields no trial is an error too (with ``skip_bad``,
listed in :attr:`Found.empty`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robolab.checks import is_real
from robolab.training import runs

__all__ = ["SCORES", "Found", "LeftOut", "Trial", "Unscorable", "collect", "find_trials"]

# What a run is scored by: the eval.csv column.
SCORES = {"return": "mean_return", "coverage": "mean_coverage", "success": "success_rate"}
# trials.csv statuses of a trial that finished (others are left out of a comparison).
_FINISHED = {"", "done", "finished", "ok", "success", "succeeded", "complete", "completed"}
# "trial" is the column robolab sweep writes (training/experiments/sweep.py); the others for hand-made files.
_RUN_COLUMNS = ("trial", "run", "run_dir", "dir", "path", "directory")
# Files that make a directory a run (a run directory without its config.yaml is a damaged one).
_RUN_FILES = (runs.CONFIG, runs.EVAL, runs.METRICS)
_RESUME = "resume the run (robolab train --resume RUN) or rerun it"
SKIP_HINT = "or leave out the runs that cannot be scored (robolab compare --skip-bad)"


@dataclass
class Trial:
    """One scored trial: a run directory, or one estimator of an estimator comparison."""

    path: Path
    kind: str  # "run" or "estimator"
    settings: dict[str, Any]  # flattened (dotted keys) config and trials.csv columns
    score: float  # final (or best) evaluation; an estimator's RMSE (normalised if asked)
    task: str  # rliable's task: the env id
    # (timesteps, episodes, score) of every evaluation, for learning curves and targets
    curve: list[tuple[float, float, float]] = field(default_factory=list)
    identity: tuple[Any, ...] = ()  # the same for the same run found twice
    raw_score: float | None = None  # the score before normalisation, when normalised


@dataclass
class LeftOut:
    """A trial left out of a comparison: a run that cannot be scored (``bad``), or a sweep
    trial that did not finish. ``settings`` and ``task`` place it in its group when known."""

    path: Path
    reason: str  # one line: the file, its line, what is wrong
    remedy: str = _RESUME
    bad: bool = True
    settings: dict[str, Any] | None = None
    task: str | None = None
    group: str | None = None  # filled in by the grouping

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "reason": self.reason,
            "kind": "cannot be scored" if self.bad else "not finished",
            "group": self.group,
        }


class Unscorable(ValueError):
    """Trials that cannot be scored (``left_out``); the message names the first, what to do,
    and how many more there are."""

    def __init__(self, left_out: list[LeftOut], hint: str = SKIP_HINT) -> None:
        self.left_out = left_out
        first, more = left_out[0], len(left_out) - 1
        text = f"{first.reason}; {first.remedy}, {hint}"
        if more:
            text += f" ({more} more cannot be scored: --skip-bad lists every one)"
        super().__init__(text)


@dataclass
class Found:
    """What :func:`collect` found: the trials, the runs left out, and the directories named
    by the caller that yielded no trial (with ``skip_bad``)."""

    trials: list[Trial]
    left_out: list[LeftOut]
    empty: list[Path]


class _Bad(Exception):
    """Why a trial cannot be scored, with its settings when they could be read."""

    def __init__(self, reason: str, remedy: str = _RESUME) -> None:
        super().__init__(reason)
        self.reason, self.remedy = reason, remedy
        self.settings: dict[str, Any] | None = None
        self.task: str | None = None


def _flatten(mapping: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out |= _flatten(value, f"{name}.")
        else:
            out[name] = value
    return out


@dataclass
class _SweepRow:
    values: dict[str, str]  # the row's columns but the run's
    line: int
    csv: Path

    @property
    def finished(self) -> bool:
        return str(self.values.get("status", "")).lower() in _FINISHED


def _read_trials_csv(folder: Path) -> dict[Path, _SweepRow]:
    """``trials.csv`` of a sweep directory, keyed by each row's run directory (resolved)."""
    path = folder / "trials.csv"
    if not path.is_file():
        return {}
    try:
        header, rows = runs.read_csv_table(path)
    except runs.CsvDamage as err:
        raise _Bad(str(err), "rerun the sweep (robolab sweep SPEC --out DIR rewrites it)") from err
    column = next((c for c in _RUN_COLUMNS if c in header), None)
    if column is None:
        raise _Bad(
            f"{path} names no run directory (it has none of the columns "
            f"{', '.join(_RUN_COLUMNS)}): not a trials.csv that robolab sweep wrote",
            "rerun the sweep, or move the file away",
        )
    out: dict[Path, _SweepRow] = {}
    for line, fields in rows:
        row = dict(zip(header, fields, strict=True))
        if not row[column]:
            raise _Bad(f"{path} line {line} names no run directory", "rerun the sweep")
        run = Path(row[column])
        key = (run if run.is_absolute() else folder / run).resolve()
        if key in out:
            raise _Bad(
                f"{path} line {line} lists {row[column]} again (line {out[key].line})",
                "rerun the sweep",
            )
        out[key] = _SweepRow({k: v for k, v in row.items() if k != column}, line, path)
    return out


def _walk(root: Path, visited: set[Path] | None = None) -> Iterator[Path]:
    """Directories under ``root`` (itself included) that hold a run or an estimator
    comparison; a run's own subdirectories (checkpoints, TensorBoard) are not entered, nor
    a directory twice (through a symbolic link)."""
    visited = set() if visited is None else visited
    key = root.resolve()
    if key in visited:
        return
    visited.add(key)
    if any((root / name).is_file() for name in _RUN_FILES):
        yield root
        return
    if (root / "comparison.json").is_file():
        yield root
    for child in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        yield from _walk(child, visited)


def _evaluations(path: Path, column: str) -> list[tuple[float, float, float]]:
    """``(timesteps, episode, score)`` of every row of an ``eval.csv``, strictly (see the
    module docstring); :class:`_Bad` names the file and line otherwise."""
    if not path.is_file():
        raise _Bad(
            f"{path.parent} has no {path.name} (no evaluation was written: the run stopped "
            "before its first one, or trained without evaluations)",
            f"{_RESUME} with evaluations (eval_every, or eval_freq for deep runs)",
        )
    try:
        header, rows = runs.read_csv_table(path, required=("episode", "timesteps"))
    except runs.CsvDamage as err:
        raise _Bad(str(err)) from err
    except OSError as err:
        raise _Bad(f"{path} cannot be read ({err.strerror or err})") from err
    if not rows:
        raise _Bad(f"{path} holds no evaluations (only its header)")
    if column not in header:
        raise _Bad(
            f"{path} has no {column} column (its header: {','.join(header)})",
            "score the runs by a column they have (--score)",
        )
    where = {name: header.index(name) for name in ("timesteps", "episode", column)}
    curve: list[tuple[float, float, float]] = []
    empty: list[int] = []
    for line, fields in rows:
        values = {}
        for name, i in where.items():
            text = fields[i]
            if text == "" and name == column:
                empty.append(line)
                values[name] = math.nan
                continue
            try:
                values[name] = runs.csv_number(text)
            except ValueError:
                what = "is empty" if text == "" else f"is {text!r}, not a number"
                raise _Bad(f"{path} line {line}: its {name} {what}") from None
            if not math.isfinite(values[name]):
                raise _Bad(
                    f"{path} line {line}: its {name} is {text} (a damaged row: the "
                    "evaluation's value is not known)"
                )
        if curve and values["timesteps"] < curve[-1][0]:
            raise _Bad(
                f"{path} line {line}: timesteps {fields[where['timesteps']]} after "
                f"{curve[-1][0]:g} (rows out of order: two runs' rows in one file?)"
            )
        curve.append((values["timesteps"], values["episode"], values[column]))
    if len(empty) == len(rows):
        raise _Bad(
            f"{path} has no {column} in any row (its env does not report it)",
            "score these runs by what their env reports (--score return)",
        )
    if empty:
        raise _Bad(f"{path} line {empty[0]}: its {column} is empty where other rows have one")
    return curve


def _run_trial(run: Path, sweep: _SweepRow | None, score: str, which: str) -> Trial:
    row = dict(sweep.values) if sweep else {}
    try:
        config = runs.load_config(run)
    except FileNotFoundError:
        raise _Bad(
            f"{run} has no {runs.CONFIG} (a run directory without its settings)",
            "restore the file, or move the directory away",
        ) from None
    except ValueError as err:
        reason, _, remedy = str(err).rpartition("; ")
        raise _Bad(reason or str(err), remedy or "restore the file or retrain") from None
    settings = _flatten(config) | row
    try:
        curve = _evaluations(run / runs.EVAL, SCORES[score])
        recorded = row.get("evaluations", "")
        if sweep is not None and recorded.isdigit() and len(curve) < int(recorded):
            raise _Bad(
                f"{run / runs.EVAL} has {len(curve)} evaluations where {sweep.csv} line "
                f"{sweep.line} records {recorded}: rows are missing (truncated or rewritten)",
                "rerun the trial (empty its directory and run the sweep again)",
            )
    except _Bad as bad:
        bad.settings, bad.task = settings, str(config["env"])
        raise
    values = [point[2] for point in curve]
    value = values[-1] if which == "final" else max(values)
    identity = tuple(sorted((k, repr(v)) for k, v in _flatten(config).items()))
    return Trial(run, "run", settings, float(value), str(config["env"]), curve, identity)


def _estimator_trials(
    folder: Path, component: str | None, sweep: _SweepRow | None
) -> tuple[list[Trial], list[LeftOut]]:
    path = folder / "comparison.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise _Bad(
            f"{path} is not valid JSON ({err})", "run robolab estimate --out again"
        ) from None
    if not (
        isinstance(data, dict)
        and isinstance(data.get("estimators"), dict)
        and isinstance(data.get("env"), str)
    ):
        raise _Bad(
            f"{path} is not an estimator comparison (an object with env and estimators)",
            "run robolab estimate --out again",
        )
    names = data.get("state_names") or []
    chosen = component or (names[0] if names else None)
    settings = {k: v for k, v in data.items() if not isinstance(v, (dict, list))}
    identity = tuple(sorted((k, repr(v)) for k, v in settings.items() if k != "seconds"))
    settings |= dict(sweep.values) if sweep else {}
    trials, left = [], []
    if not data["estimators"]:
        raise _Bad(f"{path} compares no estimators", "run robolab estimate --out again")
    for name, result in data["estimators"].items():
        rmse = result.get("rmse") if isinstance(result, dict) else None
        if not isinstance(rmse, dict):
            raise _Bad(f"{path}: estimator {name!r} has no RMSE", "run robolab estimate again")
        if chosen not in rmse:
            raise ValueError(
                f"{path} has no RMSE of {chosen!r}; its components are "
                f"{', '.join(rmse)} (choose one with --component)"
            )
        value = rmse[chosen]
        mine = settings | {"estimator": name, "component": chosen}
        if not (is_real(value) and math.isfinite(value)):
            what = "missing (NaN: the estimator diverged?)" if value is None else repr(value)
            left.append(
                LeftOut(
                    folder,
                    f"{path}: the RMSE of {chosen} of {name} is {what}",
                    "compare another component (--component), or rerun the comparison",
                    settings=mine,
                    task=data["env"],
                )
            )
            continue
        trials.append(
            Trial(folder, "estimator", mine, float(value), data["env"], [], (*identity, name))
        )
    return trials, left


def _duplicates(trials: list[Trial]) -> tuple[list[Trial], list[LeftOut]]:
    """The first trial found (in the order of the directories given) of each identity; the
    others as left out."""
    first: dict[tuple[Any, ...], Trial] = {}
    kept, left = [], []
    for trial in trials:
        seen = first.setdefault((trial.kind, trial.identity), trial)
        if seen is trial:
            kept.append(trial)
            continue
        what = "config.yaml" if trial.kind == "run" else "comparison.json settings"
        left.append(
            LeftOut(
                trial.path,
                f"{trial.path} is {seen.path} again (identical {what}, seed "
                f"{trial.settings.get('seed', '-')}): one run found twice would count as two",
                "remove the copy",
                settings=trial.settings,
                task=trial.task,
            )
        )
    return kept, left


def collect(
    paths: Sequence[str | Path],
    *,
    score: str = "return",
    which: str = "final",
    component: str | None = None,
    skip_bad: bool = False,
) -> Found:
    """Every trial under ``paths`` and every trial left out (see the module docstring).

    Raises :class:`Unscorable` for a trial that cannot be scored unless ``skip_bad``, and a
    ValueError for a directory of ``paths`` that yields no trial unless ``skip_bad``, or when
    nothing at all can be compared."""
    if score not in SCORES:
        raise ValueError(f"score must be one of {', '.join(SCORES)}, got {score!r}")
    if which not in ("final", "best"):
        raise ValueError(f"which must be 'final' or 'best', got {which!r}")
    for given in paths:
        if not Path(given).is_dir():
            raise FileNotFoundError(
                f"{given} is not a directory; give run directories, sweep directories or "
                "'robolab estimate' output directories"
            )
    trials: list[Trial] = []
    left: list[LeftOut] = []
    seen: set[Path] = set()
    covered: dict[Path, set[Path]] = {}  # per given directory, the trials' folders under it
    for given in paths:
        root = Path(given)
        mine = covered.setdefault(root, set())
        sweeps = _Sweeps()
        sweeps.read(root)
        sweeps.read(root.parent)  # a run of a sweep, named by itself, keeps its settings
        for folder in _walk(root):
            key = folder.resolve()
            mine.add(key)
            if key in seen:
                continue
            seen.add(key)
            sweeps.read(folder.parent)
            damage = sweeps.damaged.get(folder.parent.resolve())
            row = sweeps.rows.get(key)
            if damage is not None:
                left.append(
                    LeftOut(folder, f"{folder}: its sweep's {damage.reason}", damage.remedy)
                )
            elif row is not None and not row.finished:
                left.append(_unfinished(folder, row))
            else:
                found, dropped = _trials_of(folder, row, score, which, component)
                trials += found
                left += dropped
        left += [item for item in sweeps.damaged.values() if item.path.resolve() not in seen]
        seen |= {item.path.resolve() for item in sweeps.damaged.values()}
        for key, row in sweeps.rows.items():  # rows of the sweeps under root not walked
            if key not in seen and row.csv.parent.resolve().is_relative_to(root.resolve()):
                seen.add(key)
                mine.add(key)
                left.append(_not_walked(key, row))
    kinds = {t.kind for t in trials}
    if len(kinds) > 1:
        raise ValueError(
            "found both training runs and estimator comparisons; compare one kind at a time"
        )
    trials, twice = _duplicates(trials)
    left += twice
    bad = [item for item in left if item.bad]
    if bad and not skip_bad:
        raise Unscorable(bad)
    if not trials:
        what = f" that can be scored ({len(left)} left out: {left[0].reason})" if left else ""
        raise ValueError(
            f"found no evaluated runs or estimator comparisons under "
            f"{', '.join(map(str, paths))}{what}; give directories that 'robolab train' "
            "(with eval.csv), 'robolab sweep' or 'robolab estimate' wrote"
        )
    scored = {t.path.resolve() for t in trials}
    empty = [root for root, folders in covered.items() if not folders & scored]
    if empty and not skip_bad:
        root = empty[0]
        count = sum(1 for item in left if item.path.resolve() in covered[root])
        what = f"its {count} trials were left out" if count else "it holds none"
        raise ValueError(
            f"{root} yields no evaluated run or estimator comparison ({what}); leave it out "
            f"of the directories compared, {SKIP_HINT}"
        )
    return Found(trials, left, empty)


class _Sweeps:
    """The ``trials.csv`` files read for one directory: their rows by run directory, and
    the sweep directories whose file is damaged."""

    def __init__(self) -> None:
        self.rows: dict[Path, _SweepRow] = {}
        self.damaged: dict[Path, LeftOut] = {}
        self._read: set[Path] = set()

    def read(self, folder: Path) -> None:
        key = folder.resolve()
        if key in self._read:  # once per sweep directory, not once per trial
            return
        self._read.add(key)
        try:
            self.rows |= _read_trials_csv(folder)
        except _Bad as bad:
            self.damaged[key] = LeftOut(folder / "trials.csv", bad.reason, bad.remedy)


def _trials_of(
    folder: Path, row: _SweepRow | None, score: str, which: str, component: str | None
) -> tuple[list[Trial], list[LeftOut]]:
    """The trials of one run directory or estimator comparison, or why it has none."""
    try:
        if (folder / "comparison.json").is_file() and not any(
            (folder / name).is_file() for name in _RUN_FILES
        ):
            return _estimator_trials(folder, component, row)
        return [_run_trial(folder, row, score, which)], []
    except _Bad as bad:
        settings = bad.settings or (dict(row.values) if row else None)
        task = bad.task or (settings or {}).get("env")
        return [], [LeftOut(folder, bad.reason, bad.remedy, True, settings, task)]


def _not_walked(key: Path, row: _SweepRow) -> LeftOut:
    """A ``trials.csv`` row whose directory holds no run: unfinished, or missing."""
    if not row.finished:
        return _unfinished(key, row)
    status = row.values.get("status") or "finished"
    what = "holds no run" if key.is_dir() else "is missing"
    return LeftOut(
        key,
        f"{row.csv} line {row.line} lists {key.name} as {status}, but {key} {what}",
        "rerun the sweep (it runs the trial again)",
        settings=dict(row.values),
        task=row.values.get("env"),
    )


def _unfinished(folder: Path, row: _SweepRow) -> LeftOut:
    return LeftOut(
        folder,
        f"{folder}: the trial did not finish ({row.csv} line {row.line}: status "
        f"{row.values.get('status')!r})",
        "rerun the sweep",
        bad=False,
        settings=dict(row.values),
        task=row.values.get("env"),
    )


def find_trials(
    paths: Sequence[str | Path],
    *,
    score: str = "return",
    which: str = "final",
    component: str | None = None,
    skip_bad: bool = False,
) -> list[Trial]:
    """The trials of :func:`collect` (the runs it leaves out are in its :class:`Found`)."""
    return collect(paths, score=score, which=which, component=component, skip_bad=skip_bad).trials
