"""``robolab report``: one self-contained HTML page for a run, a sweep or an estimator comparison.

The page needs no network and no other file: its style is inline, its plots are PNG data
URIs, its data (the config, the evaluations, the comparison) are in the page as tables and as
one ``<script type="application/json" id="report-data">``. The episode video of the best
policy is embedded as a data URI when it is at most :data:`EMBED_VIDEO_BYTES`; a larger one
is referred to by name and sits next to the page.

What :func:`write_report` makes of a path:

* a run directory (``config.yaml``): the resolved config, the learning curve with its
  evaluations, the evaluation table, and the video of the run's best policy (recorded with
  :func:`robolab.render.record_episodes` into ``video.mp4`` when the run has no video);
* an estimator comparison (``comparison.json``, as ``robolab estimate`` writes it): its
  settings, its table and its plots;
* any other directory holding runs (a sweep): the ``robolab compare`` table and plots
  (:mod:`robolab.training.experiments.stats`), one row a run, and the video of the best run's policy; an
  estimator sweep (:mod:`robolab.training.experiments.estimate_sweep`): the comparison grouped by estimator and
  by each setting the sweep varies, with RMSE as the score, and its ``trials.csv``.

``robolab train ... --report`` calls :func:`write_report` on the new run; ``robolab sweep``
can call it on the sweep directory.
"""

from __future__ import annotations

import base64
import html
import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from robolab.fileio import atomic_write_text
from robolab.training import runs

__all__ = [
    "EMBED_VIDEO_BYTES",
    "REPORT",
    "VIDEO",
    "record_best_video",
    "video_facts",
    "write_report",
]

REPORT, VIDEO = "report.html", "video.mp4"
# Videos up to this size go into the page; larger ones sit next to it.
EMBED_VIDEO_BYTES = 8 << 20
# The recorded video: small frames, one episode (a page to look at, not a film).
VIDEO_SIZE = (480, 360)

_STYLE = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; color: #1b1b1b; background: #fff; }
h1 { font-size: 1.6em; margin-bottom: .2em; } h2 { font-size: 1.25em; margin-top: 1.8em;
     border-bottom: 1px solid #ddd; padding-bottom: .2em; }
.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; font-size: 13px; margin: .5em 0; }
th, td { border: 1px solid #ddd; padding: 3px 8px; text-align: right; }
th { background: #f3f5f7; } td:first-child, th:first-child { text-align: left; }
pre { background: #f6f8fa; padding: .8em; overflow-x: auto; font-size: 12.5px; }
img { max-width: 100%; height: auto; display: block; margin: .5em 0; }
video { max-width: 100%; background: #000; }
.scroll { max-height: 420px; overflow-y: auto; display: inline-block; }
"""


def _log_none(message: str) -> None:
    pass


def _png_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _img(data: bytes, alt: str) -> str:
    return f'<img src="{_png_uri(data)}" alt="{html.escape(alt)}">'


def _cell(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.0f}"
    return html.escape(str(value))


def _table(heads: list[str], rows: list[list[Any]], scroll: bool = False) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in heads)
    body = "".join("<tr>" + "".join(f"<td>{_cell(c)}</td>" for c in row) + "</tr>" for row in rows)
    table = f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    return f'<div class="scroll">{table}</div>' if scroll else table


def _page(title: str, subtitle: str, sections: list[str], data: dict[str, Any]) -> str:
    # "</" cannot end the JSON script early once every "<" is escaped.
    blob = json.dumps(data, default=str, allow_nan=False).replace("<", "\\u003c")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title>"
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<style>{_STYLE}</style></head><body>"
        f'<h1>{html.escape(title)}</h1><p class="sub">{html.escape(subtitle)}</p>'
        + "".join(sections)
        + f'<script type="application/json" id="report-data">{blob}</script>'
        "</body></html>\n"
    )


def _clean(value: Any) -> Any:
    """NaN as None, so the page's JSON is strict."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# -- video ---------------------------------------------------------------------------------------
def record_best_video(
    run: Path, out: Path, seed: int = 0, *, trust_pickles: bool = False
) -> dict[str, Any]:
    """One episode of ``run``'s best policy into ``out``, as ``robolab render RUN`` records
    it (:func:`robolab.training.tasks.record_video`): read code-free unless ``trust_pickles``;
    VIDEO_SIZE frames where the env takes a size."""
    from robolab.training.policies import resolve
    from robolab.training.tasks import record_video

    resolved = resolve(run, which="best", trust_pickles=trust_pickles)
    width, height = VIDEO_SIZE
    return record_video(resolved, out, seed=seed, width=width, height=height, progress=False)


def video_facts(video: Path) -> dict[str, Any]:
    """The video's file, size, frame count and length in seconds (read by ffmpeg)."""
    import imageio_ffmpeg

    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    return {"file": video.name, "bytes": video.stat().st_size, "frames": frames, "seconds": seconds}


def _video_section(video: Path, page: Path, caption: str) -> str:
    if video.stat().st_size <= EMBED_VIDEO_BYTES:
        src = "data:video/mp4;base64," + base64.b64encode(video.read_bytes()).decode("ascii")
    else:
        beside = page.parent / video.name
        if beside.resolve() != video.resolve():
            shutil.copyfile(video, beside)
        src = html.escape(video.name)
    return (
        f"<h2>Episode of the best policy</h2><p>{html.escape(caption)}</p>"
        f'<video id="episode" controls muted preload="auto" src="{src}"></video>'
    )


def _find_video(run: Path) -> Path | None:
    if (run / VIDEO).is_file():
        return run / VIDEO
    found = sorted(run.glob("*.mp4"))
    return found[0] if found else None


def _ensure_video(
    run: Path, make: bool, log: Callable[[str], None], trust_pickles: bool = False
) -> Path | None:
    video = _find_video(run)
    if video is None and make:
        log(f"report: recording an episode of {run}'s best policy into {run / VIDEO}")
        try:
            record_best_video(run, run / VIDEO, trust_pickles=trust_pickles)
        except RuntimeError as err:  # no GL backend here: the page without its video
            log(f"report: no video ({err})")
            return None
        video = run / VIDEO
    return video


# -- a run -----------------------------------------------------------------------------------------
def _curve_png(run: Path, config: dict[str, Any]) -> bytes | None:
    if not (run / runs.CURVE).is_file():
        if not (run / runs.METRICS).is_file() and not (run / runs.EVAL).is_file():
            return None
        x = "episode" if "episodes" in config else "timesteps"
        runs.plot_learning_curve(
            run, f"{config['algo']} on {config['env']} (seed {config.get('seed')})", x=x
        )
    return (run / runs.CURVE).read_bytes()


def _run_sections(
    run: Path, page: Path, video: bool, log: Callable[[str], None], trust_pickles: bool = False
):
    config = runs.load_config(run)
    evals = runs.read_csv(run / runs.EVAL)
    metrics = runs.read_csv(run / runs.METRICS)
    sections = []
    summary: list[list[Any]] = [
        ["env", config["env"]],
        ["algo", config["algo"]],
        ["seed", config.get("seed", "-")],
        ["episodes", len(metrics)],
        ["timesteps", int(metrics[-1]["timesteps"]) if metrics else 0],
    ]
    if evals:
        best = max(evals, key=lambda r: r["mean_return"])
        summary += [
            ["final evaluation return", evals[-1]["mean_return"]],
            ["best evaluation return", best["mean_return"]],
            ["best at timesteps", int(best["timesteps"])],
        ]
    sections.append("<h2>Summary</h2>" + _table(["", "value"], summary))
    curve = _curve_png(run, config)
    if curve is not None:
        sections.append("<h2>Learning curve</h2>" + _img(curve, "learning curve"))
    if evals:
        columns = [c for c in runs.EVAL_COLUMNS if any(c in r for r in evals)]
        rows = [[r.get(c, math.nan) for c in columns] for r in evals]
        sections.append(
            f"<h2>Evaluations ({len(evals)})</h2>" + _table(list(columns), rows, scroll=True)
        )
    path = _ensure_video(run, video, log, trust_pickles)
    facts = None
    if path is not None:
        facts = video_facts(path)
        sections.append(
            _video_section(path, page, f"{path.name}, {config['algo']} on {config['env']}")
        )
    sections.append(
        "<h2>Resolved config</h2><pre>"
        + html.escape(yaml.safe_dump(config, sort_keys=False))
        + "</pre>"
    )
    data = {
        "kind": "run",
        "run": str(run),
        "config": config,
        "evaluations": evals,
        "video": facts,
    }
    return sections, _clean(data), f"{config['algo']} on {config['env']}"


# -- an estimator comparison ----------------------------------------------------------------------
_ESTIMATE_PLOTS = (
    ("estimates.png", "Estimates"),
    ("rmse_vs_time.png", "RMSE against time"),
    ("anees_vs_time.png", "ANEES against time"),
)


def _estimate_sections(folder: Path, page: Path):
    data = runs.read_json(folder / "comparison.json", "run 'robolab estimate' again")
    names = data.get("state_names") or []
    units = data.get("state_units") or [""] * len(names)
    heads = ["estimator", *[f"RMSE {n} [{u}]" for n, u in zip(names, units, strict=False)]]
    heads += ["ANEES", "ANEES inside band", "us/step", "balanced"]
    rows = []
    for name, r in (data.get("estimators") or {}).items():
        rmse = r.get("rmse") or {}
        rows.append(
            [name, *[_num(rmse.get(n)) for n in names]]
            + [_num(r.get("anees")), r.get("anees_inside"), _num(r.get("us_per_step"))]
            + [_num(r.get("balanced_fraction"))]
        )
    settings = [
        [k, v] for k, v in data.items() if not isinstance(v, (dict, list)) and k != "seconds"
    ]
    sections = ["<h2>Estimators</h2>" + _table(heads, rows)]
    for file, title in _ESTIMATE_PLOTS:
        if (folder / file).is_file():
            sections.append(f"<h2>{title}</h2>" + _img((folder / file).read_bytes(), title))
    facts = None
    for video in sorted(folder.glob("*.mp4"))[:1]:
        facts = video_facts(video)
        sections.append(_video_section(video, page, video.name))
    if data.get("notes"):
        sections.append(
            "<h2>Notes</h2><ul>"
            + "".join(f"<li>{html.escape(str(n))}</li>" for n in data["notes"])
            + "</ul>"
        )
    sections.append("<h2>Settings</h2>" + _table(["setting", "value"], settings))
    data.pop("timeseries", None)  # the plots show it; the page stays small
    title = f"Estimators on {data.get('env', '?')}, {data.get('mode', '')}"
    return sections, _clean({"kind": "estimate", "comparison": data, "video": facts}), title


def _num(v: Any) -> Any:
    return math.nan if v is None else v


# -- a sweep ------------------------------------------------------------------------------------------
def _swept_estimate_axes(folder: Path) -> list[str]:
    """The settings of an estimator sweep (``sweep.yaml``) with more than one value: what its
    report groups by, beside the estimator."""
    try:
        saved = yaml.safe_load((folder / "sweep.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return []
    estimate = (saved.get("spec") or {}).get("estimate") if isinstance(saved, dict) else None
    if not isinstance(estimate, dict):
        return []
    return [k for k, v in estimate.items() if k != "env" and isinstance(v, list) and len(v) > 1]


def _estimate_trials_table(folder: Path) -> str:
    """An estimator sweep's ``trials.csv``: settings, status, RMSE and ANEES per estimator."""
    import csv

    with (folder / "trials.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return ""
    skip = {"index", "algo", "overrides", "error", "train_episodes", "train_timesteps"}
    skip |= {"evaluations", "final_return", "final_success_rate", "final_coverage"}
    skip |= {"best_return", "best_episode", "best_timesteps"}
    heads = [c for c in rows[0] if c not in skip]
    body = [[_num_text(r.get(c, "")) for c in heads] for r in rows]
    return f"<h2>Trials ({len(rows)})</h2>" + _table(heads, body, scroll=True)


def _num_text(text: str) -> Any:
    try:
        return float(text) if "." in text or "e" in text else text
    except ValueError:
        return text


def _sweep_sections(
    folder: Path,
    page: Path,
    video: bool,
    log: Callable[[str], None],
    reps: int | None = None,
    trust_pickles: bool = False,
):
    from robolab.training.experiments.stats import AGGREGATE_TITLES, AGGREGATES, compare

    extra = {} if reps is None else {"reps": reps}  # None: compare's own default
    result = compare([folder], by=_swept_estimate_axes(folder), **extra)
    sections = []
    heads = ["group", "runs", *[AGGREGATE_TITLES[a] for a in AGGREGATES]]
    reach = result.kind == "run" and result.target is not None
    if reach:
        heads += ["reached target", "timesteps to target (median [q25, q75])"]
    rows = []
    for name, g in result.groups.items():
        row: list[Any] = [name, g["runs"]]
        for agg in AGGREGATES:
            low, high = g[f"{agg}_ci"]
            row.append("-" if math.isnan(g[agg]) else f"{g[agg]:.4g} [{low:.4g}, {high:.4g}]")
        if reach:
            t = g["to_target"]
            ts = t["timesteps"]
            row.append(f"{t['reached']}/{g['runs']}")
            row.append(
                "-"
                if ts["median"] is None
                else f"{ts['median']:.0f} [{ts['q25']:.0f}, {ts['q75']:.0f}]"
            )
        rows.append(row)
    first = next(iter(result.groups.values()), {})
    what = (
        f"RMSE {first.get('component', '')}"
        if result.kind == "estimator"
        else f"final evaluation {result.score}"
    )
    target = "" if result.target is None else f"; target {result.target:g}"
    sections.append(
        f"<h2>Comparison</h2><p>{html.escape(what)}, 95 % stratified bootstrap intervals "
        f"(rliable, {result.reps} resamples; P(X &gt; Y) {result.poi_reps})"
        f"{html.escape(target)}.</p>" + _table(heads, rows)
    )
    if result.improvement:
        sign = "<" if result.lower_is_better else ">"
        rows = [
            [p["x"], p["y"], f"{p['probability']:.2f} [{p['low']:.2f}, {p['high']:.2f}]"]
            for p in result.improvement
        ]
        sections.append(
            f"<h2>Probability of improvement P(X {html.escape(sign)} Y)</h2>"
            + _table(["X", "Y", "P [95 % interval]"], rows)
        )
    titles = {
        "aggregates": "Aggregate metrics",
        "profiles": "Performance profiles",
        "curves": "Learning curves",
    }
    from robolab.training.experiments.compare_plots import figures, png

    for name, fig in figures(result).items():
        sections.append(f"<h2>{titles[name]}</h2>" + _img(png(fig), titles[name]))
    trials = [(name, t) for name, g in result.groups.items() for t in g["trials"]]
    rows = [[Path(t["path"]).name, name, t["score"]] for name, t in trials]
    if result.kind == "estimator" and (folder / "trials.csv").is_file():
        sections.append(_estimate_trials_table(folder))
    else:
        sections.append(
            f"<h2>Trials ({len(rows)})</h2>"
            + _table(["trial", "group", "score"], rows, scroll=True)
        )
    facts = None
    if result.kind == "run" and trials:
        best = max((t for _, t in trials), key=lambda t: t["score"])
        path = _ensure_video(Path(best["path"]), video, log, trust_pickles)
        facts = None if path is None else video_facts(path)
        if path is not None:
            sections.append(
                _video_section(path, page, f"the best trial: {Path(best['path']).name}")
            )
    n = len(result.groups)
    kind = "Estimator sweep" if result.kind == "estimator" else "Sweep"
    title = f"{kind} {folder.name}: {len(rows)} trials in {n} group{'s' if n != 1 else ''}"
    data = {"kind": "sweep", "compare": result.to_dict(), "video": facts}
    return sections, _clean(data), title


# -- the page -------------------------------------------------------------------------------------------
def write_report(
    path: str | Path,
    out: str | Path | None = None,
    *,
    video: bool = True,
    progress: Callable[[str], None] | None = None,
    reps: int | None = None,
    trust_pickles: bool = False,
) -> Path:
    """Write the report of ``path`` (a run, a sweep or an estimator comparison: see the
    module docstring; a shipped policy by name, ``pretrained:cleaner``) to ``out`` (default
    ``path/report.html``; a shipped policy's: ``<name>-report.html`` here), atomically;
    returns it.
    ``reps``: bootstrap resamples of a sweep's comparison (``robolab compare --reps``; None:
    compare's default). The video of a run's policy is recorded from its code-free files
    unless ``trust_pickles`` (:func:`robolab.training.policies.load_policy`)."""
    folder = runs.policy_path(path)
    if out is None and str(path).startswith(runs.PRETRAINED):  # not into the installed package
        out = Path(f"{folder.name}-report.html")
    if not folder.is_dir():
        raise FileNotFoundError(
            f"{folder} is not a directory; give a run directory, a sweep directory or a "
            "'robolab estimate' output directory"
        )
    page = Path(out) if out is not None else folder / REPORT
    if page.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"--out {page}: a report is an HTML file; give a name ending in .html")
    page.parent.mkdir(parents=True, exist_ok=True)
    log = progress or _log_none
    if (folder / runs.CONFIG).is_file():
        sections, data, title = _run_sections(folder, page, video, log, trust_pickles)
        subtitle = f"run {folder.name}"
    elif (folder / "comparison.json").is_file():
        sections, data, title = _estimate_sections(folder, page)
        subtitle = f"robolab estimate: {folder.name}"
    else:
        sections, data, title = _sweep_sections(folder, page, video, log, reps, trust_pickles)
        subtitle = str(folder)
    atomic_write_text(page, _page(title, subtitle, sections, data))
    return page
