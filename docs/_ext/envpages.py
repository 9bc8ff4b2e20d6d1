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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from envdoc import SECTIONS, argument_rows, arguments_table, covered, sections
from mddocstrings import rst_roles_to_myst
from pagefiles import write_if_changed

PREFIX = "robolab/"
OUT = "envs"  # the generated folder, under the docs' source directory
FRAME_STEPS = 40  # random actions (seed 0) before the page's frame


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
            table = argument_rows(text)
            generated = arguments_table(entry.env_id, cls, entry.kwargs, problems)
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
