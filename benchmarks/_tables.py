"""The results tables from the benchmarks' own JSON lines: ``make results``.

Reads ``benchmarks/results/<script>.jsonl`` (written by ``_record.py``) and writes, for every
script :data:`PAGES` has tables for, ``docs/_results/<script>.md``; and the README's block
between ``<!-- results:headline -->`` and ``<!-- /results:headline -->``
(:data:`HEADLINE_MARKERS`) gets the headline table (:func:`headline`).

* A **run** is the lines one invocation of a script wrote: consecutive lines with the same
  ``started``, command, commit and ``source`` (:func:`group_runs`).
* A table's **row** is one thing measured, named by the fields of :attr:`Table.key`. Its
  figures are those of the newest line that measured it, so a run of one part (``--only``)
  renews its rows and leaves the others as they were; a column with ``history`` shows beside
  each figure the one it replaced: the newest measured on another commit before it.
* Each table is followed by the line saying when, where (cores, CPU), on which commit and
  with which command each run it shows was measured.
* A line with ``source`` holds figures the docs quoted from a measurement whose JSON lines
  were not kept; ``source`` says which change of which file quoted them, and its date and
  commit are that change's. Its rows are marked as not re-run.

The prose that says what a figure means is hand-written in ``docs/results.md``, around the
``{include}`` of each generated file (whole, or one table between its
``<!-- table NAME -->`` and ``<!-- /table NAME -->`` markers).

Run: ``python benchmarks/_tables.py`` (``--check``: write nothing, exit 1 when a generated file
differs from what the results give).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
DOCS_RESULTS = ROOT / "docs" / "_results"
README = ROOT / "README.md"
HEADLINE_MARKERS = ("<!-- results:headline -->", "<!-- /results:headline -->")
RESULTS_PAGE = "docs/results.md"
NOT_RERUN = "not re-run"


# --- lines and runs --------------------------------------------------------------------------


class ResultsError(ValueError):
    """A results file that cannot be read: the message names the file and line."""


def read_lines(path: Path) -> list[dict[str, Any]]:
    """The JSON objects of a ``.jsonl`` file, one a line (blank lines skipped)."""
    lines = []
    for number, text in enumerate(path.read_text().splitlines(), start=1):
        if not text.strip():
            continue
        try:
            line = json.loads(text)
        except json.JSONDecodeError as err:
            raise ResultsError(f"{path}:{number}: not a JSON line ({err.msg})") from None
        if not isinstance(line, dict):
            raise ResultsError(f"{path}:{number}: a JSON object is expected, not {text[:40]!r}")
        lines.append(line)
    return lines


def _run_key(line: Mapping[str, Any]) -> tuple:
    return tuple(line.get(k) for k in ("started", "command", "commit", "source"))


@dataclass(frozen=True)
class Run:
    """The lines of one invocation of a benchmark script, in the order it wrote them."""

    index: int  # its place in the file: a later run has a larger index
    lines: tuple[dict[str, Any], ...]

    def _first(self, name: str) -> Any:
        return self.lines[0].get(name)

    @property
    def date(self) -> str | None:
        return self._first("date")

    @property
    def commit(self) -> str | None:
        return self._first("commit")

    @property
    def command(self) -> str | None:
        return self._first("command")

    @property
    def source(self) -> str | None:
        """Where figures of a run that was not kept come from (None: measured as written)."""
        return self._first("source")

    @property
    def machine(self) -> Mapping[str, Any]:
        return self._first("machine") or {}

    def label(self) -> str:
        """Short: the day and the commit (and that it was not re-run)."""
        text = f"{(self.date or '?')[:10]}, `{self.commit or '?'}`"
        return f"{text}, {NOT_RERUN}" if self.source else text

    def where(self) -> str:
        cores, cpu = self.machine.get("cores"), self.machine.get("cpu")
        if cores is None and cpu is None:
            return "on a machine not recorded"
        return f"on {cores or '?'} cores ({cpu or 'CPU not recorded'})"

    def caption(self, labelled: bool = False) -> str:
        """When, where, which commit and which command (after the run's label when the table
        shows several runs)."""
        command = f"`{self.command}`" if self.command else "a command not recorded"
        if self.source:
            text = f"{self.source}; {self.where()}: {command}."
            return f"{self.label()}: {text}" if labelled else f"Not re-run: {text}"
        when = _when(self.date)
        if labelled:
            return f"{self.label()}: measured {when} {self.where()}: {command}."
        return f"Measured {when} {self.where()}, commit `{self.commit or '?'}`: {command}."

    def code_commit(self) -> str | None:
        """The commit without ``-dirty``: runs of one commit measured the same code."""
        return None if self.commit is None else self.commit.removesuffix("-dirty")


def _when(date: str | None) -> str:
    """An ISO date as ``2026-12-24 09:12 UTC``."""
    if not date:
        return "at a time not recorded"
    try:
        moment = datetime.datetime.fromisoformat(date).astimezone(datetime.timezone.utc)
    except ValueError:
        return date
    return moment.strftime("%Y-%m-%d %H:%M UTC")


def group_runs(lines: Iterable[dict[str, Any]]) -> list[Run]:
    """Consecutive lines with the same ``started``, ``command``, ``commit`` and ``source``
    are one run (lines written before ``started`` existed: the same command and commit)."""
    groups: list[list[dict[str, Any]]] = []
    for line in lines:
        if groups and _run_key(groups[-1][-1]) == _run_key(line):
            groups[-1].append(line)
        else:
            groups.append([line])
    return [Run(i, tuple(g)) for i, g in enumerate(groups)]


def load_runs(script: str, results: Path = RESULTS) -> list[Run]:
    """The runs of ``results/<script>.jsonl``, oldest first ([] when there is no file)."""
    path = results / f"{script}.jsonl"
    return group_runs(read_lines(path)) if path.is_file() else []


# --- values ---------------------------------------------------------------------------------


def get(line: Mapping[str, Any], path: str) -> Any:
    """A field by dotted path (``evaluate_mean_return.median``); None when absent."""
    value: Any = line
    for part in path.split("."):
        if isinstance(value, Mapping):
            value = value.get(part)
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            return None
    return value


def _missing(value: Any) -> bool:
    return value is None or isinstance(value, float) and math.isnan(value)


def num(digits: int = 0, unit: str = "", grouped: bool = True) -> Callable[[Any], str]:
    """A number with ``digits`` decimals (thousands grouped) and a unit: ``num(1, " s")``."""

    def fmt(value: Any) -> str:
        if _missing(value):
            return "-"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return str(value)
        text = f"{value:,.{digits}f}" if grouped else f"{value:.{digits}f}"
        return text + unit

    return fmt


def as_written(unit: str = "") -> Callable[[Any], str]:
    """A number as the line has it (no rounding; ints grouped), with a unit."""

    def fmt(value: Any) -> str:
        if _missing(value):
            return "-"
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, int):
            return f"{value:,}{unit}"
        if isinstance(value, float):
            return (f"{value:,.15g}" if abs(value) >= 1000 else f"{value:.15g}") + unit
        return str(value)

    return fmt


sig = as_written()


def times(digits: int = 2) -> Callable[[Any], str]:
    """A ratio: ``2.46x``."""
    return num(digits, "x")


def percent(digits: int = 1) -> Callable[[Any], str]:
    """A fraction as a percentage: 0.594 -> ``59.4 %``."""

    def fmt(value: Any) -> str:
        return "-" if _missing(value) else f"{100 * value:.{digits}f} %"

    return fmt


def met(value: Any) -> str:
    """A target's verdict."""
    if _missing(value):
        return "-"
    return "met" if value else "**not met**"


def text(value: Any) -> str:
    """A value as text; lists joined with commas."""
    if _missing(value):
        return "-"
    if isinstance(value, list):
        return ", ".join(text(v) for v in value)
    if isinstance(value, bool):
        return "yes" if value else "no"
    return str(value)


def code(value: Any) -> str:
    """A value as inline code."""
    return "-" if _missing(value) else f"`{value}`"


def spread(digits: int = 0, unit: str = "") -> Callable[[Any], str]:
    """``{"median", "min", "max"}`` as ``median (min to max)``."""
    one = num(digits, unit)

    def fmt(value: Any) -> str:
        if not isinstance(value, Mapping) or _missing(value.get("median")):
            return "-"
        low, high = value.get("min"), value.get("max")
        if _missing(low) or low == high:
            return one(value["median"])
        return f"{one(value['median'])} ({num(digits)(low)} to {num(digits)(high)})"

    return fmt


# --- tables ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Column:
    """A table column: its header, where its value comes from (a dotted field, or a function
    of the line) and how it is written; ``history``: the earlier figure of the row beside it."""

    header: str
    value: str | Callable[..., Any]
    fmt: Callable[[Any], str] = text
    history: bool = False
    # the value is a function of the line and the other lines of its run (a ratio of two
    # lines measured side by side)
    with_run: bool = False

    def of(self, line: Mapping[str, Any], run: Run) -> Any:
        if isinstance(self.value, str):
            return get(line, self.value)
        return self.value(line, run.lines) if self.with_run else self.value(line)

    def cell(self, line: Mapping[str, Any], run: Run) -> str:
        return _cell(self.fmt(self.of(line, run)))


def _cell(value: str) -> str:
    return value.replace("|", "\\|").replace("\n", " ")


@dataclass(frozen=True)
class Row:
    """A row of a table: the newest line that measured it, its run, and the newest line that
    measured the same on another commit before it (None if there is none)."""

    key: tuple
    line: dict[str, Any]
    run: Run
    earlier: tuple[dict[str, Any], Run] | None


@dataclass(frozen=True)
class Table:
    """One table of a results page.

    ``where``: the fields a line must have (a value, or a tuple of accepted values) to be a
    line of this table; ``key``: the fields that name a row (same key, same thing measured);
    ``title``: a heading above it; ``script``: the results file, when not the page's.
    """

    name: str
    where: Mapping[str, Any]
    key: tuple[str, ...]
    columns: tuple[Column, ...]
    title: str | None = None
    script: str | None = None
    order: Callable[[Mapping[str, Any]], Any] | None = None
    when: Callable[[Mapping[str, Any]], bool] | None = None
    # one row (the newest), written as a column of "what | figure": for a measurement with
    # many figures
    transpose: bool = False
    # the lines of one run that share a key (repeats of one measurement) made into the row's
    # line: for a median and range over the repeats
    combine: Callable[[list[dict[str, Any]]], dict[str, Any]] | None = None

    def takes(self, line: Mapping[str, Any]) -> bool:
        for name, wanted in self.where.items():
            value = get(line, name)
            if value not in (wanted if isinstance(wanted, tuple) else (wanted,)):
                return False
        return self.when is None or self.when(line)

    def row_key(self, line: Mapping[str, Any]) -> tuple:
        return tuple(json.dumps(get(line, k), sort_keys=True) for k in self.key)

    def rows(self, runs: Sequence[Run]) -> list[Row]:
        found: dict[tuple, list[tuple[dict[str, Any], Run]]] = {}
        for run in runs:
            for line in run.lines:
                if self.takes(line):
                    found.setdefault(self.row_key(line), []).append((line, run))
        rows = []
        for key, measured in found.items():
            if self.combine is not None:
                measured = self._combined(measured)
            line, run = measured[-1]
            # what it replaced: the newest figure measured on other code (a run again on
            # the same commit is the same measurement renewed)
            before = [
                (li, r)
                for li, r in measured
                if r.index < run.index and r.code_commit() != run.code_commit()
            ]
            rows.append(Row(key, line, run, before[-1] if before else None))
        if self.order is not None:
            rows.sort(key=lambda r: self.order(r.line))
        return rows

    def _combined(
        self, measured: list[tuple[dict[str, Any], Run]]
    ) -> list[tuple[dict[str, Any], Run]]:
        by_run: dict[int, tuple[list[dict[str, Any]], Run]] = {}
        for line, run in measured:
            by_run.setdefault(run.index, ([], run))[0].append(line)
        assert self.combine is not None
        return [(self.combine(lines), run) for lines, run in by_run.values()]

    def render(self, runs: Sequence[Run]) -> str | None:
        """The table in Markdown and the lines that say where its figures come from; None
        when no line of ``runs`` belongs to it."""
        rows = self.rows(runs)
        if not rows:
            return None
        if self.transpose:
            return self._render_transposed(max(rows, key=lambda r: r.run.index))
        with_history = any(c.history for c in self.columns) and any(r.earlier for r in rows)
        several = len({r.run.index for r in rows}) > 1
        header: list[str] = []
        for c in self.columns:
            header.append(c.header)
            if c.history and with_history:
                header.append(f"{c.header}: before")
        if several:
            header.append("measured")
        out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
        for row in rows:
            cells = []
            for c in self.columns:
                cells.append(c.cell(row.line, row.run))
                if c.history and with_history:
                    if row.earlier is None:
                        cells.append("-")
                    else:
                        line, run = row.earlier
                        cells.append(f"{c.cell(line, run)} ({run.label()})")
            if several:
                cells.append(row.run.label())
            out.append("| " + " | ".join(cells) + " |")
        shown = sorted({r.run.index: r.run for r in rows}.values(), key=lambda r: r.index)
        before = sorted(
            {r.earlier[1].index: r.earlier[1] for r in rows if r.earlier}.values(),
            key=lambda r: r.index,
        )
        notes = [run.caption(labelled=several) for run in shown]
        if with_history:
            notes += [f"Before: {run.caption(labelled=True)}" for run in before]
        out.append("")
        out.append("\n\n".join(notes))
        return "\n".join(out)

    def _render_transposed(self, row: Row) -> str:
        history = row.earlier is not None and any(c.history for c in self.columns)
        header = ["what", "figure"] + (["before"] if history else [])
        out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
        for c in self.columns:
            cells = [_cell(c.header), c.cell(row.line, row.run)]
            if history:
                if c.history and row.earlier is not None:
                    line, run = row.earlier
                    cells.append(f"{c.cell(line, run)} ({run.label()})")
                else:
                    cells.append("")
            out.append("| " + " | ".join(cells) + " |")
        notes = [row.run.caption()]
        if history and row.earlier is not None:
            notes.append(f"Before: {row.earlier[1].caption(labelled=True)}")
        return "\n".join([*out, "", "\n\n".join(notes)])


@dataclass(frozen=True)
class Page:
    """The generated file ``docs/_results/<script>.md``: its tables, in order."""

    script: str
    tables: tuple[Table, ...]
    extra_scripts: tuple[str, ...] = field(default=())

    @property
    def scripts(self) -> tuple[str, ...]:
        return (self.script, *self.extra_scripts)

    def header(self) -> str:
        files = ", ".join(f"benchmarks/results/{s}.jsonl" for s in self.scripts)
        return (
            f"<!-- Generated by `make results` (benchmarks/_tables.py) from {files}: "
            "edit those, not this file. -->"
        )

    def render(self, results: Path = RESULTS) -> str | None:
        """The page's text; None when none of its results files has a line for it."""
        runs = {s: load_runs(s, results) for s in self.scripts}
        parts = []
        for table in self.tables:
            body = table.render(runs[table.script or self.script])
            if body is None:
                continue
            title = f"### {table.title}\n\n" if table.title else ""
            parts.append(
                f"<!-- table {table.name} -->\n{title}{body}\n<!-- /table {table.name} -->"
            )
        if not parts:
            return None
        return self.header() + "\n\n" + "\n\n".join(parts) + "\n"


GENERATED_MARK = "<!-- Generated by `make results`"


def is_generated(path: Path) -> bool:
    """Whether ``path`` is a file this script wrote (its first line says so)."""
    return path.is_file() and path.read_text().startswith(GENERATED_MARK)


# --- the README's headline --------------------------------------------------------------------


@dataclass(frozen=True)
class Headline:
    """A row of the README's headline table: what it shows, and the figure made from the
    results of ``script`` (None when they do not have it yet) with the runs it used."""

    what: str
    script: str
    figure: Callable[[Sequence[Run]], tuple[str, list[Run]] | None]


def newest(runs: Sequence[Run], **where: Any) -> tuple[dict[str, Any], Run] | None:
    """The newest line whose fields have the values ``where`` gives (dotted names as
    ``a__b``), with its run."""
    for run in reversed(runs):
        for line in reversed(run.lines):
            if all(get(line, k.replace("__", ".")) == v for k, v in where.items()):
                return line, run
    return None


def headline(rows: Sequence[Headline], results: Path = RESULTS) -> str:
    """The headline table (what, figure, when and where) and a link to the Results page."""
    cache: dict[str, list[Run]] = {}
    body = ["| result | figure | measured |", "| --- | --- | --- |"]
    for row in rows:
        runs = cache.setdefault(row.script, load_runs(row.script, results))
        made = row.figure(runs)
        if made is None:
            continue
        figure, used = made
        when = "; ".join(dict.fromkeys(r.label() for r in used))
        body.append(f"| {_cell(row.what)} | {_cell(figure)} | {when} |")
    if len(body) == 2:
        body.append("| no results recorded yet | - | - |")
    return "\n".join(
        [
            *body,
            "",
            f"Each figure with its machine, command and the figures it replaced: [Results]({RESULTS_PAGE}).",
        ]
    )


def replace_block(text: str, block: str, markers: tuple[str, str] = HEADLINE_MARKERS) -> str | None:
    """``text`` with what lies between the two markers replaced by ``block``; None when the
    text has neither marker."""
    start, end = markers
    i, j = text.find(start), text.find(end)
    if i < 0 and j < 0:
        return None
    if i < 0 or j < i:
        raise ResultsError(f"the markers {start} and {end} must both be there, in that order")
    return text[: i + len(start)] + "\n" + block + "\n" + text[j:]


# --- writing and checking ---------------------------------------------------------------------


def generated(
    results: Path = RESULTS,
    pages_dir: Path = DOCS_RESULTS,
    readme: Path = README,
    pages: Mapping[str, Page] | None = None,
    headline_rows: Sequence[Headline] | None = None,
) -> tuple[dict[Path, str], list[str]]:
    """What ``make results`` writes: {path: text}, and what it leaves alone and why."""
    if pages is None or headline_rows is None:
        import _pages  # the specifications, which import this module's machinery

        pages = _pages.PAGES if pages is None else pages
        headline_rows = _pages.HEADLINE if headline_rows is None else headline_rows
    out: dict[Path, str] = {}
    skipped = []
    for script, page in pages.items():
        text = page.render(results)
        target = pages_dir / f"{script}.md"
        if text is None:
            skipped.append(f"{target}: no results for it in {results}, left as it is")
        else:
            out[target] = text
    if readme.is_file():
        block = replace_block(readme.read_text(), headline(headline_rows, results))
        if block is None:
            start, end = HEADLINE_MARKERS
            skipped.append(
                f"{readme}: no {start} ... {end} block, so no headline table "
                "(put the two markers on lines of their own where it goes)"
            )
        else:
            out[readme] = block
    return out, skipped


def differences(
    results: Path = RESULTS,
    pages_dir: Path = DOCS_RESULTS,
    readme: Path = README,
    pages: Mapping[str, Page] | None = None,
    headline_rows: Sequence[Headline] | None = None,
) -> list[Path]:
    """The generated files whose text is not what the results give."""
    out, _ = generated(results, pages_dir, readme, pages, headline_rows)
    return [p for p, t in out.items() if not p.is_file() or p.read_text() != t]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if a file is out of date"
    )
    args = parser.parse_args(argv)
    try:
        out, skipped = generated()
    except ResultsError as err:
        print(f"make results: error: {err}", file=sys.stderr)
        return 2
    for note in skipped:
        print(f"make results: {note}", file=sys.stderr)
    stale = [p for p, t in out.items() if not p.is_file() or p.read_text() != t]
    if args.check:
        for path in stale:
            print(f"make results: {path.relative_to(ROOT)} is out of date", file=sys.stderr)
        return 1 if stale else 0
    from robolab.fileio import atomic_write_text

    for path in stale:
        atomic_write_text(path, out[path])
        print(f"make results: wrote {path.relative_to(ROOT)}", file=sys.stderr)
    if not stale:
        print("make results: every table is up to date", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
