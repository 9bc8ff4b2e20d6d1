"""Sphinx configuration: Furo, MyST Markdown, autodoc, and the pages generated from the code.

The env pages (``envs/``), the API reference (``api/``) and the command reference (``cli.md``)
are written at the start of every build from the installed code (``_ext/``), so they cannot
disagree with it. Nothing is downloaded: intersphinx is off.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# The tree being documented comes first, before any installed copy of it.
sys.path[:0] = [str(ROOT), str(DOCS / "_ext")]

import importlib.util  # noqa: E402
import warnings  # noqa: E402

import robolab  # noqa: E402

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = None


def _import_from_tree() -> None:
    """Import robolab's mapped packages (``robolab.training`` from ``training/``, ...) from this
    tree, as an install of it does (pyproject's package-dir), even when the environment has
    another checkout installed: the docs describe the code beside them."""
    if tomllib is None:
        return  # the install's own mapping stands
    dirs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    for name, folder in dirs.items():
        init = ROOT / folder / "__init__.py"
        if "." not in name or not init.is_file() or name in sys.modules:
            continue
        spec = importlib.util.spec_from_file_location(
            name, init, submodule_search_locations=[str(init.parent)]
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        parent, _, child = name.rpartition(".")
        setattr(sys.modules[parent], child, module)


_import_from_tree()

# Python warnings of the libraries (Gymnasium's note on older env versions) are not the
# docs' problems: they would bury the build's own.
warnings.filterwarnings("ignore", category=DeprecationWarning)

project = "robolab"
author = "robolab developers"
copyright = "robolab developers"
release = version = robolab.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "mddocstrings",
    "envpages",
    "apipages",
    "clipage",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "_results", "Thumbs.db", ".DS_Store"]

html_theme = "furo"
html_title = "robolab"
html_static_path = ["_static"]
html_css_files = ["robolab.css"]
html_show_sourcelink = False
html_copy_source = False

# colon_fence: ":::{figure}" blocks. No dollarmath: a "$" in prose stays a dollar sign.
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_preserve_defaults = True
# Document robolab's own docstrings: a method that only overrides (step, reset) keeps its
# base's documentation there (Gymnasium's), not repeated here.
autodoc_inherit_docstrings = False
# Types and defaults in the signatures: most docstrings are prose, not parameter lists.
autodoc_typehints = "signature"

# Env pages render a frame of each env: small, cached across builds in _build.
envpages_frame_size = (480, 360)
envpages_cache = DOCS / "_build" / "envframes"
