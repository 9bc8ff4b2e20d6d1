"""The README's Layout section names every folder of the tree, and nothing that is gone.

The README is the front page: it lists folders, each package once. Every module is on the
docs' API reference, which is generated from the packages themselves."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP = ("models", "robolab", "training", "estimation", "benchmarks", "docs", "tests")


def _layout_block() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Layout") :]
    return section[section.index("```") + 3 : section.index("```", section.index("```") + 3)]


def _listed() -> set[str]:
    """Folders the block names: a line at the margin is a top folder, an indented one a
    folder inside the last top folder."""
    listed, top = set(), ""
    for line in _layout_block().splitlines():
        if not line.strip():
            continue
        name = line.split()[0].rstrip("/")
        if not line.startswith(" "):
            top = name
            listed.add(name)
        else:
            listed.add(f"{top}/{name}")
    return listed


def _packages() -> set[str]:
    """Every folder of robolab/, training/ and estimation/ that is a package."""
    return {
        str(p.parent.relative_to(ROOT))
        for pkg in ("robolab", "training", "estimation")
        for p in (ROOT / pkg).rglob("__init__.py")
    }


def test_every_package_and_top_folder_is_in_the_readme_layout() -> None:
    listed = _listed()
    assert sorted(_packages() - listed) == [], "packages missing from the README's Layout"
    assert sorted(set(TOP) - listed) == [], "top folders missing from the README's Layout"
    assert sorted(m for m in listed if not (ROOT / m).is_dir()) == [], "listed but gone"


def test_the_layout_check_reads_folders() -> None:
    assert {"robolab/envs", "training/tabular", "training/deep"} <= _listed()
    assert "robolab/cli" in _packages() and "training/experiments" in _packages()
