"""What an env class says about itself in code: its docstring's sections and Arguments table,
and its constructor's keyword arguments.

The docstring is the env's spec in Gymnasium's form (``## Description``, ``## Action Space``,
..., ``## Version History``; see ``robolab/envs/cartpole.py``); the Arguments section holds a
Markdown table whose first column is ``Name`` and whose ``Meaning`` column explains each
argument. :func:`arguments_table` sets that table beside :func:`inspect.signature`: the types
and defaults come from the code, so the page cannot disagree with it.
"""

from __future__ import annotations

import inspect
import math
import re
from typing import Any

from mddocstrings import rst_roles_to_myst

SECTIONS = (
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
)
_HEADING = re.compile(r"^##\s+(.+?)\s*$")
_NAME = re.compile(r"`([A-Za-z_]\w*)`")


def sections(cls: type) -> list[tuple[str, str]]:
    """The ``## Title`` sections of a class's docstring, in order (text before the first
    heading is the start of the description)."""
    doc = inspect.getdoc(cls) or ""
    out: list[tuple[str, list[str]]] = [("", [])]
    for line in doc.splitlines():
        heading = _HEADING.match(line)
        if heading:
            out.append((heading.group(1), []))
        else:
            out[-1][1].append(line)
    result = [(title, "\n".join(body).strip()) for title, body in out]
    if result and result[0] == ("", ""):
        result.pop(0)
    return result


def covered(titles: list[str]) -> set[str]:
    """Which of :data:`SECTIONS` the headings cover (``Starting State, Episode End`` is two)."""
    parts = {p.strip().lower() for t in titles for p in re.split(r",| and | / ", t)}
    return {s for s in SECTIONS if s.lower() in parts}


def _cells(row: str) -> list[str]:
    row = row.strip()
    if row.startswith("|"):
        row = row[1:]
    if row.endswith("|") and not row.endswith("\\|"):
        row = row[:-1]
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", row)]


def tables(text: str) -> list[tuple[int, int, list[list[str]]]]:
    """Markdown tables in ``text``: (first line, end line, rows of cells, header first)."""
    lines = text.splitlines()
    found, i = [], 0
    while i < len(lines):
        if (
            lines[i].lstrip().startswith("|")
            and i + 1 < len(lines)
            and set(lines[i + 1].strip()) <= set("|-: ")
            and "-" in lines[i + 1]
        ):
            start, rows = i, [_cells(lines[i])]
            i += 2
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            found.append((start, i, rows))
        else:
            i += 1
    return found


def argument_rows(text: str) -> tuple[int, int, dict[str, dict[str, str]]] | None:
    """The Arguments table: the first table whose header starts with Name; name -> cells."""
    for start, end, rows in tables(text):
        header = [h.lower() for h in rows[0]]
        if not header or header[0] != "name":
            continue
        documented: dict[str, dict[str, str]] = {}
        for row in rows[1:]:
            cells = dict(zip(header, row + [""] * (len(header) - len(row)), strict=False))
            for name in _NAME.findall(row[0]):
                documented[name] = cells
        return start, end, documented
    return None


def documented_arguments(cls: type) -> dict[str, dict[str, str]]:
    """Argument name -> its row in the Arguments table of ``cls`` or, for arguments it passes
    on (``**kwargs``), of the bases it refines."""
    out: dict[str, dict[str, str]] = {}
    for klass in reversed(cls.__mro__):
        if "__doc__" not in vars(klass) or not klass.__doc__:
            continue
        for title, body in sections(klass):
            if "arguments" in title.lower():
                table = argument_rows(body)
                if table:
                    out.update(table[2])
    return out


def parameters(cls: type) -> list[inspect.Parameter]:
    """The constructor's keyword arguments in order, following ``**kwargs`` up the bases
    (the names are :func:`robolab.checks.accepted_arguments`')."""
    from robolab.checks import accepted_arguments

    names = accepted_arguments(cls) or []
    found: dict[str, inspect.Parameter] = {}
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        for p in inspect.signature(klass.__init__).parameters.values():
            found.setdefault(p.name, p)
    return [found[n] for n in names if n in found]


def _value(value: Any) -> str:
    if value is inspect.Parameter.empty:
        return "required"
    if isinstance(value, float) and math.isfinite(value) and value != round(value, 6):
        return f"`{value:.6g}`"
    return f"`{value!r}`"


def _annotation(p: inspect.Parameter) -> str:
    if p.annotation is inspect.Parameter.empty:
        return ""
    text = p.annotation if isinstance(p.annotation, str) else inspect.formatannotation(p.annotation)
    return "`" + text.replace("|", "\\|") + "`"


def _cell(text: str) -> str:
    return text.replace("\n", " ").replace("|", "\\|").strip()


def arguments_table(env_id: str, cls: type, registered: dict[str, Any], problems: list[str]) -> str:
    """The constructor's arguments: name, type and default from the code (``registered``: the
    arguments an id is registered with, shown as its defaults), meaning from the docstring.
    An argument without a row, or a row without an argument, is appended to ``problems``."""
    rows = documented_arguments(cls)
    params = parameters(cls)
    taken = {p.name for p in params}
    out = [
        "| Name | Type | Default | Meaning |",
        "| --- | --- | --- | --- |",
    ]
    for p in params:
        row = rows.get(p.name)
        if row is None:
            problems.append(
                f"{env_id}: the constructor's argument {p.name!r} has no row in the "
                f"Arguments table of {cls.__qualname__}'s docstring"
            )
            meaning = ""
        else:
            meaning = row.get("meaning") or list(row.values())[-1]
        default = _value(p.default)
        if p.name in registered:
            default = f"{_value(registered[p.name])} (this id; the class: {default})"
        out.append(
            f"| `{p.name}` | {_annotation(p)} | {_cell(default)} | "
            f"{_cell(rst_roles_to_myst(meaning))} |"
        )
    own = next((b for t, b in sections(cls) if "arguments" in t.lower()), "")
    own_rows = (argument_rows(rst_roles_to_myst(own)) or (0, 0, {}))[2]
    for name in own_rows:  # rows a base documents for its own arguments are not this env's
        if name not in taken:
            problems.append(
                f"{env_id}: the Arguments table of {cls.__qualname__}'s docstring names "
                f"{name!r}, which the constructor does not take"
            )
    return "\n".join(out)
