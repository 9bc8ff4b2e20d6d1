"""The command reference: the ``--help`` of ``robolab`` and of each subcommand, generated at
build time from the CLI's own parser (``robolab.cli.build_parser``)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

OUT = "commands.md"  # the generated page, under the docs' source directory
WIDTH = 92  # columns argparse wraps the help to


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands' parsers, in the order they were added."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _help(parser: argparse.ArgumentParser) -> str:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)
    try:
        return parser.format_help().rstrip()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def page() -> str:
    from robolab.cli import build_parser

    parser = build_parser()
    lines = [
        "# Command reference",
        "",
        "The `robolab` command and each subcommand's `--help`, as the installed CLI prints it. "
        "Commands that report figures take `--json` and then print exactly one JSON object on "
        "stdout; progress goes to stderr. Bad input ends with one line "
        "`robolab CMD: error: ...` and exit status 2.",
        "",
        "```text",
        _help(parser),
        "```",
        "",
    ]
    for name, sub in subcommands(parser).items():
        lines += [f"## robolab {name}", "", "```text", _help(sub), "```", ""]
    return "\n".join(lines)


def _on_config_inited(app: Any, config: Any) -> None:
    from pagefiles import write_if_changed

    write_if_changed(Path(app.srcdir) / OUT, page())


def setup(app: Any) -> dict[str, Any]:
    app.connect("config-inited", _on_config_inited)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
