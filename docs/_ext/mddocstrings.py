"""Docstrings written in Markdown, rendered through MyST inside autodoc's reST.

Most of robolab's docstrings are reST (``code``, :func:`roles`, ``::`` literal blocks). The env
classes' docstrings are the env's spec in Gymnasium's form: Markdown sections (``## Action
Space``) and Markdown tables, which reST would read as line blocks. A docstring with a Markdown
heading or table is handed to MyST instead: each heading becomes a rubric (a section cannot sit
inside an object's description) and each section's text is parsed by a ``markdown`` directive.
reST roles in that text (:class:`x`) are rewritten to MyST's form ({class}`x`) first.
"""

from __future__ import annotations

import re
from typing import Any

from docutils import nodes, utils
from docutils.parsers.rst import Directive

# :role:`target` or :domain:role:`target` (reST), as written in the project's docstrings.
_RST_ROLE = re.compile(r"(?<![\w`]):((?:\w+:)?\w+):`([^`]+)`")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_TABLE_RULE = re.compile(r"^\s*\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")


def rst_roles_to_myst(text: str) -> str:
    """``:func:`x``` -> ``{func}`x```: the same cross-reference in MyST's syntax."""
    return _RST_ROLE.sub(lambda m: "{" + m.group(1) + "}`" + m.group(2) + "`", text)


def is_markdown(lines: list[str]) -> bool:
    """Whether a docstring is Markdown: it has a ``#`` heading or a table's rule row."""
    in_literal = False
    for line in lines:
        if line.rstrip().endswith("::"):
            in_literal = True  # a reST literal block: a '#' in it is a comment, not a heading
            continue
        if in_literal and line and not line[0].isspace():
            in_literal = False
        if in_literal:
            continue
        if _HEADING.match(line) or _TABLE_RULE.match(line) and "|" in line:
            return True
    return False


def markdown_to_rst(lines: list[str]) -> list[str]:
    """A Markdown docstring as reST: headings as rubrics, each section in a ``markdown``
    directive."""
    out: list[str] = []
    body: list[str] = []

    def flush() -> None:
        while body and not body[-1].strip():
            body.pop()
        if any(line.strip() for line in body):
            out.extend([".. markdown::", ""])
            out.extend(("   " + line) if line.strip() else "" for line in body)
            out.append("")
        body.clear()

    for line in lines:
        heading = _HEADING.match(line)
        if heading:
            flush()
            out.extend([f".. rubric:: {heading.group(2)}", ""])
        else:
            body.append(line)
    flush()
    return out


class MarkdownDirective(Directive):
    """``.. markdown::`` with MyST Markdown as its content, parsed into the current document."""

    has_content = True

    def run(self) -> list[nodes.Node]:
        from myst_parser.parsers.sphinx_ import MystParser

        text = rst_roles_to_myst("\n".join(self.content))
        source, line = self.state_machine.get_source_and_line(self.lineno)
        document = utils.new_document(source or "<docstring>", self.state.document.settings)
        document.reporter = self.state.document.reporter
        MystParser().parse(text, document)
        return list(document.children)


def _process_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]):
    if is_markdown(lines):
        lines[:] = markdown_to_rst(lines)


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("markdown", MarkdownDirective)
    app.connect("autodoc-process-docstring", _process_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
