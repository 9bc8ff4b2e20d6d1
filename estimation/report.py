"""Results of a comparison of estimators: the terminal table, CSV, JSON and plots.

:class:`ComparisonResult` holds a comparison's settings, one
:class:`~robolab.estimation.metrics.EstimatorResult` per estimator and its notes. It has
``to_dict()`` (JSON-serialisable), ``table()`` (fixed-width text) and ``write(outdir)``:
``comparison.json``, ``comparison.csv``, ``timeseries.csv``, ``estimates.png``,
``rmse_vs_time.png``, ``anees_vs_time.png`` (and, when the estimators had to find the robot,
``localised_vs_time.png``: the share of runs localised for good against time), each written
atomically
(:func:`robolab.fileio.atomic_write_bytes`). Plots use matplotlib's ``Figure`` API (no
pyplot state), so they work headless and in threads.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robolab.estimation.metrics import CONFIDENCE, EstimatorResult, jsonable
from robolab.estimation.models import STATE_NAMES
from robolab.fileio import atomic_write_bytes, check_output

__all__ = ["PLOTTED_ESTIMATORS", "STATE_UNITS", "ComparisonResult"]

STATE_UNITS = ("m", "rad", "m/s", "rad/s")
# The localisation scores written to comparison.csv.
_LOCALISATION_KEYS = (
    "runs",
    "from_seconds",
    "localised",
    "localised_fraction",
    "median_seconds",
    "max_seconds",
    "target_seconds",
    "within_target",
    "within_target_fraction",
)
# Line styles by estimator, so that estimators with the same curve (kf, ekf, ukf) all show.
_STYLES = ("-", "--", "-.", ":")
# The estimators drawn in estimates.png unless chosen.
PLOTTED_ESTIMATORS = 3


@dataclass
class ComparisonResult:
    """The comparison: its settings, one :class:`EstimatorResult` per estimator, notes."""

    env_id: str
    mode: str
    runs: int
    steps: int
    noise_scale: float
    seed: int
    sigma_force: float
    reset_noise: float
    dropout: float
    burn_in: int
    dt: float
    measured: tuple[str, ...]
    angle_threshold: float
    position_threshold: float
    estimators: dict[str, EstimatorResult]
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0
    state_names: tuple[str, ...] = STATE_NAMES
    state_units: tuple[str, ...] = STATE_UNITS
    # For other problems than the cart-pole (the cleaner): what drives the robot, and the
    # table's second line in place of the cart-pole's readings / force / burn-in line.
    controller_label: str | None = None
    setting_line: str | None = None
    # The cleaner's case (policy, start, kidnap time), or None for the cart-pole.
    case: dict[str, Any] | None = None

    @property
    def localising(self) -> bool:
        """Whether the estimators had to find the robot (their results hold localisation)."""
        return any(r.localisation is not None for r in self.estimators.values())

    @property
    def controller(self) -> str:
        if self.controller_label is not None:
            return self.controller_label
        return "LQR on the true state" if self.mode == "open-loop" else "LQR on the estimate"

    def to_dict(self, *, timeseries: bool = False) -> dict[str, Any]:
        """Settings, notes and every estimator's scores, JSON-serialisable (NaN as None);
        ``timeseries=True`` adds per-step ``rmse`` (T + 1 lists of n) and ``anees``."""
        out: dict[str, Any] = {
            "env": self.env_id,
            "mode": self.mode,
            "controller": self.controller,
            "runs": self.runs,
            "steps": self.steps,
            "noise_scale": self.noise_scale,
            "seed": self.seed,
            "sigma_force": self.sigma_force,
            "reset_noise": self.reset_noise,
            "dropout": self.dropout,
            "burn_in": self.burn_in,
            "dt": self.dt,
            "measured": list(self.measured),
            "state_names": list(self.state_names),
            "state_units": list(self.state_units),
            "balance_limits": {
                "angle": self.angle_threshold,
                "position": self.position_threshold,
            },
            "confidence": CONFIDENCE,
            "seconds": self.seconds,
            "notes": list(self.notes),
            "case": self.case,
            "estimators": {
                name: r.to_dict(self.state_names) for name, r in self.estimators.items()
            },
        }
        if timeseries:
            out["timeseries"] = jsonable(
                {
                    name: {"rmse": r.rmse_t.tolist(), "anees": r.anees_t.tolist()}
                    | (
                        {"localised": r.localisation["curve"].tolist()}
                        if r.localisation is not None
                        else {}
                    )
                    for name, r in self.estimators.items()
                }
            )
        return jsonable(out)

    # -- the terminal table ------------------------------------------------------------
    def table(self) -> str:
        """A fixed-width text table, one row per estimator, then the LMMSE check and notes."""
        closed = self.mode == "closed-loop"
        lines = [
            f"{self.env_id}, {self.mode} ({self.controller}), {self.runs} runs x "
            f"{self.steps} steps, noise scale {self.noise_scale:g}, seed {self.seed}",
            f"readings: {', '.join(self.measured)}; force disturbance sigma "
            f"{self.sigma_force:g} N; burn-in {self.burn_in} steps "
            f"({self.burn_in * self.dt:g} s); bands: two-sided {100 * CONFIDENCE:.0f} % chi-square"
            if self.setting_line is None
            else self.setting_line,
            "",
        ]
        rmse_heads = [f"{s} [{u}]" for s, u in zip(self.state_names, self.state_units, strict=True)]
        heads = ["estimator", "runs", *[f"RMSE {h}" for h in rmse_heads]]
        heads += ["ANEES", "band", "in", "ANIS", "band", "in", "us/step", "skipped"]
        if closed:
            heads.append("balanced")
        rows = []
        for name, r in self.estimators.items():
            row = [name, f"{r.runs_scored}/{r.runs}" if r.runs_scored != r.runs else str(r.runs)]
            row += [_num(v) for v in r.rmse]
            row += [_fixed(r.anees), _band(r.anees_band), _yes(r.anees_inside)]
            if r.anis is None:
                row += ["-", "-", "-"]
            else:
                row += [_fixed(r.anis), _band(r.anis_band), _yes(r.anis_inside)]
            row += [f"{r.us_per_step:.1f}", str(r.skipped)]
            if closed:
                row.append(f"{r.balanced_fraction:.2f}")
            rows.append(row)
        widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(heads)]
        lines.append(
            "  ".join(
                h.ljust(w) if i == 0 else h.rjust(w)
                for i, (h, w) in enumerate(zip(heads, widths, strict=True))
            )
        )
        lines.append("  ".join("-" * w for w in widths))
        for row in rows:
            lines.append(
                "  ".join(
                    c.ljust(w) if i == 0 else c.rjust(w)
                    for i, (c, w) in enumerate(zip(row, widths, strict=True))
                )
            )
        for name, r in self.estimators.items():
            if r.lmmse is None:
                continue
            lm = r.lmmse
            lines.append("")
            lines.append(
                f"{name} (k = {lm['k']}), MSE over t >= {lm['k'] - 1}: theoretical vs empirical"
            )
            for i, s in enumerate(self.state_names):
                lines.append(
                    f"  {s:<10} {_num(lm['theoretical_mse'][i])}  {_num(lm['empirical_mse'][i])}"
                    f"  ratio {_fixed(lm['ratio'][i], 3)} +- {_fixed(lm['ratio_se'][i], 3)}"
                )
        if self.localising:
            lines.append("")
            lines.extend(self._localisation_lines())
        if self.notes:
            lines.append("")
            lines.extend(f"note: {n}" for n in self.notes)
        return "\n".join(lines)

    def _localisation_lines(self) -> list[str]:
        """The localisation block of the table: per estimator, the runs localised for good
        (within the target), the median and longest time to it."""
        first = next(r.localisation for r in self.estimators.values() if r.localisation)
        since = "the start" if not first["from_seconds"] else f"{first['from_seconds']:g} s"
        target = first["target_seconds"]
        lines = [
            f"localised (error < {100 * first['position_tol']:g} cm and "
            f"{first['heading_tol_deg']:g} deg to the end), time from {since}:"
        ]
        for name, r in self.estimators.items():
            loc = r.localisation
            if loc is None:
                continue
            text = f"  {name:<6} {loc['localised']}/{loc['runs']} ({100 * loc['localised_fraction']:.0f} %)"
            if target is not None:
                text += (
                    f", within {target:g} s {loc['within_target']}/{loc['runs']} "
                    f"({100 * loc['within_target_fraction']:.0f} %)"
                )
            if loc["median_seconds"] is not None:
                text += (
                    f"; median {loc['median_seconds']:.2f} s, longest {loc['max_seconds']:.2f} s"
                )
            lines.append(text)
        return lines

    # -- files -------------------------------------------------------------------------
    def comparison_rows(self) -> list[dict[str, Any]]:
        """``comparison.csv``'s rows: estimator, metric, component ("" for scalars), value."""
        rows: list[dict[str, Any]] = []

        def add(est: str, metric: str, value: Any, component: str = "") -> None:
            v = jsonable(value)
            rows.append(
                {
                    "estimator": est,
                    "metric": metric,
                    "component": component,
                    "value": "" if v is None else v,
                }
            )

        for name, r in self.estimators.items():
            add(name, "runs", r.runs)
            add(name, "runs_scored", r.runs_scored)
            for i, s in enumerate(self.state_names):
                add(name, "rmse", float(r.rmse[i]), s)
            for i, s in enumerate(self.state_names):
                add(name, "predicted_rmse", float(r.predicted_rmse[i]), s)
            add(name, "anees", r.anees)
            add(name, "anees_band_low", r.anees_band[0])
            add(name, "anees_band_high", r.anees_band[1])
            add(name, "anees_inside", int(r.anees_inside))
            add(name, "anees_steps_inside", r.anees_steps_inside)
            add(name, "anis", r.anis)
            add(name, "anis_dof", r.anis_dof)
            add(name, "anis_band_low", None if r.anis_band is None else r.anis_band[0])
            add(name, "anis_band_high", None if r.anis_band is None else r.anis_band[1])
            add(name, "anis_inside", None if r.anis_inside is None else int(r.anis_inside))
            add(name, "us_per_step", r.us_per_step)
            add(name, "skipped", r.skipped)
            add(name, "skipped_updates", r.skipped_updates)
            add(name, "diverged_runs", r.diverged_runs)
            if r.balanced_fraction is not None:
                add(name, "balanced_fraction", r.balanced_fraction)
                add(name, "balanced_runs", r.balanced_runs)
            if r.lmmse is not None:
                for key in ("theoretical_mse", "empirical_mse", "ratio", "ratio_se"):
                    for i, s in enumerate(self.state_names):
                        add(name, f"lmmse_{key}", float(r.lmmse[key][i]), s)
            if r.localisation is not None:
                for key in _LOCALISATION_KEYS:
                    add(name, f"localisation_{key}", r.localisation[key])
        return rows

    def timeseries_rows(self) -> list[dict[str, Any]]:
        """``timeseries.csv``'s rows: per estimator and step, the RMSE per component over
        the runs scored, the ANEES over them and its band."""
        rows = []
        for name, r in self.estimators.items():
            lo, hi = r.anees_band
            for t in range(r.anees_t.shape[0]):
                row: dict[str, Any] = {"estimator": name, "t": t, "time_s": round(t * self.dt, 9)}
                for i, s in enumerate(self.state_names):
                    row[f"rmse_{s}"] = _csv_value(r.rmse_t[t, i])
                row["anees"] = _csv_value(r.anees_t[t])
                row["anees_band_low"], row["anees_band_high"] = _csv_value(lo), _csv_value(hi)
                row["runs_scored"] = r.runs_scored
                if self.localising:
                    row["localised"] = _csv_value(self._localised_at(r, t))
                rows.append(row)
        return rows

    def _localised_at(self, r: EstimatorResult, t: int) -> float:
        """The share of runs localised for good at step t (NaN before the count starts)."""
        if r.localisation is None:
            return math.nan
        k = t - round(r.localisation["from_seconds"] / self.dt)
        curve = r.localisation["curve"]
        return float(curve[k]) if 0 <= k < len(curve) else math.nan

    def write(
        self, outdir: str | os.PathLike, *, plot: Sequence[str] | None = None
    ) -> dict[str, Path]:
        """Write every file into ``outdir`` (created), each atomically (a temporary file in
        the same directory, then ``os.replace``). ``plot`` chooses the estimators drawn in
        ``estimates.png`` (default: the first three). Returns ``{kind: path}``."""
        out = check_output(outdir, "directory", "the output directory")
        out.mkdir(parents=True, exist_ok=True)
        chosen = list(self.estimators)[:PLOTTED_ESTIMATORS] if plot is None else list(plot)
        unknown = [p for p in chosen if p not in self.estimators]
        if unknown or not chosen:
            raise ValueError(
                f"plot must name estimators of this comparison ({', '.join(self.estimators)}), "
                f"got {', '.join(map(repr, unknown)) or 'none'}"
            )
        paths = {
            "json": out / "comparison.json",
            "csv": out / "comparison.csv",
            "timeseries": out / "timeseries.csv",
            "estimates": out / "estimates.png",
            "rmse_vs_time": out / "rmse_vs_time.png",
            "anees_vs_time": out / "anees_vs_time.png",
        }
        text = json.dumps(self.to_dict(timeseries=True), indent=1, allow_nan=False) + "\n"
        atomic_write_bytes(paths["json"], text.encode())
        atomic_write_bytes(paths["csv"], _csv_text(self.comparison_rows()).encode())
        atomic_write_bytes(paths["timeseries"], _csv_text(self.timeseries_rows()).encode())
        atomic_write_bytes(paths["estimates"], _png(self._plot_estimates(chosen)))
        atomic_write_bytes(paths["rmse_vs_time"], _png(self._plot_rmse()))
        atomic_write_bytes(paths["anees_vs_time"], _png(self._plot_anees()))
        if self.localising:
            paths["localised_vs_time"] = out / "localised_vs_time.png"
            atomic_write_bytes(paths["localised_vs_time"], _png(self._plot_localised()))
        return paths

    # -- plots -------------------------------------------------------------------------
    def _title(self) -> str:
        return (
            f"{self.env_id}, {self.mode} ({self.controller}), {self.runs} runs, "
            f"noise scale {self.noise_scale:g}"
        )

    def _plot_estimates(self, names: Sequence[str]):
        from matplotlib.figure import Figure

        n = len(self.state_names)
        fig = Figure(figsize=(4.2 * len(names), 2.2 * n), layout="constrained")
        axes = fig.subplots(n, len(names), sharex=True, squeeze=False)
        t = np.arange(self.steps + 1) * self.dt
        for j, name in enumerate(names):
            r = self.estimators[name]
            for i, (s, unit) in enumerate(zip(self.state_names, self.state_units, strict=True)):
                ax = axes[i, j]
                x, sd = r.example_x[:, i], r.example_sigma[:, i]
                ax.fill_between(
                    t, x - 2 * sd, x + 2 * sd, color="C0", alpha=0.25, lw=0, label="+-2 sigma"
                )
                ax.plot(t, x, color="C0", lw=0.9, label=f"{name} estimate")
                ax.plot(t, r.example_truth[:, i], color="k", lw=0.9, ls="--", label="truth")
                ax.set_ylabel(f"{s} [{unit}]")
                if i == 0:
                    ax.set_title(name)
                if i == n - 1:
                    ax.set_xlabel("time [s]")
                ax.grid(alpha=0.3)
            axes[0, j].legend(fontsize="small", loc="upper right")
        fig.suptitle(f"{self._title()}: run 0, estimate +-2 sigma vs truth", fontsize="medium")
        return fig

    def _plot_rmse(self):
        from matplotlib.figure import Figure

        n = len(self.state_names)
        fig = Figure(figsize=(10, 2.3 * n), layout="constrained")
        axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
        t = np.arange(self.steps + 1) * self.dt
        for k, (name, r) in enumerate(self.estimators.items()):
            for i, ax in enumerate(axes):
                ax.plot(t, r.rmse_t[:, i], lw=0.9, color=f"C{k}", ls=_STYLES[k % 4], label=name)
        for i, ax in enumerate(axes):
            ax.set_yscale("log")
            ax.set_ylabel(f"RMSE {self.state_names[i]} [{self.state_units[i]}]")
            ax.axvline(self.burn_in * self.dt, color="0.5", lw=0.8, ls=":")
            ax.grid(alpha=0.3, which="both")
        axes[0].legend(fontsize="small", ncol=len(self.estimators), loc="upper right")
        axes[-1].set_xlabel("time [s] (dotted: end of the burn-in)")
        fig.suptitle(f"{self._title()}: RMSE over the runs at each step", fontsize="medium")
        return fig

    def _plot_anees(self):
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 4.5), layout="constrained")
        ax = fig.subplots()
        t = np.arange(self.steps + 1) * self.dt
        bands = {r.anees_band for r in self.estimators.values() if r.runs_scored > 0}
        n = len(self.state_names)
        top = 2.0 * n
        for k, (name, r) in enumerate(self.estimators.items()):
            ax.plot(
                t,
                r.anees_t,
                lw=0.9,
                color=f"C{k}",
                ls=_STYLES[k % 4],
                label=f"{name} (ANEES {_fixed(r.anees)})",
            )
            if len(bands) > 1 and r.runs_scored > 0:  # closed loop: each its own runs
                for b in r.anees_band:
                    ax.axhline(b, color=f"C{k}", lw=0.8, ls="--")
            if r.runs_scored > 0:
                top = max(top, 1.3 * r.anees_band[1])
        if len(bands) == 1:
            lo, hi = next(iter(bands))
            ax.axhspan(lo, hi, color="0.6", alpha=0.3, label=f"{100 * CONFIDENCE:.0f} % band")
        ax.axhline(n, color="k", lw=0.8, ls=":", label=f"n = {n}")
        ax.axvline(self.burn_in * self.dt, color="0.5", lw=0.8, ls=":")
        values = np.concatenate(
            [r.anees_t[np.isfinite(r.anees_t)] for r in self.estimators.values()] or [np.zeros(0)]
        )
        if values.size:
            top = max(top, min(float(np.percentile(values, 99)) * 1.1, 10.0 * n))
        ax.set_ylim(0, top)
        ax.set_xlabel("time [s] (dotted: end of the burn-in)")
        ax.set_ylabel("ANEES over the runs")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="upper right")
        ax.set_title(f"{self._title()}: NEES averaged over the runs", fontsize="medium")
        return fig

    def _plot_localised(self):
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 4.0), layout="constrained")
        ax = fig.subplots()
        first = None
        for k, (name, r) in enumerate(self.estimators.items()):
            loc = r.localisation
            if loc is None:
                continue
            first = first or loc
            t = np.arange(len(loc["curve"])) * self.dt
            label = f"{name} ({loc['localised']}/{loc['runs']} localised)"
            ax.step(
                t, 100 * loc["curve"], where="post", color=f"C{k}", ls=_STYLES[k % 4], label=label
            )
        if first is not None and first["target_seconds"] is not None:
            ax.axvline(first["target_seconds"], color="0.5", lw=0.8, ls=":", label="target")
        since = "start" if first is None or not first["from_seconds"] else "kidnapping"
        ax.set_xlabel(f"time since the {since} [s]")
        ax.set_ylabel("runs localised for good [%]")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="lower right")
        tol = (
            ""
            if first is None
            else f": error < {100 * first['position_tol']:g} cm and "
            f"{first['heading_tol_deg']:g} deg from then to the end"
        )
        ax.set_title(f"{self._title()}{tol}", fontsize="medium")
        return fig


# -- helpers --------------------------------------------------------------------------------
def _csv_value(v: float) -> Any:
    v = float(v)
    return repr(v) if math.isfinite(v) else ""


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buf.getvalue()


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _num(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3e}"


def _fixed(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _band(b: tuple[float, float] | None) -> str:
    return "-" if b is None or not math.isfinite(b[0]) else f"[{b[0]:.2f}, {b[1]:.2f}]"


def _yes(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "NO")
