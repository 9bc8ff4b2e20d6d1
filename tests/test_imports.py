"""The project's import graph: a DAG, with the arrows DESIGN.md allows.

Every ``import`` and ``from ... import`` of the project's modules counts, those inside
functions too (a lazy import is an arrow all the same: it only moves the cycle to run time).
Modules are named as installed: ``robolab.*`` for robolab/, ``robolab.training.*`` for
training/ and ``robolab.estimation.*`` for estimation/ (pyproject's package-dir).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    tomllib = pytest.importorskip("tomli")

REPO = Path(__file__).resolve().parents[1]


def _package_dirs() -> dict[str, Path]:
    """Installed package name -> its folder, from pyproject's [tool.setuptools.package-dir]."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    return {name: REPO / folder for name, folder in config["package-dir"].items()}


def project_modules() -> dict[str, Path]:
    """Every module of the project under its installed name."""
    modules: dict[str, Path] = {}
    for package, folder in _package_dirs().items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join([package, *parts])] = path
    return modules


def _resolve(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (anywhere in its code)."""
    modules = project_modules()

    def owner(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, node, path.name == "__init__.py")
                subs = [f"{base}.{a.name}" for a in node.names]
                targets = [t for t in subs if t in modules]
                if len(targets) < len(subs):
                    targets.append(base)
            else:
                continue
            for target in targets:
                found = owner(target)
                if found is not None and found != module:
                    graph[module].add(found)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _below(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_the_modules_are_named_as_installed() -> None:
    modules = project_modules()
    assert "robolab.training.runs" in modules and "robolab.estimation.filters" in modules
    assert not any(m.split(".")[0] in ("training", "estimation") for m in modules)


def test_the_import_graph_has_no_cycle() -> None:
    graph = import_graph()
    assert sum(len(v) for v in graph.values()) > 100  # the graph was read at all
    assert cycles(graph) == []


def test_cycles_are_found() -> None:
    # the check itself: a ring of three and a pair are reported, a chain is not
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"e"}, "e": {"d"}, "f": {"a"}}
    assert sorted(cycles(graph)) == [["a", "b", "c"], ["d", "e"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_arrows_point_the_way_design_says() -> None:
    """robolab (simulation) imports neither robolab.training nor robolab.estimation, except
    its command line (robolab.cli); training and estimation do not import each other."""
    graph = import_graph()
    wrong = []
    for module, targets in graph.items():
        for target in targets:
            sim = _below(module, "robolab") and not any(
                _below(module, p) for p in ("robolab.training", "robolab.estimation", "robolab.cli")
            )
            if sim and (_below(target, "robolab.training") or _below(target, "robolab.estimation")):
                wrong.append(f"{module} -> {target}")
            if _below(module, "robolab.training") and _below(target, "robolab.estimation"):
                wrong.append(f"{module} -> {target}")
            if _below(module, "robolab.estimation") and _below(target, "robolab.training"):
                wrong.append(f"{module} -> {target}")
    assert wrong == []


def test_learners_do_not_import_what_stands_above_them() -> None:
    """robolab.training's layers: the tabular and deep learners do not import each other,
    nor the modules that resolve, evaluate or compare runs built on them."""
    graph = import_graph()
    above = ("robolab.training.experiments", "robolab.training.policies")
    wrong = []
    for module, targets in graph.items():
        for layer, others in (
            ("robolab.training.tabular", ("robolab.training.deep", *above)),
            ("robolab.training.deep", ("robolab.training.tabular", *above)),
        ):
            if _below(module, layer):
                wrong += [f"{module} -> {t}" for t in targets if any(_below(t, o) for o in others)]
    assert wrong == []
