"""The figures of ``robolab compare`` and the process that draws them.

Three figures, drawn from a :class:`robolab.training.experiments.stats.Comparison` with matplotlib's Figure API
(no pyplot, so nothing global):

* ``aggregates``: rliable's ``plot_interval_estimates`` layout, a bar per group for each
  aggregate's 95 % interval with a tick at the point estimate;
* ``profiles``: rliable's ``plot_performance_profiles`` layout, the fraction of runs above
  each threshold with its band;
* ``curves``: rliable's ``plot_sample_efficiency_curve`` layout, the IQM of the evaluations
  against timesteps with its band.

The numbers are all computed in :mod:`robolab.training.experiments.stats`, by rliable; this module only draws.
It draws the layouts of rliable's ``plot_utils`` itself rather than calling them, because
importing ``plot_utils`` imports seaborn, pyplot, scipy.stats and pandas (4.1 s in a new
process here, beside a sweep), for lines and bands.

:class:`Drawer` is why this is a module of its own. Importing matplotlib and turning a figure
into a PNG took 0.7 to 1.3 s and 0.23 to 0.67 s a figure here; rliable's import and the
statistics 3.5 to 4.0 s. One after the other, that made ``robolab compare`` 6.0 to 8.3 s. A Drawer is
a second process, started before rliable is imported: it imports matplotlib and warms its
font and mathtext caches while this one computes, and draws each figure as soon as its
numbers are ready (:func:`robolab.training.experiments.stats.compare`'s ``ready``), so the figures are mostly
done when the statistics are.
"""

from __future__ import annotations

import io
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robolab.fileio import atomic_write_bytes
from robolab.training.experiments.stats import AGGREGATE_TITLES as TITLES
from robolab.training.experiments.stats import CONFIDENCE, _nan, check_plots
from robolab.training.experiments.stats import PLOTS as FIGURES

__all__ = ["FIGURES", "Drawer", "figure", "png"]

DPI = 110


def png(fig: Any) -> bytes:
    """A figure as PNG bytes."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _colors(names: Sequence[str]) -> dict[str, Any]:
    from matplotlib import colormaps

    palette = colormaps["tab10"]
    return {name: palette(i % 10) for i, name in enumerate(names)}


def _decorate(ax: Any, xlabel: str, ylabel: str, yticks: Sequence[float] | None = None) -> None:
    """rliable's ``_annotate_and_decorate_axis``: labels, a light grid, no top or right
    spine, the others thick and set outward, hairline ticks."""
    ax.set_xlabel(xlabel, fontsize="medium")
    ax.set_ylabel(ylabel, fontsize="medium")
    if yticks is not None:
        ax.set_yticks(yticks)
    ax.grid(True, alpha=0.2)
    for side in ("right", "top"):
        ax.spines[side].set_visible(False)
    for side in ("left", "bottom"):
        ax.spines[side].set_linewidth(2)
        ax.spines[side].set_position(("outward", 10))
    ax.tick_params(length=0.1, width=0.1, labelsize="small")


def _what(c: Any) -> str:
    what = "RMSE" if c.kind == "estimator" else c.score
    if c.normalization is not None:  # the scale the numbers are on
        what = f"{c.normalization['method']} normalised {what}"
    return what


def aggregates(c: Any):
    """rliable's ``plot_interval_estimates`` layout."""
    from matplotlib.figure import Figure

    shown = [a for a in TITLES if not all(_nan(g[a]) for g in c.groups.values())]
    names = list(c.groups)
    colors = _colors(list(c.scores))
    fig = Figure(figsize=(3.2 * len(shown), 0.9 + 0.45 * len(names)), dpi=DPI)
    axes = fig.subplots(1, len(shown), squeeze=False)[0]
    for ax, agg in zip(axes, shown, strict=True):
        for i, name in enumerate(names):
            g = c.groups[name]
            low, high = g[f"{agg}_ci"]
            if _nan(g[agg]):
                continue
            ax.barh(i, high - low, height=0.6, left=low, color=colors[name], alpha=0.75)
            ax.vlines(g[agg], i - 0.28, i + 0.22, color="k", alpha=0.6)
        ax.set_yticks(range(len(names)))
        ax.set_yticklabels(names if ax is axes[0] else [""] * len(names))
        ax.set_title(TITLES[agg])
        ax.invert_yaxis()  # the first group on top, as in the table
        ax.grid(True, axis="x", alpha=0.25)
        for side in ("top", "right", "left"):
            ax.spines[side].set_visible(False)
    fig.supxlabel(f"{_what(c)} ({100 * CONFIDENCE:.0f} % bootstrap intervals)", fontsize=9)
    fig.set_layout_engine("constrained")
    return fig


def profiles(c: Any):
    """rliable's ``plot_performance_profiles`` layout, of ``c.profiles``."""
    from matplotlib.figure import Figure

    taus = np.asarray(c.profiles["taus"])
    colors = _colors(list(c.scores))  # the groups, in order, before their aggregates
    fig = Figure(figsize=(6.5, 4), dpi=DPI)
    ax = fig.add_subplot()
    for name, p in c.profiles["groups"].items():
        ax.plot(taus, p["fraction"], color=colors[name], linewidth=2.0, label=name)
        ax.fill_between(taus, p["low"], p["high"], color=colors[name], alpha=0.15)
    relation = "$\\leq$" if c.lower_is_better else ">"
    what = _what(c)
    _decorate(
        ax,
        f"{what} ($\\tau$)",
        f"fraction of runs with {what} {relation} $\\tau$",
        yticks=[0.0, 0.25, 0.5, 0.75, 1.0],
    )
    ax.legend(loc="best", fontsize=8)
    fig.set_layout_engine("constrained")
    return fig


def curves(c: Any):
    """rliable's ``plot_sample_efficiency_curve`` layout, of ``c.curves``."""
    from matplotlib.figure import Figure

    colors = _colors(list(c.scores))  # the groups, in order, before their aggregates
    fig = Figure(figsize=(6.5, 4), dpi=DPI)
    ax = fig.add_subplot()
    for name, curve in c.curves.items():
        if curve is None:
            continue
        x = np.asarray(curve["timesteps"])
        ax.plot(x, curve["iqm"], color=colors[name], marker=".", linewidth=1.5, label=name)
        ax.fill_between(x, curve["low"], curve["high"], color=colors[name], alpha=0.2)
    if c.target is not None:
        ax.axhline(c.target, color="0.4", ls="--", lw=0.8, label="target")
    _decorate(ax, "timesteps", f"IQM of evaluation {_what(c)}")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"learning curves: IQM across seeds, {100 * CONFIDENCE:.0f} % band", fontsize=9)
    fig.set_layout_engine("constrained")
    return fig


_MAKERS = {"aggregates": aggregates, "profiles": profiles, "curves": curves}


def figure(name: str, comparison: Any):
    """The figure ``name`` (of :data:`FIGURES`) of a comparison."""
    return _MAKERS[name](comparison)


def figures(comparison: Any, plots: Sequence[str] = FIGURES) -> dict[str, Any]:
    """The figures named in ``plots`` (of :data:`FIGURES`) that ``comparison`` has."""
    check_plots(plots)
    return {p: figure(p, comparison) for p in FIGURES if p in plots and has(p, comparison)}


def write(
    comparison: Any, outdir: str | Path, plots: Sequence[str] = FIGURES, drawer: Any = None
) -> dict[str, Path]:
    """A comparison's ``compare.json``, ``compare.csv`` and the plots named in ``plots`` into
    ``outdir``, each atomically. With a :class:`Drawer` (that :func:`compare` was handing
    figures to), the plots are the ones it drew; without, they are drawn here."""
    paths = comparison.write(outdir)
    if drawer is not None:
        return paths | drawer.finish()
    for name, fig in figures(comparison, plots).items():
        paths[name] = Path(outdir) / f"compare_{name}.png"
        atomic_write_bytes(paths[name], png(fig))
    return paths


def has(name: str, comparison: Any) -> bool:
    """Whether ``comparison`` has the numbers figure ``name`` draws."""
    if name == "curves":
        return any(c is not None for c in comparison.curves.values())
    if name == "profiles":
        return bool(comparison.profiles)
    return bool(comparison.groups)


def _warm_up() -> None:
    """Load what the first figure would otherwise pay for: the font list and glyph caches,
    mathtext's parser, the constrained layout and the PNG writer."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1.5), dpi=DPI)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], marker=".", label="a")
    ax.fill_between([0, 1], [0, 0.5], [0.5, 1], alpha=0.2)
    ax.barh(0, 1, left=0.1, alpha=0.7)
    ax.set_xlabel("$\\tau$ $\\leq$ >")
    ax.set_title("x", fontsize=9)
    ax.legend(fontsize=8)
    fig.supxlabel("x", fontsize=9)
    fig.set_layout_engine("constrained")
    png(fig)


def _serve(conn: Any, out: str) -> None:
    """The drawing process: ``(name, comparison)`` messages in, ``("ok", name, path)`` or
    ``("error", name, text)`` out; ``None`` ends it, and so does the parent's end, however it
    ends (a forked child holds the parent's end of the pipe too, so it would never read EOF:
    it waits on the parent's sentinel as well)."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    parent = mp.parent_process()
    watched = [conn] if parent is None else [conn, parent.sentinel]
    try:
        _warm_up()
        while True:
            if conn not in wait(watched):
                break  # the parent has gone (kill -9): nothing more will come
            message = conn.recv()
            if message is None:
                break
            name, comparison = message
            try:
                path = Path(out) / f"compare_{name}.png"
                path.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_bytes(path, png(figure(name, comparison)))
                conn.send(("ok", name, str(path)))
            except Exception:  # noqa: BLE001  (sent back, raised there)
                conn.send(("error", name, traceback.format_exc()))
    except (KeyboardInterrupt, EOFError, BrokenPipeError):
        pass  # the parent stopped (Ctrl-C reaches both); atomic writes leave no half file
    finally:
        conn.close()


class Drawer:
    """Draws figures in a second process while this one goes on (see the module docstring).

    ``submit(name, comparison)`` hands it a figure as soon as its numbers exist;
    ``finish()`` waits for every figure and returns ``{name: path}`` of the PNGs written
    (``compare_<name>.png`` in ``out``), raising the drawing's own error if one failed.
    Use it as a context manager: leaving it early (an error, Ctrl-C) stops the process.
    """

    def __init__(
        self, out: str | Path, plots: Sequence[str] = FIGURES, start_method: str | None = None
    ):
        import multiprocessing as mp

        self.out = Path(out)  # made when the first figure is written
        self.plots = tuple(plots)
        self._sent: list[str] = []
        # forked on Linux (starts warm, in milliseconds), as the sweep's pool is; spawned
        # elsewhere (a new interpreter: its imports are its own, still beside the statistics)
        if start_method is None:
            start_method = "fork" if sys.platform.startswith("linux") else "spawn"
        ctx = mp.get_context(start_method)
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=_serve, args=(child, str(self.out)), name="robolab-compare-plots", daemon=True
        )
        self._process.start()
        child.close()

    def submit(self, name: str, comparison: Any) -> None:
        """Draw figure ``name`` of ``comparison`` (ignored unless asked for, or once sent)."""
        if name in self.plots and name not in self._sent and has(name, comparison):
            self._conn.send((name, comparison))
            self._sent.append(name)

    def finish(self) -> dict[str, Path]:
        """Wait for the figures submitted; their paths, in :data:`FIGURES` order."""
        self._conn.send(None)
        done: dict[str, Path] = {}
        errors = []
        for _ in self._sent:
            try:
                status, name, detail = self._conn.recv()
            except EOFError:
                raise RuntimeError(
                    f"the process drawing compare's plots ended early (exit code "
                    f"{self._process.exitcode}); rerun with --plots none to skip them"
                ) from None
            if status == "ok":
                done[name] = Path(detail)
            else:
                errors.append(f"drawing the {name} plot failed:\n{detail}")
        self._process.join()
        if errors:
            raise RuntimeError("\n".join(errors))
        return {name: done[name] for name in FIGURES if name in done}

    def close(self) -> None:
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=10)
            if self._process.is_alive():  # SIGTERM ignored or lost: it must not outlive us
                self._process.kill()
        self._process.join()
        self._conn.close()

    def __enter__(self) -> Drawer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
