"""The code blocks of the README and the docs, and how each kind is checked.

* ``python`` blocks run, each in a fresh namespace in a scratch directory (with ``models/`` and
  ``benchmarks/`` of the tree linked into it, as a reader in the repository sees them). A block that trains
  keeps the budget a reader would use and marks the smaller one the test runs with:
  ``timesteps = 100_000  # test: 2_000`` runs as ``timesteps = 2_000``.
* shell blocks (``shell``, ``console``, ``bash``, ``sh`` or no language): every command line
  that calls ``robolab`` is parsed by the CLI's own parser; ``python benchmarks/X.py ARGS`` by
  the script's own parser (run up to its ``parse_args``, nothing more); ``make T`` must name a
  target of the Makefile; ``pip install`` of robolab must name extras pyproject.toml has;
  ``ray ...`` is parsed by Ray's own command-line parser.
  ``[--flag]`` marks an optional argument and is parsed as ``--flag``; placeholders such as
  ``RUN`` or ``runs/<env>__<time>`` are arguments like any other.
* ``yaml`` blocks load; one that is a sweep spec is checked as ``robolab sweep`` checks it.

Run as ``python -m tests.docs_blocks OUT.json`` it is the child process the tests hand their
Python blocks and benchmark command lines to (jobs as JSON on stdin, results written to
``OUT.json``), so that renderers and benchmark scripts never run inside the test process.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import runpy
import shlex
import sys
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
SHELL = ("", "shell", "console", "bash", "sh")
# Pages written by the docs build from the code (docs/_ext): not hand-written, not checked.
GENERATED = ("envs", "api", "commands.md", "_build")
_BUDGET = re.compile(r"^(\s*[A-Za-z_][\w.]*\s*=\s*).+?#\s*test:\s*(.+?)\s*$")
_PROMPT = re.compile(r"^(\$|>>>|\(\.venv\)\s*\$)\s+")
_ASSIGN = re.compile(r"^[A-Za-z_]\w*=\S*$")
_STOP = {"|", "||", "&&", ";", ">", ">>", "2>", "2>&1", "&"}


@dataclass(frozen=True)
class Block:
    """A fenced code block: where it is, its language and its text."""

    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    text: str

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def doc_files(root: Path = ROOT) -> list[Path]:
    """The README, CONTRIBUTING and every hand-written page of the docs."""
    files = [p for p in (root / "README.md", root / "CONTRIBUTING.md") if p.is_file()]
    docs = root / "docs"
    for path in sorted(docs.rglob("*.md")):
        parts = path.relative_to(docs).parts
        if parts[0] not in GENERATED:
            files.append(path)
    return files


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file (MyST directives such as ``{toctree}`` are
    not code)."""
    from markdown_it import MarkdownIt

    found = []
    for token in MarkdownIt("commonmark").parse(path.read_text(encoding="utf-8")):
        if token.type != "fence":
            continue
        lang = token.info.strip().split()[0] if token.info.strip() else ""
        if lang.startswith("{"):
            continue
        found.append(Block(path, token.map[0] + 1, lang.lower(), token.content))
    return found


def all_blocks(root: Path = ROOT) -> list[Block]:
    return [b for path in doc_files(root) for b in blocks(path)]


def shrink(code: str) -> str:
    """``name = big  # test: small`` -> ``name = small``: the budget the test runs with."""
    return "\n".join(_BUDGET.sub(r"\1\2", line) for line in code.splitlines())


def commands(block: Block) -> list[tuple[int, list[str]]]:
    """The command lines of a shell block: (line in the file, words), continuation lines
    joined, prompts, comments, leading ``VAR=value`` words and pipes cut off, ``[--x]`` as
    ``--x``."""
    out: list[tuple[int, list[str]]] = []
    pending, start = "", 0
    for i, raw in enumerate(block.text.splitlines()):
        line = _PROMPT.sub("", raw.strip()) if not pending else raw.strip()
        if not pending:
            start = block.line + 1 + i
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line, pending = pending + line, ""
        if not line or line.startswith("#"):
            continue
        try:
            words = shlex.split(line, comments=True)
        except ValueError as err:
            out.append((start, ["<unparsable>", f"{line}: {err}"]))
            continue
        for k, word in enumerate(words):
            if word in _STOP:
                words = words[:k]
                break
        while words and _ASSIGN.match(words[0]):
            words = words[1:]
        words = [w[1:-1] if w.startswith("[") and w.endswith("]") else w for w in words]
        if words:
            out.append((start, words))
    return out


def is_python(words: list[str]) -> bool:
    return bool(words) and re.fullmatch(r"(\S*/)?python(3(\.\d+)?)?", words[0]) is not None


def kind(words: list[str]) -> str | None:
    """What a command line is: ``robolab``, ``benchmark``, ``ray``, ``make``, ``pip``,
    ``module`` (``python -m robolab.X`` of a module with a ``build_parser``) or None (not
    checked)."""
    if not words:
        return None
    if words[0] == "ray":
        return "ray"
    if words[0] == "robolab" or words[0].endswith("/robolab"):
        return "robolab"
    if is_python(words) and words[1:3] == ["-m", "robolab.cli"]:
        return "robolab"
    if is_python(words) and len(words) > 1 and words[1].startswith("benchmarks/"):
        return "benchmark"
    if is_python(words) and len(words) > 2 and words[1] == "-m" and words[2].startswith("robolab."):
        return "module"
    if words[0] == "make":
        return "make"
    pip = words[0] == "pip" or words[0].endswith("/pip") or words[0] == "pip3"
    if pip or is_python(words) and words[1:3] == ["-m", "pip"]:
        return "pip"
    return None


def robolab_arguments(words: list[str]) -> list[str]:
    return words[3:] if is_python(words) else words[1:]


def check_robolab(argv: list[str]) -> str | None:
    """None if ``robolab ARGV`` parses as the CLI parses it, else argparse's message.

    The CLI takes ``key=value`` settings anywhere on the line (``robolab.cli.main``): words of
    that form left over by the parser belong to a subcommand that has settings.
    """
    from robolab.cli import build_parser

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            args, extra = build_parser().parse_known_args(argv)
    except SystemExit as stop:
        return None if stop.code == 0 else err.getvalue().strip().splitlines()[-1]
    settings = [a for a in extra if "=" in a and not a.startswith("-")]
    if settings and isinstance(getattr(args, "overrides", None), list):
        extra = [a for a in extra if a not in settings]
    return f"unrecognized arguments: {' '.join(extra)}" if extra else None


def check_module(words: list[str]) -> str | None:
    """None if ``python -m MODULE ARGS`` parses as the module's ``build_parser()`` parses it,
    else argparse's message (or why the line cannot be checked)."""
    import importlib

    try:
        module = importlib.import_module(words[2])
    except ImportError as err:
        return f"no module {words[2]}: {err}"
    if not hasattr(module, "build_parser"):
        return f"{words[2]} has no build_parser() to check the line with"
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            module.build_parser().parse_args(words[3:])
    except SystemExit as stop:
        return None if stop.code == 0 else err.getvalue().strip().splitlines()[-1]
    return None


def make_targets(root: Path = ROOT) -> set[str]:
    text = (root / "Makefile").read_text()
    return set(re.findall(r"^([A-Za-z][\w.-]*)\s*:(?!=)", text, flags=re.M))


def check_make(argv: list[str], root: Path = ROOT) -> str | None:
    targets = make_targets(root)
    wanted = [w for w in argv[1:] if not w.startswith("-") and "=" not in w]
    missing = [t for t in wanted if t not in targets]
    return f"no Makefile target {', '.join(missing)}" if missing else None


def extras(root: Path = ROOT) -> set[str]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    return set(project.get("optional-dependencies", {}))


def check_pip(argv: list[str], root: Path = ROOT) -> str | None:
    """robolab's extras named by ``pip install 'robolab[x]'`` or ``-e '.[x]'`` must exist."""
    known = extras(root)
    for word in argv:
        found = re.fullmatch(r"(?:robolab|\.|-e\s*\.)\[([\w,\s-]+)\]", word)
        if found:
            missing = [x.strip() for x in found.group(1).split(",") if x.strip() not in known]
            if missing:
                return f"robolab has no extra {', '.join(missing)} (pyproject.toml has {sorted(known)})"
    return None


# --- the child process -----------------------------------------------------------------------


class _Parsed(Exception):
    """Raised by the patched ``parse_args``: the script's parser accepted the line."""


def _run_python(code: str, name: str) -> str | None:
    """Run a block in a scratch directory that sees the tree's shipped files (``models/``,
    ``benchmarks/``) where a reader in the repository would, and writes nowhere else."""
    with tempfile.TemporaryDirectory() as scratch:
        for shipped in ("models", "benchmarks"):
            os.symlink(ROOT / shipped, Path(scratch) / shipped)
        cwd = os.getcwd()
        os.chdir(scratch)
        try:
            exec(compile(code, name, "exec"), {"__name__": "__docs__"})
        except BaseException:  # noqa: BLE001  (the block's failure is the result)
            return traceback.format_exc(limit=-3)
        finally:
            os.chdir(cwd)
    return None


def _run_benchmark(script: str, argv: list[str]) -> str | None:
    """Run ``script`` as ``python script ARGV`` up to its parser's ``parse_args``."""
    path = ROOT / script
    if not path.is_file():
        return f"{script} does not exist"
    original = argparse.ArgumentParser.parse_args

    def parse_args(self, args=None, namespace=None):
        original(self, args, namespace)
        raise _Parsed

    err = io.StringIO()
    saved = sys.argv, list(sys.path)
    sys.argv = [str(path), *argv]
    sys.path.insert(0, str(path.parent))
    argparse.ArgumentParser.parse_args = parse_args  # type: ignore[method-assign]
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            runpy.run_path(str(path), run_name="__main__")
    except _Parsed:
        return None
    except SystemExit as stop:
        if stop.code in (0, None):
            return None
        return err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else str(stop)
    except BaseException:  # noqa: BLE001
        return traceback.format_exc(limit=-3)
    finally:
        argparse.ArgumentParser.parse_args = original  # type: ignore[method-assign]
        sys.argv, sys.path[:] = saved
    return f"{script} ended without parsing its arguments"


def _run_ray(argv: list[str]) -> str | None:
    """Parse ``ray ARGV`` with Ray's own click commands, without running anything."""
    import click
    from ray.scripts.scripts import cli

    try:
        ctx = cli.make_context("ray", list(argv))
        protected = getattr(ctx, "_protected_args", None)
        if protected is None:
            protected = ctx.protected_args
        name, command, rest = cli.resolve_command(ctx, [*protected, *ctx.args])
        command.make_context(name, rest, parent=ctx)
    except click.exceptions.Exit:
        return None
    except click.ClickException as err:
        return err.format_message()
    return None


def run_jobs(jobs: list[dict[str, Any]]) -> dict[str, str | None]:
    """Each job's error (None: passed). Jobs: ``{"name", "python": code}``, ``{"name",
    "script", "argv"}`` (a benchmark) or ``{"name", "ray": argv}``."""
    import importlib

    sys.path.insert(0, str(ROOT))
    # The packages first: a benchmark's folder on sys.path must not shadow them.
    for package in ("robolab", "robolab.training", "robolab.estimation"):
        importlib.import_module(package)
    out: dict[str, str | None] = {}
    for job in jobs:
        if "python" in job:
            out[job["name"]] = _run_python(job["python"], job["name"])
        elif "ray" in job:
            out[job["name"]] = _run_ray(job["ray"])
        else:
            out[job["name"]] = _run_benchmark(job["script"], job["argv"])
    return out


if __name__ == "__main__":
    results = run_jobs(json.load(sys.stdin))
    Path(sys.argv[1]).write_text(json.dumps(results))
