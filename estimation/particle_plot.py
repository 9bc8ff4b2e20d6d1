"""Pictures of a particle filter's belief: the room, the particles, the truth and the estimate.

:func:`snapshot_figure` draws a row of instants of one run: the room's walls and no-entry
boxes (:func:`robolab.estimation.rangefinder.layout_boxes`), each particle a dot (darker for more
weight: yellow the least, dark blue the most), the true pose and the estimate (the posterior mean) as arrows. A belief with two
modes shows as two clouds, and the mean between them. matplotlib's ``Figure`` API (no
pyplot state), so it draws headless.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robolab.estimation.rangefinder import layout_boxes
from robolab.layouts import Layout, get_layout

__all__ = ["Snapshot", "snapshot_figure"]


@dataclass(frozen=True)
class Snapshot:
    """One instant: ``seconds``, the ``particles`` (N, 3) and ``weights`` (N,), the true
    pose and the estimate (3,)."""

    seconds: float
    particles: np.ndarray
    weights: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray


def _arrow(ax, pose: np.ndarray, color: str, label: str) -> None:
    """The pose as a ring (the particles under it stay visible) and a heading arrow."""
    length = 0.4
    ax.annotate(
        "",
        xy=(pose[0] + length * math.cos(pose[2]), pose[1] + length * math.sin(pose[2])),
        xytext=(pose[0], pose[1]),
        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.4},
        zorder=4,
    )
    ax.plot(pose[0], pose[1], "o", mfc="none", mec=color, mew=1.4, ms=9, label=label, zorder=4)


def snapshot_figure(
    layout: str | Layout,
    snapshots: Sequence[Snapshot],
    *,
    tile_size: float = 0.5,
    title: str = "",
    columns: int = 3,
):
    """A figure of ``snapshots`` on ``layout``, ``columns`` to a row."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    layout = get_layout(layout)
    boxes = layout_boxes(layout, tile_size)
    width, height = layout.width * tile_size, layout.height * tile_size
    rows = max(1, math.ceil(len(snapshots) / columns))
    aspect = height / width
    fig = Figure(figsize=(4.2 * columns, 4.2 * aspect * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= len(snapshots):
            ax.axis("off")
            continue
        snap = snapshots[k]
        for x0, x1, y0, y1, h in boxes:
            ax.add_patch(
                Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.35" if h > 0.2 else "0.65", lw=0)
            )
        w = np.asarray(snap.weights, dtype=float)
        shade = w / w.max() if w.max() > 0 else w
        order = np.argsort(w)  # the heaviest on top
        p = np.asarray(snap.particles)[order]
        # the lightest particles still show (the colour scale starts well inside its map);
        # a few particles are drawn larger than many
        size = float(np.clip(6000.0 / max(len(p), 1), 1.5, 9.0))
        ax.scatter(
            p[:, 0], p[:, 1], s=size, c=shade[order], cmap="viridis_r", vmin=-0.3, vmax=1, lw=0
        )
        _arrow(ax, np.asarray(snap.truth), "C3", "truth")
        _arrow(ax, np.asarray(snap.estimate), "C0", "estimate (mean)")
        ax.set_xlim(-0.3, width + 0.3)
        ax.set_ylim(-0.3, height + 0.3)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {snap.seconds:.2f} s, {len(p)} particles", fontsize="medium")
        # the posterior's share within half a metre of the truth
        near = np.hypot(p[:, 0] - snap.truth[0], p[:, 1] - snap.truth[1]) < 0.5
        ax.text(
            0.02,
            0.02,
            f"weight near the truth: {float(w[order][near].sum()):.2f}",
            transform=ax.transAxes,
            fontsize="small",
            color="white",
            zorder=5,
        )
        if k == 0:
            ax.legend(fontsize="small", loc="upper right")
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig
