"""One page per env id, generated at build time from the registry, the env's docstring and a
live env, in the form of Gymnasium's env pages.

The ids are robolab's own: :data:`robolab.ENV_IDS` (Gymnasium ids) and
:data:`robolab.team.TEAM_ENVS` (PettingZoo teams). For each id the page has

* a summary: the spaces, the episode length and the control step of a live ``gymnasium.make``
  (or ``robolab.make_team``), the class, and how to make it;
* a frame rendered with ``render_mode="rgb_array"`` (cached in ``_build`` by a hash of the
  code and models, so a rebuild renders nothing new);
* the sections of the env class's docstring (``## Description``, ``## Action Space``, ...,
  ``## Version History``), with the Arguments table rebuilt from the constructor: every
  keyword argument with its type and default from :func:`inspect.signature` and its meaning
  from the docstring's table.

What would make a page disagree with the code is a build warning (an error under ``-W``): a
section missing from a docstring, an argument the constructor takes that its table does not
explain, a row of the table naming an argument the constructor does not take.

A deprecated id (an old name kept for a release) gets no page of its own, only a line on the
index: it is an id of ``robolab.DEPRECATED_IDS`` (old id -> new id), or an id registered under
``robolab/`` that ``ENV_IDS`` does not list and whose registration is that of a listed id.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mddocstrings import rst_roles_to_myst

PREFIX = "robolab/"
OUT = "envs"  # the generated folder, under the docs' source directory
FRAME_STEPS = 12  # random actions (seed 0) before the page's frame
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


@dataclass(frozen=True)
class EnvEntry:
    """One documented id: a Gymnasium id (``kind="gym"``) or a team id (``kind="team"``)."""

    env_id: str
    kind: str
    entry_point: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.env_id[len(PREFIX) :] if self.env_id.startswith(PREFIX) else self.env_id

    @property
    def docname(self) -> str:
        return f"{OUT}/{self.name}"

    @property
    def cls(self) -> type:
        module, _, name = self.entry_point.partition(":")
        return getattr(importlib.import_module(module), name)


@dataclass
class Page:
    """A generated page and what is wrong with its sources (each one a build warning)."""

    entry: EnvEntry
    text: str
    problems: list[str]
    facts: dict[str, Any]


# --- the registry ---------------------------------------------------------------------------


def _gym_spec(env_id: str) -> Any:
    import gymnasium as gym

    import robolab  # noqa: F401  (registers the ids)

    return gym.spec(env_id)


def _entry_point(spec: Any) -> str:
    entry = spec.entry_point
    if isinstance(entry, str):
        return entry
    return f"{entry.__module__}:{entry.__qualname__}"


def aliases() -> dict[str, str]:
    """Deprecated id -> the id it stands for."""
    import gymnasium as gym

    import robolab

    found = {str(k): str(v) for k, v in dict(getattr(robolab, "DEPRECATED_IDS", {}) or {}).items()}
    listed = [i for i in robolab.ENV_IDS if i not in found]
    signature = {}
    for env_id in listed:
        spec = gym.spec(env_id)
        signature[(_entry_point(spec), repr(sorted(spec.kwargs.items())))] = env_id
    for env_id, spec in gym.registry.items():
        if not env_id.startswith(PREFIX) or env_id in robolab.ENV_IDS or env_id in found:
            continue
        same = signature.get((_entry_point(spec), repr(sorted(spec.kwargs.items()))))
        if same is not None:
            found[env_id] = same
    return found


def entries() -> list[EnvEntry]:
    """Every id that gets a page, in the registry's order: Gymnasium ids, then teams."""
    import robolab
    from robolab.team import TEAM_ENVS

    old = aliases()
    out = []
    for env_id in robolab.ENV_IDS:
        if env_id in old:
            continue
        spec = _gym_spec(env_id)
        out.append(EnvEntry(env_id, "gym", _entry_point(spec), dict(spec.kwargs)))
    for name, entry in TEAM_ENVS.items():
        out.append(EnvEntry(PREFIX + name, "team", entry))
    return out


def unlisted() -> list[str]:
    """Ids registered under ``robolab/`` that are neither listed nor a deprecated alias."""
    import gymnasium as gym

    import robolab

    old = aliases()
    return [
        i
        for i in gym.registry
        if i.startswith(PREFIX) and i not in robolab.ENV_IDS and i not in old
    ]


# --- the docstring ----------------------------------------------------------------------------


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


def _argument_table(text: str) -> tuple[int, int, dict[str, dict[str, str]]] | None:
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
                table = _argument_table(body)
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


# --- the live env ------------------------------------------------------------------------------


def make(entry: EnvEntry, **kwargs: Any) -> Any:
    """The env as a user makes it."""
    if entry.kind == "team":
        import robolab

        return robolab.make_team(entry.env_id, **kwargs)
    import gymnasium as gym

    return gym.make(entry.env_id, **kwargs)


def facts(entry: EnvEntry) -> dict[str, Any]:
    """What a live env says about itself: spaces, episode length, control step."""
    env = make(entry)
    try:
        if entry.kind == "team":
            agent = env.possible_agents[0]
            return {
                "action_space": env.action_space(agent),
                "observation_space": env.observation_space(agent),
                "max_episode_steps": env.max_steps,
                "dt": getattr(env, "dt", None),
                "robots": len(env.possible_agents),
                "agents": list(env.possible_agents),
            }
        return {
            "action_space": env.action_space,
            "observation_space": env.observation_space,
            "max_episode_steps": env.spec.max_episode_steps,
            "dt": getattr(env.unwrapped, "dt", None),
        }
    finally:
        env.close()


def space_text(space: Any) -> str:
    """A space as Markdown: its repr, and a Dict's entries as a list."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        items = "".join(f"\n  * `{k}`: `{v}`" for k, v in space.spaces.items())
        return f"`Dict` of{items}"
    return f"`{space}`"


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


def arguments_table(entry: EnvEntry, problems: list[str], cls: type | None = None) -> str:
    """The constructor's arguments: name, type and default from the code, meaning from the
    docstring. An argument without a row, or a row without an argument, is a problem.
    ``cls`` is the env's class (default: the entry point's)."""
    cls = entry.cls if cls is None else cls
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
                f"{entry.env_id}: the constructor's argument {p.name!r} has no row in the "
                f"Arguments table of {cls.__qualname__}'s docstring"
            )
            meaning = ""
        else:
            meaning = row.get("meaning") or list(row.values())[-1]
        default = _value(p.default)
        if p.name in entry.kwargs:
            default = f"{_value(entry.kwargs[p.name])} (this id; the class: {default})"
        out.append(
            f"| `{p.name}` | {_annotation(p)} | {_cell(default)} | "
            f"{_cell(rst_roles_to_myst(meaning))} |"
        )
    own = next((b for t, b in sections(cls) if "arguments" in t.lower()), "")
    own_rows = (_argument_table(rst_roles_to_myst(own)) or (0, 0, {}))[2]
    for name in own_rows:  # rows a base documents for its own arguments are not this env's
        if name not in taken:
            problems.append(
                f"{entry.env_id}: the Arguments table of {cls.__qualname__}'s docstring names "
                f"{name!r}, which the constructor does not take"
            )
    return "\n".join(out)


# --- the page ----------------------------------------------------------------------------------


def _summary(entry: EnvEntry, live: dict[str, Any]) -> str:
    cls = entry.cls
    rows = [
        ("Action space", space_text(live["action_space"]).replace("\n  ", " ")),
        ("Observation space", space_text(live["observation_space"]).replace("\n  ", " ")),
    ]
    if entry.kind == "team":
        rows.insert(0, ("Robots", f"{live['robots']} by default (`robots=`); spaces per robot"))
        make_line = f'`robolab.make_team("{entry.env_id}")`'
    else:
        make_line = f'`gymnasium.make("{entry.env_id}")`'
    rows.append(("Episode length", f"{live['max_episode_steps']} steps"))
    if live["dt"] is not None:
        rows.append(("Control step", f"{live['dt']:g} s"))
    rows.append(("Make", make_line))
    rows.append(("Class", f"{{class}}`{cls.__module__}.{cls.__qualname__}`"))
    if entry.kwargs:
        args = ", ".join(f"`{k}={v!r}`" for k, v in entry.kwargs.items())
        rows.append(("Registered with", args))
    table = ["| | |", "| --- | --- |"]
    table += [f"| **{k}** | {v.replace('|', chr(92) + '|').replace('* ', '')} |" for k, v in rows]
    return "\n".join(table)


def _usage(entry: EnvEntry) -> str:
    if entry.kind == "team":
        return "\n".join(
            [
                "```python",
                "import robolab",
                "",
                f'env = robolab.make_team("{entry.env_id}", render_mode="rgb_array")',
                "observations, infos = env.reset(seed=0)",
                "actions = {agent: env.action_space(agent).sample() for agent in env.agents}",
                "observations, rewards, terminations, truncations, infos = env.step(actions)",
                "```",
            ]
        )
    return "\n".join(
        [
            "```python",
            "import gymnasium as gym",
            "import robolab  # registers the ids",
            "",
            f'env = gym.make("{entry.env_id}", render_mode="rgb_array")',
            "observation, info = env.reset(seed=0)",
            "observation, reward, terminated, truncated, info = env.step(env.action_space.sample())",
            "```",
        ]
    )


def _live_note(title: str, entry: EnvEntry, live: dict[str, Any]) -> str:
    """What the live env says, put at the head of the section it belongs to."""
    lower = title.lower()
    who = "each robot" if entry.kind == "team" else "this id"
    notes = []
    if "action space" in lower:
        notes.append(f"For {who}: {space_text(live['action_space'])}")
    if "observation space" in lower:
        notes.append(f"For {who}: {space_text(live['observation_space'])}")
    if "episode end" in lower:
        notes.append(
            f"This id truncates after {live['max_episode_steps']} steps"
            + (" (`max_steps`)." if entry.kind == "team" else " (`max_episode_steps`).")
        )
    return "\n\n".join(notes)


def page(entry: EnvEntry, frame: str | None) -> Page:
    """The page of ``entry``; ``frame`` is the image's path relative to the page."""
    problems: list[str] = []
    cls = entry.cls
    live = facts(entry)
    parts = sections(cls)
    missing = [s for s in SECTIONS if s not in covered([t for t, _ in parts])]
    if missing:
        problems.append(
            f"{entry.env_id}: {cls.__qualname__}'s docstring has no section "
            + ", ".join(f"'## {s}'" for s in missing)
        )
    lines = [f"# {entry.name}", "", _summary(entry, live), ""]
    if frame is not None:
        lines += [
            f":::{{figure}} {frame}",
            ":alt: a frame of " + entry.env_id,
            ":width: 480px",
            "",
            f"`{entry.env_id}` after `reset(seed=0)` and {FRAME_STEPS} random actions, "
            "rendered when these pages were built.",
            ":::",
            "",
        ]
    lines += [_usage(entry), ""]
    for title, body in parts:
        text = rst_roles_to_myst(body)
        if "arguments" in title.lower():
            table = _argument_table(text)
            generated = arguments_table(entry, problems)
            if table is None:
                text = generated + ("\n\n" + text if text else "")
            else:
                start, end, _ = table
                rows = text.splitlines()
                text = "\n".join(rows[:start] + generated.splitlines() + rows[end:])
        note = _live_note(title, entry, live)
        lines += [f"## {title or 'Description'}", ""]
        if note:
            lines += [note, ""]
        lines += [text, ""]
    return Page(entry, "\n".join(lines).rstrip() + "\n", problems, live)


def index(pages: list[Page], old: dict[str, str]) -> str:
    """The envs' index: one table row per id, the deprecated ids, and the toctree."""
    from gymnasium import spaces

    lines = [
        "# Environments",
        "",
        "Every id robolab registers, one page each, generated from the env's docstring and a "
        "live env when these pages were built. `robolab envs` prints the same list. "
        "`import robolab` registers the Gymnasium ids; the team envs are PettingZoo "
        "`ParallelEnv`s made by `robolab.make_team`.",
        "",
    ]
    for kind, heading in (("gym", "Gymnasium envs"), ("team", "Teams (PettingZoo)")):
        chosen = [p for p in pages if p.entry.kind == kind]
        if not chosen:
            continue
        per = " (per robot)" if kind == "team" else ""
        lines += [
            f"## {heading}",
            "",
            f"| id | action{per} | observation{per} | steps | control step |",
            "| --- | --- | --- | --- | --- |",
        ]
        for p in chosen:
            dt = "-" if p.facts["dt"] is None else f"{p.facts['dt']:g} s"
            obs = p.facts["observation_space"]
            obs_text = (
                "`Dict(" + ", ".join(obs.spaces) + ")`"
                if isinstance(obs, spaces.Dict)
                else f"`{obs}`"
            )
            lines.append(
                f"| [`{p.entry.env_id}`]({p.entry.name}.md) | `{p.facts['action_space']}` | "
                f"{obs_text} | {p.facts['max_episode_steps']} | {dt} |"
            )
        lines.append("")
    if old:
        lines += ["## Deprecated ids", "", "Old names, kept for one release:", ""]
        lines += [
            f"* `{a}`: deprecated alias of [`{b}`]({b[len(PREFIX) :]}.md)" for a, b in old.items()
        ]
        lines.append("")
    lines += ["```{toctree}", ":hidden:", ""] + [p.entry.name for p in pages] + ["```", ""]
    return "\n".join(lines)


# --- frames ------------------------------------------------------------------------------------


def code_hash(root: Path) -> str:
    """A hash of what a frame depends on: robolab's code and the models."""
    digest = hashlib.sha256()
    for path in sorted([*(root / "robolab").rglob("*.py"), *(root / "models").glob("*.xml")]):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def render_frame(entry: EnvEntry, size: tuple[int, int]) -> bytes:
    """A PNG frame of ``entry`` after ``reset(seed=0)`` and :data:`FRAME_STEPS` seeded random
    actions, at most ``size`` (width, height) pixels."""
    import io

    import numpy as np
    from PIL import Image

    from robolab.checks import accepted_arguments

    taken = set(accepted_arguments(entry.cls) or [])
    kwargs: dict[str, Any] = {"render_mode": "rgb_array"}
    if {"width", "height"} <= taken:
        kwargs.update(width=size[0], height=size[1])
    env = make(entry, **kwargs)
    try:
        if entry.kind == "team":
            env.reset(seed=0)
            for agent in env.possible_agents:
                env.action_space(agent).seed(0)
            for _ in range(FRAME_STEPS):
                if not env.agents:
                    break
                env.step({a: env.action_space(a).sample() for a in env.agents})
        else:
            env.reset(seed=0)
            env.action_space.seed(0)
            for _ in range(FRAME_STEPS):
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    break
        frame = np.asarray(env.render())
    finally:
        env.close()
    image = Image.fromarray(frame)
    image.thumbnail(size)
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=True)
    return out.getvalue()


def frame_file(entry: EnvEntry, size: tuple[int, int], cache: Path, root: Path) -> Path:
    """The cached frame of ``entry``, rendered when the code or models changed."""
    key = hashlib.sha256(
        repr((entry.env_id, sorted(entry.kwargs.items()), size, FRAME_STEPS)).encode()
    ).hexdigest()[:12]
    path = cache / f"{entry.name}-{key}-{code_hash(root)}.png"
    if not path.is_file():
        cache.mkdir(parents=True, exist_ok=True)
        for stale in cache.glob(f"{entry.name}-*.png"):
            stale.unlink()
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(render_frame(entry, size))
        tmp.replace(path)
    return path


# --- Sphinx ------------------------------------------------------------------------------------


def write_if_changed(path: Path, data: str | bytes) -> None:
    """Write ``path`` only when its content changes, so Sphinx rereads only what changed."""
    raw = data.encode() if isinstance(data, str) else data
    if path.is_file() and path.read_bytes() == raw:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(raw)
    tmp.replace(path)


def generate(srcdir: Path, root: Path, size: tuple[int, int], cache: Path) -> list[str]:
    """Write the env pages and frames under ``srcdir/envs``; the problems found."""
    out = srcdir / OUT
    written: set[Path] = set()
    pages, problems = [], []
    for entry in entries():
        frame = frame_file(entry, size, cache, root)
        target = out / "frames" / f"{entry.name}.png"
        write_if_changed(target, frame.read_bytes())
        p = page(entry, f"frames/{entry.name}.png")
        write_if_changed(out / f"{entry.name}.md", p.text)
        written |= {target, out / f"{entry.name}.md"}
        pages.append(p)
        problems += p.problems
    problems += [
        f"{i} is registered but neither in robolab.ENV_IDS nor a deprecated alias of an id there"
        for i in unlisted()
    ]
    write_if_changed(out / "index.md", index(pages, aliases()))
    written.add(out / "index.md")
    for path in [*out.glob("*.md"), *(out / "frames").glob("*")]:
        if path not in written:
            path.unlink()  # an id that is gone
    return problems


def _on_config_inited(app: Any, config: Any) -> None:
    from sphinx.util import logging

    logger = logging.getLogger(__name__)
    srcdir = Path(app.srcdir)
    root = srcdir.parent
    cache = Path(config.envpages_cache or srcdir / "_build" / "envframes")
    for problem in generate(srcdir, root, tuple(config.envpages_frame_size), cache):
        logger.warning(problem, type="envpages")


def setup(app: Any) -> dict[str, Any]:
    app.add_config_value("envpages_frame_size", (480, 360), "env")
    app.add_config_value("envpages_cache", None, "env")
    app.connect("config-inited", _on_config_inited)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


__all__ = [
    "EnvEntry",
    "Page",
    "aliases",
    "entries",
    "facts",
    "generate",
    "page",
    "sections",
]
