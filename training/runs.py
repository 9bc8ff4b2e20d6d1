"""Run directories: ``runs/<env>__<algo>__<seed>__<time>/``.

A run holds ``config.yaml`` (the fully resolved settings), ``metrics.csv`` (one row per
episode, appended and flushed as training goes, so an interrupted run keeps every finished
episode), ``eval.csv`` (periodic greedy evaluations), the final policy (``q_table.npz`` or
``model.zip``), the best policy by periodic greedy evaluation (``q_table_best.npz`` or
``best_model.zip``), ``checkpoints/`` (files plus a SHA-256 manifest written last) and
``learning_curve.png``. Files other than the CSVs are written through
:func:`robolab.fileio.atomic_path`, so a crash never leaves a half-written file; a CSV row is
written whole or not at all. One process writes a run at a time (:func:`lock`).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import shutil
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

from robolab.checks import did_you_mean
from robolab.fileio import (
    DirectoryLock,
    atomic_path,
    atomic_write_text,
    disk_full_error,
    is_disk_full,
)
from robolab.registry import canonical_id

__all__ = [
    "PRETRAINED",
    "policy_path",
    "shipped_policies",
    "open_new_run",
    "CHECKPOINTS",
    "CONFIG",
    "CURVE",
    "EVAL",
    "EVAL_COLUMNS",
    "METRICS",
    "METRIC_COLUMNS",
    "CsvDamage",
    "CsvLog",
    "StopSignals",
    "intact_checkpoints",
    "load_config",
    "claim_run_dir",
    "lock",
    "new_run_dir",
    "plot_learning_curve",
    "prune_checkpoints",
    "csv_number",
    "read_csv",
    "read_csv_table",
    "read_json",
    "read_yaml",
    "rewrite_csv",
    "truncate_csv_after",
    "run_name",
    "save_config",
    "sha256",
    "verify_manifest",
    "write_manifest",
    "yaml_reason",
]

CONFIG, METRICS, EVAL, CURVE = "config.yaml", "metrics.csv", "eval.csv", "learning_curve.png"
# The columns of metrics.csv (one row an episode) and eval.csv (one row an evaluation), the
# same for tabular and deep runs.
METRIC_COLUMNS = ("episode", "return", "length", "epsilon", "wall_time", "timesteps")
EVAL_COLUMNS = (
    "episode",
    "timesteps",
    "mean_return",
    "std_return",
    "success_rate",
    "mean_coverage",
    "wall_time",
)
CHECKPOINTS = "checkpoints"


def run_name(env: str, algo: str, seed: int, when: float | None = None) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(when))
    return f"{env.split('/')[-1]}__{algo}__{seed}__{stamp}"


def new_run_dir(root: str | Path, env: str, algo: str, seed: int) -> Path:
    """A fresh directory under ``root`` (a suffix keeps two runs in the same second apart)."""
    root = Path(root)
    base = run_name(env, algo, seed)
    for i in range(1000):
        path = root / (base if i == 0 else f"{base}-{i}")
        try:
            path.mkdir(parents=True, exist_ok=False)
            return path
        except FileExistsError:
            continue
    raise RuntimeError(f"could not create a run directory under {root}")


def claim_run_dir(path: str | Path) -> Path:
    """``path`` as a new run directory (made with its parents), for a caller that chooses the
    run's path itself (a sweep's trial); a directory already there is refused unless empty."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if any(path.iterdir()):
        raise FileExistsError(
            f"{path} already holds files; a new run needs an empty or new directory"
        )
    return path


def lock(run: str | Path) -> DirectoryLock:
    """The lock a process holds on ``run`` while it writes it (a second writer is refused).

    Use it as::

        with runs.lock(run):
            ...
    """
    return DirectoryLock(run, what="run")


def save_config(run: Path, config: dict[str, Any]) -> None:
    atomic_write_text(run / CONFIG, yaml.safe_dump(config, sort_keys=False))


@contextlib.contextmanager
def open_new_run(
    runs_root: str | Path | None,
    run_dir: str | Path | None,
    env: str,
    algo: str,
    seed: int,
    resolved: dict[str, Any],
) -> Iterator[Path]:
    """A new run directory (``run_dir``, or a fresh one under ``runs_root``), locked for the
    block, with its ``config.yaml`` written; if the config cannot be written the directory
    is removed (nothing of the run is worth keeping)."""
    run = new_run_dir(runs_root, env, algo, seed) if run_dir is None else claim_run_dir(run_dir)
    held = lock(run).acquire()
    try:
        try:
            save_config(run, resolved)
        except BaseException:
            held.release()
            shutil.rmtree(run, ignore_errors=True)
            raise
        yield run
    finally:
        held.release()


# -- YAML and JSON files, named in their errors ---------------------------------------------------
def yaml_reason(err: yaml.YAMLError) -> str:
    """What a YAML parser found wrong, and where: "expected ..., at line 2, column 1"."""
    problem = getattr(err, "problem", None)
    mark = getattr(err, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{problem or str(err).splitlines()[0]}{where}"


def read_yaml(path: str | Path, remedy: str = "fix the file") -> Any:
    """The YAML document in ``path``; a ValueError naming the file, the line and what is
    wrong if it is not YAML (or not text)."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise ValueError(f"{path} is not valid YAML ({yaml_reason(err)}); {remedy}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not valid YAML (not UTF-8 text); {remedy}") from None


def read_json(path: str | Path, remedy: str = "restore the file or write it again") -> Any:
    """The JSON document in ``path``; a ValueError naming the file and the line if it is not
    JSON (or not text)."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{path} is not valid JSON ({err.msg} at line {err.lineno}, column {err.colno}); "
            f"{remedy}"
        ) from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not valid JSON (not UTF-8 text); {remedy}") from None


def load_config(run: str | Path) -> dict[str, Any]:
    """The run's ``config.yaml`` as a mapping with at least ``env`` and ``algo``; a run made
    under a deprecated env id (:data:`robolab.registry.DEPRECATED_IDS`) reads as its id now."""
    run = Path(run)
    path = run / CONFIG
    if not path.is_file():
        raise FileNotFoundError(
            f"{run} is not a run directory (it has no {CONFIG}); pass a directory that "
            "'robolab train' wrote, e.g. runs/CartPole-v0__q-learning__0__<time>"
        )
    config = read_yaml(path, "restore the file or retrain")
    if (
        not isinstance(config, dict)
        or not isinstance(config.get("env"), str)
        or not isinstance(config.get("algo"), str)
    ):
        raise ValueError(
            f"{path} does not hold a run's settings (a mapping with env and algo); "
            "restore the file or retrain"
        )
    if ":" in config["env"]:  # gymnasium.make imports the module named before the ':'
        raise ValueError(
            f"{path}: env {config['env']!r} names a module to import; a run's env is a "
            "registered id such as robolab/CartPole-v0"
        )
    config["env"] = canonical_id(config["env"])
    return config


# -- shipped policies ------------------------------------------------------------------------------
PRETRAINED = "pretrained:"


def shipped_policies() -> dict[str, Path]:
    """The policies robolab ships, by name (``pretrained:<name>``): small run directories
    under the package's models/pretrained/, found installed or in a checkout."""
    from robolab.assets import models_dir

    folder = models_dir() / "pretrained"
    if not folder.is_dir():
        return {}
    return {p.name: p for p in sorted(folder.iterdir()) if (p / CONFIG).is_file()}


def policy_path(spec: str | Path) -> Path:
    """The path a policy name means: ``pretrained:<name>`` a shipped policy; a path that does
    not exist here but starts ``models/`` the same path in robolab's models (the checkout's
    ``models/pretrained/cleaner`` from any directory); anything else itself."""
    name = str(spec)
    if name.startswith(PRETRAINED):
        shipped = shipped_policies()
        key = name[len(PRETRAINED) :]
        if key not in shipped:
            raise FileNotFoundError(
                f"unknown shipped policy {name!r}{did_you_mean(key, shipped)}; robolab ships "
                f"{', '.join(PRETRAINED + k for k in shipped) or 'none'}"
            )
        return shipped[key]
    path = Path(name)
    if not path.exists() and path.parts[:1] == ("models",):
        from robolab.assets import models_dir

        inside = models_dir().joinpath(*path.parts[1:])
        if inside.exists():
            return inside
    return path


# -- CSV logs --------------------------------------------------------------------------------------
def _csv_line(columns: list[str], row: dict[str, Any]) -> str:
    buffer = io.StringIO()
    csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n").writerow(row)
    return buffer.getvalue()


class CsvLog:
    """Append rows to a CSV file, each row whole (one ``write`` of its bytes) and flushed.

    A row that does not fit on the disk is cut back off the file, so the file ends with the
    last complete row, and the error is :class:`robolab.fileio.DiskFullError`.
    """

    def __init__(self, path: Path, columns: Iterable[str]) -> None:
        self.path, self.columns = Path(path), list(columns)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if new:
            self._append(",".join(self.columns) + "\n")

    def _append(self, text: str) -> None:
        assert self._fd is not None, f"{self.path} is closed"
        data = text.encode("utf-8")
        end = os.fstat(self._fd).st_size
        try:
            written = os.write(self._fd, data)
            if written != len(data):  # a short write: the disk filled up mid-row
                raise OSError(28, "No space left on device")
        except OSError as err:
            os.ftruncate(self._fd, end)  # drop the partial row
            if is_disk_full(err):
                raise disk_full_error(self.path) from err
            raise

    def write(self, row: dict[str, Any]) -> None:
        self._append(_csv_line(self.columns, row))

    def close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)


def read_csv(
    path: Path, remedy: str = "restore the file, or train the run again"
) -> list[dict[str, float]]:
    """The rows of a run's CSV log (``metrics.csv``, ``eval.csv``) as numbers (an empty cell
    is NaN); none if the file is absent. A damaged file is a ValueError that names it, the
    line and what is wrong there."""
    path = Path(path)
    if not path.is_file():
        return []
    rows: list[dict[str, float]] = []
    reader = None
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            for row in reader:
                if None in row:
                    raise ValueError(f"more values than its {len(reader.fieldnames or [])} columns")
                out = {}
                for column, text in row.items():
                    try:
                        out[column] = float(text) if text not in ("", None) else math.nan
                    except ValueError:
                        raise ValueError(f"{column} is {text!r}, not a number") from None
                rows.append(out)
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a CSV text file (not UTF-8); {remedy}") from None
    except (csv.Error, ValueError) as err:
        line = reader.line_num if reader is not None else 1
        raise ValueError(f"{path}, line {line}: {err}; {remedy}") from None
    return rows


class CsvDamage(ValueError):
    """A CSV file that is not as :class:`CsvLog` or :func:`rewrite_csv` leave one: ``path``,
    the 1-based ``line`` that is wrong (None: the whole file) and ``what`` is wrong with it."""

    def __init__(self, path: Path, line: int | None, what: str) -> None:
        self.path, self.line, self.what = Path(path), line, what
        super().__init__(f"{path}{'' if line is None else f' line {line}'} {what}")


def _snippet(text: str, limit: int = 40) -> str:
    return repr(text if len(text) <= limit else text[:limit] + "...")


def read_csv_table(
    path: Path, required: Sequence[str] = ()
) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """The header and the rows of a CSV file, each row ``(line, fields)``, read strictly; for
    a reader that must not take a damaged file for a shorter or different one (:func:`read_csv`
    stays lenient, for runs being written).

    The file must be UTF-8 text (a byte-order mark is allowed), start with a header naming
    every column of ``required``, end every line with its line ending (the writers here write
    each row with its newline in one write, so a last line without one is a row cut short),
    hold no blank line, and give every row as many fields as the header. Anything else is a
    :class:`CsvDamage` naming the first line that is wrong.
    """
    path = Path(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise CsvDamage(
            path, line, f"is not UTF-8 text (byte {err.start}): damaged, or not a CSV file"
        ) from err
    if not text:
        raise CsvDamage(path, None, "is empty (not even a header)")
    if "\0" in text:  # what a crash can leave in place of the blocks it never wrote
        line = text.count("\n", 0, text.index("\0")) + 1
        raise CsvDamage(path, line, "holds NUL bytes: damaged")
    reader = csv.reader(io.StringIO(text, newline=""))
    records: list[tuple[int, list[str]]] = []
    try:
        for fields in reader:
            records.append((reader.line_num, fields))
    except csv.Error as err:
        raise CsvDamage(path, reader.line_num + 1, f"is not CSV ({err})") from err
    ended = text.endswith(("\n", "\r"))
    header: list[str] = []
    rows: list[tuple[int, list[str]]] = []
    for k, (line, fields) in enumerate(records):
        if k == len(records) - 1 and not ended:
            last = text.splitlines()[-1]
            raise CsvDamage(
                path,
                line,
                f"is cut short ({_snippet(last)} has no line ending: the file ends inside "
                "that row; its writer was stopped, or is still writing it)",
            )
        if not fields:
            raise CsvDamage(path, line, "is blank (the writers never write an empty line)")
        if k == 0:
            header = fields
            missing = [c for c in required if c not in header]
            if missing or len(set(header)) != len(header):
                what = f"lacks {', '.join(missing)}" if missing else "repeats a column"
                first = _snippet(",".join(fields))
                raise CsvDamage(
                    path,
                    line,
                    f"is not the header of a {path.name} robolab writes ({first} {what}): "
                    "unrelated text, or another file",
                )
        elif len(fields) != len(header):
            raise CsvDamage(
                path, line, f"has {len(fields)} fields where the header has {len(header)}"
            )
        else:
            rows.append((line, fields))
    return header, rows


# A decimal number as Python writes an int or a float (nan and inf included): no spaces,
# no underscores, no thousands separators.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.I)


def csv_number(text: str) -> float:
    """A CSV field as a number, strictly (see :data:`_NUMBER`); ValueError for anything else."""
    if not _NUMBER.fullmatch(text):
        raise ValueError(f"{_snippet(text)} is not a number")
    return float(text)


def rewrite_csv(path: Path, keep: Any) -> int:
    """Keep the rows of ``path`` (text as written) for which ``keep(row)`` holds; their count."""
    if not path.is_file():
        return 0
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        columns = list(reader.fieldnames or [])
        rows = [row for row in reader if keep(row)]
    text = ",".join(columns) + "\n" + "".join(_csv_line(columns, row) for row in rows)
    atomic_write_text(path, text)
    return len(rows)


def truncate_csv_after(path: Path, column: str, last: float) -> int:
    """Keep the rows of ``path`` whose ``column`` is at most ``last`` (a resumed run drops what
    it will play again); a damaged row (its number unreadable) goes too. Returns the count."""

    def keep(row: dict[str, str]) -> bool:
        try:
            return float(row[column]) <= last
        except (TypeError, ValueError, KeyError):
            return False

    return rewrite_csv(path, keep)


# -- checkpoints with a SHA-256 manifest ---------------------------------------------------------
def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(folder: Path, name: str, files: dict[str, str], **info: Any) -> Path:
    """``folder/<name>.json``: ``info`` plus the SHA-256 of each of ``files`` (key -> file name
    in ``folder``). Write it after the files, so a manifest exists only for a whole checkpoint."""
    manifest = dict(info) | {
        "files": dict(files),
        "sha256": {key: sha256(folder / file) for key, file in files.items()},
    }
    path = folder / f"{name}.json"
    atomic_write_text(path, json.dumps(manifest, indent=1))
    return path


def verify_manifest(path: Path) -> tuple[dict[str, Any], str | None]:
    """``(manifest, None)`` if every file it names is there with its SHA-256, else
    ``(manifest or {"files": {}}, the reason)``."""
    try:
        manifest = json.loads(path.read_text())
        files, digests = manifest["files"], manifest["sha256"]
        for key, name in files.items():
            file = path.parent / name
            if not file.is_file():
                return manifest, f"{name} is missing"
            if sha256(file) != digests[key]:
                return manifest, f"{name} does not match its SHA-256 (corrupted or half-written)"
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        return {"files": {}}, f"{path.name} is unreadable ({err})"
    return manifest, None


def _manifests(folder: Path) -> list[Path]:
    """A checkpoint folder's manifests, oldest first: ``<progress>.json``, digits only (the
    other JSON files there are the checkpoints' code-free policies)."""
    return sorted(p for p in folder.glob("*.json") if p.stem.isdigit())


def intact_checkpoints(run: Path) -> list[tuple[Path, dict[str, Any], str | None]]:
    """``run/checkpoints/<progress>.json`` newest first (names sort by progress), each as
    ``(manifest path, manifest, None if intact else the reason)``."""
    folder = Path(run) / CHECKPOINTS
    return [(p, *verify_manifest(p)) for p in reversed(_manifests(folder))]


def prune_checkpoints(run: Path, keep: int) -> None:
    """Delete all but the newest ``keep`` checkpoints (manifest first, then its files)."""
    folder = Path(run) / CHECKPOINTS
    for old in _manifests(folder)[:-keep] if keep > 0 else []:
        manifest, _ = verify_manifest(old)
        old.unlink(missing_ok=True)
        for name in manifest.get("files", {}).values():
            (folder / name).unlink(missing_ok=True)


# -- plots ---------------------------------------------------------------------------------------
def plot_learning_curve(run: Path, title: str, x: str = "episode") -> Path:
    """``learning_curve.png``: episode returns, their running mean, and greedy evaluations
    against ``x`` (``episode`` or ``timesteps``), drawn by :mod:`robolab.training.learning_curve`."""
    from robolab.training.learning_curve import Series, draw_curve, running_mean

    rows = read_csv(run / METRICS)
    evals = read_csv(run / EVAL)
    series = []
    if rows:
        xs = [r[x] for r in rows]
        ys = [r["return"] for r in rows]
        running, window = running_mean(ys)
        series += [
            Series(xs, ys, "#9ecae1", 1.2, "episode return"),
            Series(xs[window - 1 :], running, "#08519c", 2.75, f"mean of last {window}"),
        ]
    if evals:
        xs = [r[x] for r in evals]
        ys = [r["mean_return"] for r in evals]
        series.append(Series(xs, ys, "#e6550d", 1.8, "greedy evaluation", markers=True))
    out = run / CURVE
    with atomic_path(out) as tmp:
        draw_curve(tmp, series, title, xlabel=x, ylabel="return")
    return out


# -- stopping on a signal --------------------------------------------------------------------------
class StopSignals:
    """SIGINT and SIGTERM ask a training loop to stop at its next safe point (``requested``);
    a second SIGINT raises KeyboardInterrupt at once. Outside the main thread it does nothing
    (Python delivers signals to the main thread only)."""

    def __init__(self) -> None:
        self.requested: int | None = None  # the signal number that asked
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return self

        def handler(signum: int, frame: Any) -> None:
            if self.requested is not None and signum == signal.SIGINT:
                raise KeyboardInterrupt
            self.requested = signum

        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, handler)
        return self

    def __exit__(self, *exc: object) -> None:
        import signal

        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


def progress_bar(total: int, desc: str, unit: str, enabled: bool, **kwargs: Any):
    """The trainers' tqdm bar on stderr (``kwargs``: ``initial``, ``smoothing``, ...)."""
    import sys

    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=not enabled,
        file=sys.stderr,
        mininterval=0.5,
        **kwargs,
    )
