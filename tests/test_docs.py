"""The docs cannot rot: every code block of the README and the docs is checked, and the pages
generated from the code (env pages, API reference, command reference) say what the code says.

The site itself is built by ``make docs`` (warnings as errors), which ``.ci/run`` runs; these
tests check the generators and the blocks without a build.
"""

from __future__ import annotations

import importlib
import inspect
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

import robolab
from tests import docs_blocks
from tests.docs_blocks import ROOT, Block

sys.path.insert(0, str(ROOT / "docs" / "_ext"))
import apipages  # noqa: E402
import clipage  # noqa: E402
import envdoc  # noqa: E402
import envpages  # noqa: E402
import mddocstrings  # noqa: E402

BLOCKS = docs_blocks.all_blocks()
PYTHON = [b for b in BLOCKS if b.lang in ("python", "py")]
SHELL = [b for b in BLOCKS if b.lang in docs_blocks.SHELL]
YAML = [b for b in BLOCKS if b.lang in ("yaml", "yml")]
COMMANDS = [(b, line, words) for b in SHELL for line, words in docs_blocks.commands(b)]
BENCHMARKS = [(b, line, w) for b, line, w in COMMANDS if docs_blocks.kind(w) == "benchmark"]
IN_PROCESS = [c for c in COMMANDS if docs_blocks.kind(c[2]) in ("robolab", "make", "pip", "module")]
RAY = [(b, line, w) for b, line, w in COMMANDS if docs_blocks.kind(w) == "ray"]
# Lines the checks must refuse: they prove the checks in the child process can fail.
BAD_BENCHMARK = ["python", "benchmarks/tabular.py", "--no-such-flag"]
BAD_RAY = ["ray", "start", "--hed"]


def _ids(items: list) -> list[str]:
    return [i.name if isinstance(i, Block) else f"{i[0].path.name}:{i[1]}" for i in items]


def _child(jobs: list[dict], tmp: Path) -> dict[str, str | None]:
    out = tmp / "results.json"
    subprocess.run(
        [sys.executable, "-m", "tests.docs_blocks", str(out)],
        input=json.dumps(jobs),
        text=True,
        cwd=ROOT,
        check=True,
        timeout=600,
    )
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def python_results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str | None]:
    """Every Python block, run once in one child process."""
    jobs = [{"name": b.name, "python": docs_blocks.shrink(b.text)} for b in PYTHON]
    jobs.append({"name": "failing", "python": "raise ValueError('a block that fails')"})
    return _child(jobs, tmp_path_factory.mktemp("python"))


@pytest.fixture(scope="module")
def child_results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str | None]:
    """Every benchmark command line, parsed by its script, and every ``ray`` line, parsed by
    Ray's parser, in one child process."""
    jobs: list[dict] = [
        {"name": f"{b.name}:{line}", "script": w[1], "argv": w[2:]} for b, line, w in BENCHMARKS
    ]
    jobs += [{"name": f"{b.name}:{line}", "ray": w[1:]} for b, line, w in RAY]
    jobs.append({"name": "bad", "script": BAD_BENCHMARK[1], "argv": BAD_BENCHMARK[2:]})
    jobs.append({"name": "bad-ray", "ray": BAD_RAY[1:]})
    return _child(jobs, tmp_path_factory.mktemp("child"))


# --- the code blocks ---------------------------------------------------------------------------


def test_the_docs_have_blocks_of_every_kind() -> None:
    files = {b.path.name for b in BLOCKS}
    assert "README.md" in files and len(files) >= 5
    assert PYTHON and SHELL and YAML and BENCHMARKS
    kinds = {docs_blocks.kind(w) for _, _, w in COMMANDS}
    assert {"robolab", "benchmark", "ray", "make", "pip"} <= kinds


@pytest.mark.parametrize("block", PYTHON, ids=_ids(PYTHON))
def test_python_block_runs(block: Block, python_results: dict[str, str | None]) -> None:
    error = python_results[block.name]
    assert error is None, f"{block.name}: the block fails:\n{error}"


def test_a_failing_python_block_is_reported(python_results: dict[str, str | None]) -> None:
    assert "a block that fails" in (python_results["failing"] or "")


@pytest.mark.parametrize("command", IN_PROCESS, ids=_ids(IN_PROCESS))
def test_command_line_parses(command: tuple[Block, int, list[str]]) -> None:
    block, line, words = command
    what = docs_blocks.kind(words)
    if what == "robolab":
        error = docs_blocks.check_robolab(docs_blocks.robolab_arguments(words))
    elif what == "make":
        error = docs_blocks.check_make(words)
    elif what == "module":
        error = docs_blocks.check_module(words)
    else:
        error = docs_blocks.check_pip(words)
    assert error is None, f"{block.path.name}:{line}: {' '.join(words)}: {error}"


@pytest.mark.parametrize("command", BENCHMARKS + RAY, ids=_ids(BENCHMARKS + RAY))
def test_benchmark_and_ray_line_parses(
    command: tuple[Block, int, list[str]], child_results: dict[str, str | None]
) -> None:
    block, line, words = command
    error = child_results[f"{block.name}:{line}"]
    assert error is None, f"{block.path.name}:{line}: {' '.join(words)}: {error}"


def test_the_checks_refuse_what_would_not_run(child_results: dict[str, str | None]) -> None:
    assert "unrecognized arguments: --no-such-flag" in (child_results["bad"] or "")
    assert "No such option '--hed'" in (child_results["bad-ray"] or "")
    assert "invalid choice" in docs_blocks.check_robolab(["trian", "--env", "x"])
    assert "unrecognized arguments" in docs_blocks.check_robolab(["plan", "--layuot", "a"])
    assert "--robots" in docs_blocks.check_robolab(["plan", "--robots", "two"])
    # key=value settings are a train's, not a plan's
    assert "alpha=0.5" in docs_blocks.check_robolab(["plan", "alpha=0.5"])
    assert docs_blocks.check_robolab(["train", "--env", "E", "alpha=0.5", "--seed", "1"]) is None
    assert docs_blocks.check_make(["make", "docs", "nonsense"]) == "no Makefile target nonsense"
    assert "no extra gpu" in docs_blocks.check_pip(["pip", "install", "robolab[gpu]"])
    distill = ["python", "-m", "robolab.training.deep.distill"]
    bad = docs_blocks.check_module([*distill, "--teacher", "x", "--roundz", "2"])
    assert "unrecognized arguments: --roundz" in bad
    assert docs_blocks.check_module([*distill, "--teacher", "pretrained:cleaner"]) is None
    assert "has no build_parser" in docs_blocks.check_module(["python", "-m", "robolab.geometry"])


def test_command_lines_are_read_as_a_shell_reads_them(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(
        "```console\n"
        "$ robolab train --env robolab/CartPole-v0 \\\n"
        "    --algo q-learning   # a comment\n"
        "MUJOCO_GL=egl robolab envs | head\n"
        "robolab evaluate RUN [--json]\n"
        "```\n"
    )
    (block,) = docs_blocks.blocks(page)
    assert docs_blocks.commands(block) == [
        (2, ["robolab", "train", "--env", "robolab/CartPole-v0", "--algo", "q-learning"]),
        (4, ["robolab", "envs"]),
        (5, ["robolab", "evaluate", "RUN", "--json"]),
    ]


def test_a_budget_marked_for_the_test_is_the_one_that_runs() -> None:
    code = "timesteps = 100_000  # test: 2_000\nprint(timesteps)"
    assert docs_blocks.shrink(code) == "timesteps = 2_000\nprint(timesteps)"


@pytest.mark.parametrize("block", YAML, ids=_ids(YAML))
def test_yaml_block_loads(block: Block) -> None:
    data = yaml.safe_load(block.text)
    from robolab.training.experiments import sweep

    if isinstance(data, dict) and set(data) <= set(sweep.SPEC_KEYS):
        spec = sweep.parse_spec(data, where=block.name)
        sweep.check_trials(spec, sweep.expand(spec))


# --- the env pages -----------------------------------------------------------------------------

ENTRIES = envpages.entries()


def test_every_id_has_a_page_and_no_alias_does() -> None:
    from robolab.team import TEAM_ENVS

    paged = {e.env_id for e in ENTRIES}
    old = envpages.aliases()
    assert paged == {i for i in robolab.ENV_IDS if i not in old} | {
        "robolab/" + n for n in TEAM_ENVS
    }
    assert not paged & set(old)
    assert envpages.unlisted() == []


@pytest.mark.parametrize("entry", ENTRIES, ids=[e.name for e in ENTRIES])
def test_env_page_says_what_a_live_env_says(entry: envpages.EnvEntry) -> None:
    page = envpages.page(entry, frame=None)
    assert page.problems == []
    if entry.kind == "team":
        env = robolab.make_team(entry.env_id)
        agent = env.possible_agents[0]
        spaces = [env.action_space(agent), env.observation_space(agent)]
        steps = env.max_steps
    else:
        env = gym.make(entry.env_id)
        spaces = [env.action_space, env.observation_space]
        steps = env.spec.max_episode_steps
    env.close()
    for space in spaces:
        parts = space.spaces.values() if isinstance(space, gym.spaces.Dict) else [space]
        for part in parts:
            assert f"`{part}`" in page.text
    assert f"| **Episode length** | {steps} steps |" in page.text
    # The Arguments table lists exactly the constructor's keyword arguments, in its order.
    names = re.findall(r"^\| `(\w+)` \|", page.text.split("## Arguments")[1], flags=re.M)
    from robolab.checks import accepted_arguments

    assert names == accepted_arguments(entry.cls)
    for p in envdoc.parameters(entry.cls):
        if p.name not in entry.kwargs and isinstance(p.default, (int, float, str)):
            assert f"| `{p.name}` |" in page.text and envdoc._value(p.default) in page.text


def test_a_page_refuses_a_docstring_that_disagrees_with_the_code() -> None:
    class Drifted(gym.Env):
        """
        ## Description
        An env.

        ## Arguments
        | Name | Type | Default | Meaning |
        |------|------|---------|---------|
        | `size` | int | 3 | how big |
        | `colour` | str | `"red"` | an argument the constructor lost |
        """

        def __init__(self, size: int = 3, speed: float = 1.0) -> None:
            self.action_space = gym.spaces.Discrete(2)
            self.observation_space = gym.spaces.Discrete(3)

    problems: list[str] = []
    table = envdoc.arguments_table("robolab/Drifted-v0", Drifted, {}, problems)
    assert "| `speed` | `float` | `1.0` |" in table
    assert any("'speed' has no row" in p for p in problems)
    assert any("names 'colour'" in p for p in problems)
    missing = [s for s in envdoc.SECTIONS if s not in envdoc.covered(["Description"])]
    assert "Action Space" in missing and "Version History" in missing
    assert envdoc.covered(["Starting State, Episode End"]) == {"Starting State", "Episode End"}


def test_a_deprecated_alias_gets_no_page() -> None:
    spec = gym.spec("robolab/Cleaner-v0")
    alias = "robolab/OldCleaner-v9"
    gym.register(alias, entry_point=spec.entry_point, kwargs=dict(spec.kwargs))
    try:
        assert envpages.aliases()[alias] == "robolab/Cleaner-v0"
        assert alias not in {e.env_id for e in envpages.entries()}
        assert envpages.unlisted() == []
        text = envpages.index([], envpages.aliases())
        assert f"`{alias}`: deprecated alias of [`robolab/Cleaner-v0`](Cleaner-v0.md)" in text
    finally:
        del gym.registry[alias]
    gym.register("robolab/Stray-v0", entry_point=spec.entry_point, kwargs={"layout": "empty-6x6"})
    try:
        assert envpages.unlisted() == ["robolab/Stray-v0"]
    finally:
        del gym.registry["robolab/Stray-v0"]


def test_a_frame_is_rendered_once_and_cached(tmp_path: Path) -> None:
    (entry,) = [e for e in ENTRIES if e.env_id == "robolab/GridRoom-v0"]
    first = envpages.frame_file(entry, (120, 90), tmp_path, ROOT)
    assert first.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    first.write_bytes(b"cached")  # a second call must not render again
    assert envpages.frame_file(entry, (120, 90), tmp_path, ROOT).read_bytes() == b"cached"


# --- the API and command references ------------------------------------------------------------


def test_the_api_reference_has_every_public_module_and_no_private_one() -> None:
    found = apipages.packages(ROOT)
    documented = {m for modules in found.values() for m in modules} | set(found)
    on_disk = set()
    for top in apipages.roots(ROOT):
        folder = Path(importlib.import_module(top).__file__).parent
        assert ROOT in folder.parents  # the tree's own code, not an installed copy
        for path in folder.rglob("*.py"):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            on_disk.add(".".join((top, *parts)))
    public = {m for m in on_disk if not any(p.startswith("_") for p in m.split("."))}
    assert documented == public
    assert "robolab.envs.cartpole" in found["robolab.envs"]


def test_the_command_reference_has_every_subcommand() -> None:
    from robolab.cli import build_parser

    text = clipage.page()
    names = clipage.subcommands(build_parser())
    assert {"train", "evaluate", "render", "estimate", "sweep", "compare", "report"} <= set(names)
    for name in names:
        assert f"## robolab {name}\n" in text


# --- the project speaks of itself only ---------------------------------------------------------

DIARY = re.compile(
    r"\bissues? #?\d+|(?:^|(?<=[\s(]))#[1-9]\d{0,3}\b(?![;\w])|\b(?:this|last|previous|earlier|later|a later) session\b"
    r"|\bload average\b|\b(?:the|an?|this|that) issue(?:'s|s)?\b|\bissue\s*:|\bre-measured\b",
    flags=re.I,
)


@pytest.mark.parametrize(
    "narrated",
    [
        "re-measured on issue 11's physics",
        "State estimators (issue: estimation)",
        "``target``: the issue's targets",
        "what this issue asks for",
        "see #12 for the plan",
        "as the previous session left it",
        "Re-measured at load average 5",
    ],
)
def test_the_narration_check_finds_the_work_told_as_a_story(narrated: str) -> None:
    assert DIARY.search(narrated), narrated


@pytest.mark.parametrize(
    "plain", ["the lines of commit bb5c02a", "its 1-min load", "``load_average``", "tile #0x1f"]
)
def test_the_narration_check_lets_plain_text_be(plain: str) -> None:
    assert DIARY.search(plain) is None, plain


def test_the_docs_and_the_code_do_not_narrate_the_work() -> None:
    """The hand-written pages, the env docstrings their pages are made of, every module of
    the packages, every benchmark script and every shipped settings file (docstrings and
    comments) say what the code does, not how it came to be."""
    pages = list(docs_blocks.doc_files())
    texts = {str(p.relative_to(ROOT)): p.read_text() for p in pages}
    for entry in ENTRIES:
        for klass in entry.cls.__mro__:
            if klass.__module__.startswith("robolab") and klass.__doc__:
                texts[klass.__qualname__] = inspect.getdoc(klass) or ""
    for top in apipages.roots(ROOT):
        for path in Path(importlib.import_module(top).__file__).parent.rglob("*.py"):
            texts[str(path.relative_to(ROOT))] = path.read_text()
    benchmarks = sorted((ROOT / "benchmarks").glob("*.py"))
    assert len(benchmarks) > 10
    for path in benchmarks:
        texts[str(path.relative_to(ROOT))] = path.read_text()
    settings = [
        *(ROOT / "training" / "configs").rglob("*.yaml"),
        *(ROOT / "models").rglob("*.yaml"),
    ]
    settings += sorted((ROOT / "benchmarks").rglob("*.yaml"))
    assert len(settings) > 5
    for path in settings:
        texts[str(path.relative_to(ROOT))] = path.read_text()
    found = {k: [m.group(0) for m in DIARY.finditer(v)] for k, v in texts.items()}
    assert {k: v for k, v in found.items() if v} == {}


# --- docstrings parse ------------------------------------------------------------------------


def _docstrings(module_name: str) -> list[tuple[str, str]]:
    """(qualified name, docstring) of a module and of the classes, functions, methods and
    properties it defines: what autodoc renders."""
    module = importlib.import_module(module_name)
    found = [(module_name, module.__doc__ or "")]
    for name, obj in vars(module).items():
        if getattr(obj, "__module__", None) != module_name or name.startswith("_"):
            continue
        if inspect.isclass(obj) or inspect.isfunction(obj):
            found.append((f"{module_name}.{name}", obj.__doc__ or ""))
        if inspect.isclass(obj):
            for member, value in vars(obj).items():
                if member.startswith("_") and member != "__init__":
                    continue
                target = value.fget if isinstance(value, property) else value
                if inspect.isfunction(target) or isinstance(value, property):
                    found.append((f"{module_name}.{name}.{member}", target.__doc__ or ""))
    return [(n, d) for n, d in found if d.strip()]


def _rst_problems(doc: str) -> list[str]:
    """What docutils says of a docstring as autodoc feeds it (napoleon's Google sections made
    reST; Sphinx's cross-reference roles read as literals)."""
    from docutils.core import publish_doctree
    from docutils.parsers.rst import Directive, directives, roles
    from docutils.utils import unescape
    from sphinx.ext.napoleon import Config
    from sphinx.ext.napoleon.docstring import GoogleDocstring

    def literal(name, rawtext, text, lineno, inliner, options=None, content=None):
        from docutils import nodes

        return [nodes.literal(rawtext, unescape(text))], []

    class SphinxDirective(Directive):
        """Sphinx's object directives that napoleon writes (``.. attribute::``): the content
        is parsed, the arguments taken as they come."""

        optional_arguments = 10
        final_argument_whitespace = True
        option_spec = {"type": directives.unchanged, "value": directives.unchanged}
        has_content = True

        def run(self):
            from docutils import nodes

            node = nodes.container()
            self.state.nested_parse(self.content, self.content_offset, node)
            return [node]

    for role in ("func", "class", "mod", "meth", "attr", "data", "exc", "obj", "ref", "any"):
        roles.register_local_role(role, literal)
        roles.register_local_role(f"py:{role}", literal)
    for name in ("attribute", "method", "seealso", "versionadded", "versionchanged"):
        directives.register_directive(name, SphinxDirective)
    lines = inspect.cleandoc(doc).splitlines()
    if mddocstrings.is_markdown(lines):
        return []  # rendered by MyST (the env pages and their docstrings' own test)
    text = str(GoogleDocstring(lines, Config(napoleon_use_rtype=False)))
    stream = io.StringIO()
    publish_doctree(
        text, settings_overrides={"warning_stream": stream, "report_level": 2, "halt_level": 5}
    )
    return [line for line in stream.getvalue().splitlines() if line.strip()]


def test_every_docstring_parses_as_the_docs_build_reads_it() -> None:
    problems = {}
    for package, modules in apipages.packages(ROOT).items():
        for module in [package, *modules]:
            for name, doc in _docstrings(module):
                found = _rst_problems(doc)
                if found:
                    problems[name] = found
    assert problems == {}


# --- the guides name what the code offers ------------------------------------------------------

GUIDES = ROOT / "docs" / "guides"


@pytest.mark.parametrize(
    ("guide", "names", "what"),
    [
        ("training.md", "robolab.training.config:TABULAR_ALGOS", "tabular learner"),
        ("training.md", "robolab.training.config:DEEP_ALGOS", "deep algorithm"),
        ("estimation.md", "robolab.estimation.filters:ESTIMATORS", "cart-pole estimator"),
        ("estimation.md", "robolab.estimation.localization:LOCALIZERS", "cleaner localiser"),
        ("videos.md", "robolab.controllers:BUILTIN_POLICIES", "built-in policy"),
    ],
)
def test_a_guide_names_everything_of_its_kind(guide: str, names: str, what: str) -> None:
    """A learner, estimator or policy added to the code must be added to its guide."""
    module, _, attribute = names.partition(":")
    text = (GUIDES / guide).read_text()
    missing = [
        n for n in getattr(importlib.import_module(module), attribute) if f"`{n}`" not in text
    ]
    assert missing == [], f"docs/guides/{guide} does not name the {what}s {missing}"


# --- figures -------------------------------------------------------------------------------------

_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)|^:::\{figure\}\s+(\S+)", flags=re.M)


def _images(path: Path) -> list[Path]:
    """The image files a page shows, resolved from the page's folder (an included fragment's
    images are relative to the fragment: ``:relative-images:``)."""
    found = []
    for match in _IMAGE.finditer(path.read_text()):
        target = match.group(1) or match.group(2)
        if not target.startswith(("http:", "https:")):
            found.append((path.parent / target).resolve())
    return found


def test_every_figure_exists_and_the_docs_show_every_figure_of_the_readme() -> None:
    pages = list(docs_blocks.doc_files())
    shown = {image for page in pages for image in _images(page)}
    missing = sorted(str(p) for p in shown if not p.is_file())
    assert missing == []
    readme = set(_images(ROOT / "README.md"))
    assert sorted(str(p.relative_to(ROOT)) for p in readme - shown) == []
