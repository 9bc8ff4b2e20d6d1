"""The API reference, generated at build time by walking the packages.

One page per package (``robolab``, ``robolab.envs``, and every package of the training and
estimation code, wherever they are importable from: ``robolab.training`` or a top-level
``training``), with an ``automodule`` of each of its public modules: every module whose name
has no part starting with ``_``. A module added to a package appears without an edit here.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
from pathlib import Path
from typing import Any

OUT = "api"  # the generated folder, under the docs' source directory
# Packages documented beside robolab when they are not (yet) robolab's subpackages.
SIBLINGS = ("training", "estimation")


def roots(tree: Path) -> list[str]:
    """The import names to walk: ``robolab``, and each sibling package as it imports from
    ``tree``: ``robolab.training`` (an install maps the top-level folder there) or, in a tree
    where it is not a subpackage, ``training``."""
    names = ["robolab"]
    for sibling in SIBLINGS:
        for name in (f"robolab.{sibling}", sibling):
            if _in_tree(name, tree):
                names.append(name)
                break
    return names


def _in_tree(name: str, tree: Path) -> bool:
    """Whether ``name`` imports from ``tree`` (not from another checkout an install maps)."""
    try:
        spec = importlib.util.find_spec(name)
    except ModuleNotFoundError:
        return False
    if spec is None or not spec.origin:
        return False
    return tree.resolve() in Path(spec.origin).resolve().parents


def _public(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def packages(tree: Path) -> dict[str, list[str]]:
    """Package -> its public modules (not subpackages), every public package under the roots."""
    out: dict[str, list[str]] = {}
    for root in roots(tree):
        package = importlib.import_module(root)
        out.setdefault(root, [])
        for info in pkgutil.walk_packages(package.__path__, root + "."):
            if not _public(info.name):
                continue
            if info.ispkg:
                out.setdefault(info.name, [])
            else:
                out.setdefault(info.name.rpartition(".")[0], []).append(info.name)
    for name in out:
        out[name].sort()
    return out


def summary(module: str) -> str:
    """The first paragraph of a module's docstring, on one line, in MyST's syntax."""
    from mddocstrings import rst_roles_to_myst

    doc = importlib.import_module(module).__doc__ or ""
    first = doc.strip().split("\n\n")[0]
    return rst_roles_to_myst(" ".join(first.split())).replace("|", "\\|")


def package_page(package: str, modules: list[str]) -> str:
    """The page of one package: its docstring, then each module's automodule."""
    lines = [
        f"# {package}",
        "",
        "```{eval-rst}",
        f".. automodule:: {package}",
        # The package's own members only: what it re-exports is documented in its module.
        "   :ignore-module-all:",
        "```",
        "",
    ]
    for module in modules:
        lines += [
            f"## {module}",
            "",
            "```{eval-rst}",
            f".. automodule:: {module}",
            "```",
            "",
        ]
    return "\n".join(lines)


def index(found: dict[str, list[str]]) -> str:
    """Every package and its modules, each with the first paragraph of its docstring."""
    lines = [
        "# API reference",
        "",
        "Every public module, one page per package, from the docstrings. Modules whose names "
        "start with `_` are internal and left out.",
        "",
    ]
    for package, modules in found.items():
        lines += [f"## {package}", "", summary(package) + f" [The page]({package}.md).", ""]
        if modules:
            lines += ["| module | what it holds |", "| --- | --- |"]
            lines += [f"| {{py:mod}}`{m}` | {summary(m)} |" for m in modules]
            lines.append("")
    lines += ["```{toctree}", ":hidden:", ""] + list(found) + ["```", ""]
    return "\n".join(lines)


def generate(srcdir: Path, tree: Path) -> None:
    """Write the API pages under ``srcdir/api``; remove those of packages that are gone."""
    from pagefiles import write_if_changed

    out = srcdir / OUT
    found = packages(tree)
    written = {out / "index.md"}
    write_if_changed(out / "index.md", index(found))
    for package, modules in found.items():
        path = out / f"{package}.md"
        write_if_changed(path, package_page(package, modules))
        written.add(path)
    for path in out.glob("*.md"):
        if path not in written:
            path.unlink()


def _on_config_inited(app: Any, config: Any) -> None:
    srcdir = Path(app.srcdir)
    generate(srcdir, srcdir.parent)


def setup(app: Any) -> dict[str, Any]:
    app.connect("config-inited", _on_config_inited)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
