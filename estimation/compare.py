"""Monte Carlo comparison of the cart-pole's state estimators, with consistency tests.

:func:`compare` runs M Monte Carlo runs x K control steps on the cart-pole and scores each
estimator of :mod:`estimation.filters` against the true state:

* ``mode="open-loop"``: LQR acts on the *true* state; one set of simulated trajectories
  (states, controls, forces, readings) is shared by every estimator, which only watches.
* ``mode="closed-loop"``: LQR acts on *each estimator's* estimate (certainty equivalence,
  ``u = -K x_hat``; LQG with the Kalman filter), through
  :func:`estimation.models.simulate`'s ``observer``. Every estimator gets the same seed, so
  the same initial states, force disturbances and sensor noise draws (common random
  numbers); the trajectories differ only through the estimates. A run is *balanced* if for
  every step ``|theta| <= angle_threshold`` (12 deg) and ``|x| <= position_threshold``
  (2.4 m), the env's termination limits, and the estimate stayed finite.

Metrics per estimator (e the error ``x - x_hat``, n = 4 states, m readings, R runs scored):

* RMSE per state component over the runs and the steps ``t >= burn_in``. The burn-in
  (default :data:`DEFAULT_BURN_IN` = 100 steps, 2 s at dt = 0.02 s, at most half the steps)
  leaves out the start, where the filters converge from the reset prior
  (:meth:`~estimation.models.CartPoleModels.initial_belief`; the fixed-gain "sskf" takes
  about 2 s, the Kalman filters about 0.5 s) and the LMMSE window fills.
* NEES ``e^T P^-1 e`` per run and step; ANEES its mean over runs and steps ``>= burn_in``,
  with the two-sided 95 % band of the mean of R chi-square(n) variables,
  ``[chi2.ppf(0.025, R n) / R, chi2.ppf(0.975, R n) / R]``. A consistent estimator's
  average over runs at one step falls inside it with probability 0.95; the average over
  steps as well varies less, so the band is a conservative (wide) test for it. The per-step
  ANEES (mean over runs) is kept as a time series with the same band and the fraction of
  steps inside it is reported (about 0.95 for a consistent estimator).
* ANIS, the mean normalized innovation squared, with the band of the mean of R
  chi-square(m_eff) variables, m_eff the mean number of readings used per update (m without
  dropout; "fd" uses the encoders only). "lmmse" has no innovation: None.
* microseconds per step: the estimator's ``predict(u)`` + ``update(z)`` only, timed with
  ``time.perf_counter`` around those calls, averaged over every step of every run (the
  initial update at t = 0 is not a step and is not timed).
* skipped measurement entries (NaN readings: dropout) and steps without any reading.
* closed loop: the fraction of runs balanced for the whole run. The error metrics are then
  over the balanced runs only (a fallen pole leaves the regime the estimators and LQR are
  built for, and its errors would swamp everything else); how many is in ``runs_scored``.
* "lmmse": its theoretical MSE (the diagonal of ``C_Z - C_YZ^T C_Y^-1 C_YZ`` on its training
  data) next to its empirical MSE on the comparison's runs over the steps ``t >= k - 1``
  (every full window, the windows it was trained on), their ratio and the ratio's Monte
  Carlo standard error (from the spread of the per-run MSEs).

The LMMSE estimator learns from simulated data, and what it learns is the loop it was
trained on: with LQR on the true state, ``u = -K x`` is a noise-free linear measurement of
the state, which the LMMSE learns to read and the Kalman filters (taking u as a known
input) do not, so in open loop its lead over them is the controller's information, not a
better estimator. It is trained on data of the mode being evaluated (another seed, the
same steps): open loop, LQR on the true state; closed loop, LQR on a Kalman filter's
estimate (it cannot be trained on its own loop before it exists). The result's ``notes``
say so. Two consequences, measured (50 runs x 500 steps): in closed loop the LMMSE with the
controls in its window balanced 0 to 38 % of the runs at noise scales 0.5 to 4: its window
then holds its own past estimates (``u = -K x_hat``), and coefficients learned to read the
Kalman filter's estimate through u, fed back with its own, make the loop unstable;
``lmmse_controls=False`` leaves the controls out. And its P is one matrix, the error
covariance averaged over every training window, the transient after the reset included:
after the burn-in its errors are smaller than P says (ANEES below n, the more so the higher
the noise), which is why its MSE check is over the windows it was trained on.

:class:`ComparisonResult` has ``to_dict()`` (JSON-serialisable), ``table()`` (fixed-width
text) and ``write(outdir)``: ``comparison.json``, ``comparison.csv``, ``timeseries.csv``,
``estimates.png``, ``rmse_vs_time.png``, ``anees_vs_time.png``, each written atomically.
Progress messages go to the ``progress`` callback (one string each), never to stdout.

The scoring itself (:func:`score_estimates`) takes arrays only, so that other estimation
problems (the cleaner's localisation) can reuse it and :class:`ComparisonResult`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.stats

import robolab
from estimation.filters import ESTIMATORS, Estimator, make_estimator
from estimation.models import (
    DEFAULT_SIGMA_FORCE,
    ENCODERS,
    STATE_NAMES,
    CartPoleModels,
    Trajectories,
    simulate,
)
from robolab.envs.cartpole import CartPoleEnv
from robolab.sensors import SensorModel

MODES = ("open-loop", "closed-loop")
DEFAULT_ENV = "robolab/CartPoleContinuous-v0"
DEFAULT_ESTIMATORS = ("kf", "ukf", "lmmse", "fd")
# Steps left out of the averages at the start of each run: 2 s at the cart-pole's 0.02 s,
# after every estimator's transient from the reset prior (the fixed-gain "sskf" is the
# slowest, about 2 s; the Kalman filters take about 0.5 s, the LMMSE window 9 steps).
DEFAULT_BURN_IN = 100
# Window length of the LMMSE estimator, and the least number of runs it is trained on.
LMMSE_K = 10
LMMSE_MIN_TRAINING_RUNS = 100
CONFIDENCE = 0.95
STATE_UNITS = ("m", "rad", "m/s", "rad/s")
# Line styles by estimator, so that estimators with the same curve (kf, ekf, ukf) all show.
_STYLES = ("-", "--", "-.", ":")
# The estimators drawn in estimates.png unless chosen.
PLOTTED_ESTIMATORS = 3

Progress = Callable[[str], None]


# -- results ------------------------------------------------------------------------------
@dataclass
class EstimatorResult:
    """One estimator's scores. Shapes: n states, T + 1 time steps.

    Attributes:
        name: the :func:`~estimation.filters.make_estimator` name.
        runs: runs simulated; runs_scored: runs the error metrics are over (closed loop:
            the balanced ones; open loop: all whose estimate stayed finite).
        rmse, predicted_rmse: (n,) over the runs scored and steps >= burn_in; predicted is
            ``sqrt(mean diag P)``, what the estimator claims.
        anees, anees_band, anees_inside: ANEES, its 95 % band for runs_scored runs, and
            whether it lies inside; anees_steps_inside: fraction of steps >= burn_in whose
            ANEES over the runs is inside the band.
        anis, anis_dof, anis_band, anis_inside: the same for the NIS (None without one).
        us_per_step: mean microseconds of ``predict + update``.
        skipped, skipped_updates: measurement entries and whole updates left out (NaN).
        diverged_runs: runs where the estimate became non-finite (the estimator raised).
        balanced_fraction, balanced_runs: closed loop only (None in open loop).
        lmmse: for "lmmse", ``{k, theoretical_mse, empirical_mse, ratio, ratio_se,
            training_runs, training_steps, training_loop, use_controls}``.
        rmse_t: (T + 1, n) RMSE over the runs scored at each step; anees_t: (T + 1,).
        example_truth, example_x, example_sigma: (T + 1, n) of the first run, for plots
            (sigma = sqrt diag P).
    """

    name: str
    runs: int
    runs_scored: int
    rmse: np.ndarray
    predicted_rmse: np.ndarray
    anees: float
    anees_band: tuple[float, float]
    anees_inside: bool
    anees_steps_inside: float
    anis: float | None
    anis_dof: float | None
    anis_band: tuple[float, float] | None
    anis_inside: bool | None
    us_per_step: float
    skipped: int
    skipped_updates: int
    diverged_runs: int
    rmse_t: np.ndarray
    anees_t: np.ndarray
    example_truth: np.ndarray
    example_x: np.ndarray
    example_sigma: np.ndarray
    balanced_fraction: float | None = None
    balanced_runs: int | None = None
    lmmse: dict[str, Any] | None = None

    def to_dict(self, state_names: Sequence[str] = STATE_NAMES) -> dict[str, Any]:
        """The scalar scores (no time series), JSON-serialisable (NaN as None)."""
        out: dict[str, Any] = {
            "runs": self.runs,
            "runs_scored": self.runs_scored,
            "rmse": _named(self.rmse, state_names),
            "predicted_rmse": _named(self.predicted_rmse, state_names),
            "anees": self.anees,
            "anees_band": list(self.anees_band),
            "anees_inside": self.anees_inside,
            "anees_steps_inside": self.anees_steps_inside,
            "anis": self.anis,
            "anis_dof": self.anis_dof,
            "anis_band": None if self.anis_band is None else list(self.anis_band),
            "anis_inside": self.anis_inside,
            "us_per_step": self.us_per_step,
            "skipped": self.skipped,
            "skipped_updates": self.skipped_updates,
            "diverged_runs": self.diverged_runs,
            "balanced_fraction": self.balanced_fraction,
            "balanced_runs": self.balanced_runs,
        }
        if self.lmmse is not None:
            lm = dict(self.lmmse)
            for key in ("theoretical_mse", "empirical_mse", "ratio", "ratio_se"):
                lm[key] = _named(lm[key], state_names)
            out["lmmse"] = lm
        return _jsonable(out)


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
            "estimators": {
                name: r.to_dict(self.state_names) for name, r in self.estimators.items()
            },
        }
        if timeseries:
            out["timeseries"] = _jsonable(
                {
                    name: {"rmse": r.rmse_t.tolist(), "anees": r.anees_t.tolist()}
                    for name, r in self.estimators.items()
                }
            )
        return _jsonable(out)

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
        if self.notes:
            lines.append("")
            lines.extend(f"note: {n}" for n in self.notes)
        return "\n".join(lines)

    # -- files -------------------------------------------------------------------------
    def comparison_rows(self) -> list[dict[str, Any]]:
        """``comparison.csv``'s rows: estimator, metric, component ("" for scalars), value."""
        rows: list[dict[str, Any]] = []

        def add(est: str, metric: str, value: Any, component: str = "") -> None:
            v = _jsonable(value)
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
                rows.append(row)
        return rows

    def write(
        self, outdir: str | os.PathLike, *, plot: Sequence[str] | None = None
    ) -> dict[str, Path]:
        """Write every file into ``outdir`` (created), each atomically (a temporary file in
        the same directory, then ``os.replace``). ``plot`` chooses the estimators drawn in
        ``estimates.png`` (default: the first three). Returns ``{kind: path}``."""
        out = Path(outdir)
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
        _atomic_write(paths["json"], text.encode())
        _atomic_write(paths["csv"], _csv_text(self.comparison_rows()).encode())
        _atomic_write(paths["timeseries"], _csv_text(self.timeseries_rows()).encode())
        _atomic_write(paths["estimates"], _png(self._plot_estimates(chosen)))
        _atomic_write(paths["rmse_vs_time"], _png(self._plot_rmse()))
        _atomic_write(paths["anees_vs_time"], _png(self._plot_anees()))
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


# -- scoring --------------------------------------------------------------------------------
def chi2_band(runs: int, dof: float, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The two-sided band of the mean of ``runs`` chi-square(dof) variables:
    ``(chi2.ppf(a/2, runs dof) / runs, chi2.ppf(1 - a/2, runs dof) / runs)``,
    ``a = 1 - confidence``."""
    if runs < 1 or not dof > 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo, hi = scipy.stats.chi2.ppf([a / 2, 1 - a / 2], runs * dof) / runs
    return (float(lo), float(hi))


def score_estimates(
    name: str,
    truth: np.ndarray,
    x_hat: np.ndarray,
    P: np.ndarray,
    nis: np.ndarray,
    nis_dof: np.ndarray,
    *,
    burn_in: int,
    seconds: float,
    skipped: int,
    skipped_updates: int,
    diverged: np.ndarray,
    balanced: np.ndarray | None = None,
    errors: np.ndarray | None = None,
    timed_steps: int | None = None,
) -> EstimatorResult:
    """Score one estimator's output; arrays only, no model (R runs, T + 1 steps, n states).

    Args:
        truth, x_hat: (R, T + 1, n); P: (R, T + 1, n, n); nis, nis_dof: (R, T + 1), the NIS
            and the number of readings it is over (NaN / 0 without an update).
        burn_in: steps left out of the averages; seconds: time spent in predict + update
            over ``timed_steps`` steps (default R T).
        diverged: (R,) runs whose estimate became non-finite (their rows may hold NaN).
        balanced: (R,) closed loop: the runs that stayed balanced; only they are scored.
        errors: (R, T + 1, n) if not ``truth - x_hat`` (e.g. with wrapped angles).
    """
    R, T1, n = truth.shape
    if errors is None:
        errors = truth - x_hat
    scored = ~np.asarray(diverged, dtype=bool)
    if balanced is not None:
        scored &= np.asarray(balanced, dtype=bool)
    Rs = int(scored.sum())
    e = errors[scored]
    Ps = P[scored]
    with np.errstate(all="ignore"):
        if Rs:
            # NEES = e^T P^-1 e
            nees = np.einsum("rti,rti->rt", e, np.linalg.solve(Ps, e[..., None])[..., 0])
            rmse = np.sqrt(np.mean(e[:, burn_in:] ** 2, axis=(0, 1)))
            predicted = np.sqrt(np.diagonal(Ps[:, burn_in:], axis1=2, axis2=3).mean(axis=(0, 1)))
            rmse_t = np.sqrt(np.mean(e**2, axis=0))
            anees_t = nees.mean(axis=0)
            anees = float(nees[:, burn_in:].mean())
        else:
            rmse = predicted = np.full(n, np.nan)
            rmse_t = np.full((T1, n), np.nan)
            anees_t = np.full(T1, np.nan)
            anees = math.nan
    band = chi2_band(Rs, n)
    inside = bool(band[0] <= anees <= band[1]) if Rs else False
    steps_inside = (
        float(np.mean((anees_t[burn_in:] >= band[0]) & (anees_t[burn_in:] <= band[1])))
        if Rs
        else math.nan
    )

    anis = anis_dof = anis_band = anis_inside = None
    if Rs:
        v, d = nis[scored][:, burn_in:], nis_dof[scored][:, burn_in:]
        has = np.isfinite(v) & (d > 0)
        if has.any():
            anis = float(v[has].mean())
            anis_dof = float(d[has].mean())
            anis_band = chi2_band(Rs, anis_dof)
            anis_inside = bool(anis_band[0] <= anis <= anis_band[1])

    first = 0
    sigma = np.sqrt(np.clip(np.diagonal(P[first], axis1=1, axis2=2), 0.0, None))
    steps = R * (T1 - 1) if timed_steps is None else int(timed_steps)
    result = EstimatorResult(
        name=name,
        runs=R,
        runs_scored=Rs,
        rmse=rmse,
        predicted_rmse=predicted,
        anees=anees,
        anees_band=band,
        anees_inside=inside,
        anees_steps_inside=steps_inside,
        anis=anis,
        anis_dof=anis_dof,
        anis_band=anis_band,
        anis_inside=anis_inside,
        us_per_step=1e6 * seconds / max(steps, 1),
        skipped=int(skipped),
        skipped_updates=int(skipped_updates),
        diverged_runs=int(np.count_nonzero(diverged)),
        rmse_t=rmse_t,
        anees_t=anees_t,
        example_truth=truth[first].copy(),
        example_x=x_hat[first].copy(),
        example_sigma=sigma,
    )
    if balanced is not None:
        result.balanced_runs = int(np.count_nonzero(balanced))
        result.balanced_fraction = result.balanced_runs / R
    return result


# -- running the estimators -------------------------------------------------------------------
class _Recorder:
    """An estimator's run over R runs x T steps: its estimates, timing and failures.

    Used directly in open loop (:meth:`run_open_loop`) and as :func:`simulate`'s observer in
    closed loop: it forwards ``reset / predict / update`` to the estimator, times
    ``predict + update``, and records ``x, P, nis`` after every update. When the estimator
    raises (its estimate became non-finite) the run is marked diverged, its rest is NaN, and
    the loop is fed a zero estimate (LQR then pushes nothing) until the next reset.
    """

    def __init__(self, estimator: Estimator, runs: int, steps: int, nis_rows: np.ndarray) -> None:
        self.est = estimator
        n = estimator.n
        self.x_hat = np.full((runs, steps + 1, n), np.nan)
        self.P = np.full((runs, steps + 1, n, n), np.nan)
        self.P[:] = np.eye(n)  # diverged rows: NaN x with a harmless P
        self.nis = np.full((runs, steps + 1), np.nan)
        self.nis_dof = np.zeros((runs, steps + 1))
        self.diverged = np.zeros(runs, dtype=bool)
        self.skipped = 0
        self.skipped_updates = 0
        self.seconds = 0.0
        self.timed_steps = 0
        self._rows = nis_rows  # which readings the estimator's NIS is over
        self._r, self._t = -1, 0
        self._zero = np.zeros(n)
        self._start = 0.0

    # the Observer protocol of estimation.models.simulate
    @property
    def x(self) -> np.ndarray:
        return self._zero if self.diverged[self._r] else self.est.x

    def reset(self, x0: np.ndarray, P0: np.ndarray) -> None:
        self._close_run()
        self._r += 1
        self._t = 0
        self.est.reset(x0, P0)

    def predict(self, u: float) -> None:
        self._t += 1
        if self.diverged[self._r]:
            return
        start = time.perf_counter()
        try:
            self.est.predict(u)
        except (FloatingPointError, np.linalg.LinAlgError):
            self._diverge()
        self._start = time.perf_counter() - start

    def update(self, z: np.ndarray | None) -> None:
        if self.diverged[self._r]:
            return
        start = time.perf_counter()
        try:
            self.est.update(z)
        except (FloatingPointError, np.linalg.LinAlgError):
            self._diverge()
            return
        if self._t > 0:
            self.seconds += time.perf_counter() - start + self._start
            self.timed_steps += 1
        r, t, est = self._r, self._t, self.est
        self.x_hat[r, t] = est.x
        self.P[r, t] = est.P
        if est.nis is not None:
            self.nis[r, t] = est.nis
            self.nis_dof[r, t] = np.count_nonzero(np.isfinite(z[self._rows]))

    def _diverge(self) -> None:
        self.diverged[self._r] = True

    def _close_run(self) -> None:
        if self._r >= 0:
            self.skipped += self.est.skipped
            self.skipped_updates += self.est.skipped_updates

    def finish(self) -> None:
        self._close_run()
        self._r = -1

    def run_open_loop(self, traj: Trajectories, x0: np.ndarray, P0: np.ndarray) -> None:
        """``reset(x0, P0)``, ``update(z_0)``, then ``predict(u_(t-1)); update(z_t)``."""
        for r in range(traj.runs):
            z, u = traj.readings[r], traj.controls[r]
            self.reset(x0, P0)
            self.update(z[0])
            for t in range(1, traj.steps + 1):
                self.predict(float(u[t - 1]))
                self.update(z[t])
        self.finish()


# -- the comparison ---------------------------------------------------------------------------
def cartpole_ids() -> list[str]:
    """robolab's registered cart-pole ids."""
    return [i for i, (entry, _, _) in robolab.ENV_IDS.items() if entry.endswith(":CartPoleEnv")]


def derived_seeds(seed: int) -> tuple[int, int]:
    """``(evaluation, training)``: the seeds :func:`compare` gives :func:`simulate` for the
    scored runs and for the LMMSE's training data, both drawn from ``seed``."""
    a, b = np.random.SeedSequence(seed).spawn(2)
    return int(a.generate_state(1)[0]), int(b.generate_state(1)[0])


def _check_common(
    estimators: Any, known: Sequence[str], runs: Any, steps: Any, seed: Any, noise_scale: Any
) -> tuple[str, ...]:
    """The estimator names (a sequence or a comma-separated string), checked against
    ``known``, and the checks shared by every comparison."""
    if isinstance(estimators, str):
        estimators = [s.strip() for s in estimators.split(",") if s.strip()]
    try:
        names = tuple(estimators)
    except TypeError:
        raise ValueError(
            f"estimators must be names or a comma-separated string, got {estimators!r}"
        ) from None
    if not names:
        raise ValueError(f"no estimators to compare: choose from {', '.join(known)}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(
            f"unknown estimator(s) {', '.join(map(repr, unknown))}: the estimators are "
            f"{', '.join(known)}"
        )
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"estimator(s) listed more than once: {', '.join(repeated)}")
    for what, value in (("runs", runs), ("steps", steps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{what} must be an integer >= 1, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if not _is_number(noise_scale) or not (math.isfinite(noise_scale) and noise_scale > 0):
        raise ValueError(f"noise_scale must be a finite number > 0, got {noise_scale!r}")
    return names


def _check_args(
    env_id: Any,
    estimators: Any,
    runs: Any,
    steps: Any,
    noise_scale: Any,
    mode: Any,
    seed: Any,
    sigma_force: Any,
    burn_in: Any,
    dropout: Any,
) -> tuple[tuple[str, ...], gym.Env]:
    names = _check_common(estimators, ESTIMATORS, runs, steps, seed, noise_scale)
    if not _is_number(sigma_force) or not (math.isfinite(sigma_force) and sigma_force > 0):
        raise ValueError(
            f"sigma_force must be a finite number > 0 (the filters' process noise), got {sigma_force!r}"
        )
    if not _is_number(dropout) or not 0 <= dropout < 1:
        raise ValueError(f"dropout must be a probability in [0, 1), got {dropout!r}")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: the modes are {', '.join(MODES)}")
    if burn_in is not None and (
        isinstance(burn_in, bool)
        or not isinstance(burn_in, (int, np.integer))
        or not 0 <= burn_in < steps
    ):
        raise ValueError(
            f"burn_in must be an integer in [0, steps) = [0, {steps}), got {burn_in!r}"
        )
    ids = cartpole_ids()
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ValueError(f"unknown env {env_id!r}: the cart-pole envs are {', '.join(ids)}")
    env = gym.make(env_id)
    if not isinstance(env.unwrapped, CartPoleEnv):
        kind = type(env.unwrapped).__name__
        env.close()
        raise ValueError(
            f"{env_id} is not a cart-pole ({kind}): the estimators are compared on the "
            f"cart-pole envs, {', '.join(ids)}"
        )
    return names, env


def compare(
    env_id: str = DEFAULT_ENV,
    estimators: Sequence[str] | str = DEFAULT_ESTIMATORS,
    runs: int = 50,
    steps: int = 500,
    noise_scale: float = 1.0,
    mode: str = "open-loop",
    seed: int = 0,
    sigma_force: float = DEFAULT_SIGMA_FORCE,
    progress: Progress | None = None,
    *,
    burn_in: int | None = None,
    reset_noise: float | None = None,
    dropout: float = 0.0,
    measured: Sequence[str] = ENCODERS,
    lmmse_k: int = LMMSE_K,
    lmmse_controls: bool = True,
    lmmse_training_runs: int | None = None,
) -> ComparisonResult:
    """Compare estimators over ``runs`` Monte Carlo runs of ``steps`` control steps.

    Args:
        env_id: a cart-pole id (its MJCF, control step, reset noise and balance limits).
        estimators: names of :data:`estimation.filters.ESTIMATORS` (a sequence, or a
            comma-separated string as on the command line).
        runs, steps: M runs x K steps; noise_scale: factor on the MJCF sensor noise sigmas.
        mode: "open-loop" (LQR on the true state; one set of trajectories for all) or
            "closed-loop" (LQR on each estimator's estimate).
        seed: fixes everything (trajectories, noise, the LMMSE's training data).
        sigma_force: the random force on the cart (N, per step); the filters' Q matches it.
        progress: called with one line of text at each stage (never printed here).
        burn_in: steps left out of the averages (default ``min(100, steps // 2)``).
        reset_noise: half-width of the uniform initial state (default: the env's).
        dropout: probability that a reading is missing (NaN), per sensor and step.
        measured: the sensors read (default the two encoders).
        lmmse_k: the LMMSE window (capped at steps + 1).
        lmmse_controls: whether the LMMSE window holds the controls (the filters.py default).
        lmmse_training_runs: runs of training data (default ``max(runs, 100)``), of
            ``steps`` steps each.

    Raises:
        ValueError: an unknown estimator (the message lists them) or mode, runs or steps
            < 1, noise_scale <= 0, an env that is not a cart-pole, a bad burn-in or dropout.
    """
    names, env = _check_args(
        env_id, estimators, runs, steps, noise_scale, mode, seed, sigma_force, burn_in, dropout
    )
    for what, value in (("lmmse_k", lmmse_k), ("lmmse_training_runs", lmmse_training_runs)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1
        ):
            env.close()
            raise ValueError(f"{what} must be an integer >= 1, got {value!r}")
    runs, steps, seed = int(runs), int(steps), int(seed)
    noise_scale, sigma_force, dropout = float(noise_scale), float(sigma_force), float(dropout)
    say = progress or (lambda message: None)
    started = time.perf_counter()
    try:
        models = CartPoleModels(env, measured=measured)
        raw = models.env
        s = raw._reset_noise_scale if reset_noise is None else float(reset_noise)
        x0, P0 = models.initial_belief(s)
        burn = min(DEFAULT_BURN_IN, steps // 2) if burn_in is None else int(burn_in)
        sensors = SensorModel(
            models.model, names=models.measured, noise_scale=noise_scale, dropout=dropout
        )
        eval_seed, train_seed = derived_seeds(seed)
        sim = {"sigma_force": sigma_force, "reset_noise": s}
        notes: list[str] = []
        if raw._action_type == "discrete":
            notes.append(
                f"{env_id} has discrete actions; the simulation drives the motor with LQR's "
                "continuous command (the estimation problem is the same)"
            )
        # which readings each estimator's NIS is over
        all_rows = np.arange(models.m)
        enc_rows = np.array([models.measured.index(e) for e in ENCODERS if e in models.measured])

        def limits(states: np.ndarray) -> np.ndarray:
            ok = np.isfinite(states).all(axis=(1, 2))
            with np.errstate(invalid="ignore"):
                ok &= np.all(np.abs(states[:, :, 1]) <= raw._angle_threshold, axis=1)
                ok &= np.all(np.abs(states[:, :, 0]) <= raw._position_threshold, axis=1)
            return ok

        lmmse_kw: dict[str, Any] = {}
        lmmse_info: dict[str, Any] = {}
        if "lmmse" in names:
            k = min(int(lmmse_k), steps + 1)
            train_runs = (
                max(runs, LMMSE_MIN_TRAINING_RUNS)
                if lmmse_training_runs is None
                else int(lmmse_training_runs)
            )
            clean = sensors.copy(dropout=0.0)
            if mode == "open-loop":
                say(
                    f"compare: simulating {train_runs} x {steps} steps (LQR on the true state) to train lmmse"
                )
                training = simulate(models, clean, train_runs, steps, seed=train_seed, **sim)
                loop = "LQR on the true state"
                notes.append(
                    f"lmmse was trained on {train_runs} runs x {steps} steps of the loop it is "
                    "scored on (LQR on the true state, another seed). There u = -K x is a "
                    "noise-free measurement of the state, which lmmse learns and the Kalman "
                    "filters (u a known input) do not use: its lead over them in open loop is "
                    "the controller's information, not a better estimator. Compare in closed loop."
                )
            else:
                say(
                    f"compare: simulating {train_runs} x {steps} steps (LQR on a Kalman filter) to train lmmse"
                )
                kf = make_estimator("kf", models, clean, sigma_force=sigma_force)
                training = simulate(
                    models, clean, train_runs, steps, seed=train_seed, observer=kf, **sim
                )
                loop = "LQR on a Kalman filter's estimate"
                notes.append(
                    f"lmmse was trained on {train_runs} runs x {steps} steps of a closed loop, "
                    "LQR on a Kalman filter's estimate (another seed): the data of the mode "
                    "evaluated, but scored with LQR on lmmse's own estimate, a slightly "
                    "different loop, so its empirical MSE may depart from the theoretical one."
                )
            lmmse_kw = {"training": training, "k": k, "use_controls": bool(lmmse_controls)}
            lmmse_info = {
                "k": k,
                "training_runs": train_runs,
                "training_steps": steps,
                "training_loop": loop,
                "use_controls": bool(lmmse_controls),
            }

        shared: Trajectories | None = None
        if mode == "open-loop":
            say(f"compare: simulating {runs} x {steps} steps (LQR on the true state)")
            shared = simulate(models, sensors, runs, steps, seed=eval_seed, **sim)
        results: dict[str, EstimatorResult] = {}
        for i, name in enumerate(names):
            say(f"compare: [{i + 1}/{len(names)}] {name}, {mode}, {runs} x {steps} steps")
            est = make_estimator(
                name,
                models,
                sensors,
                sigma_force=sigma_force,
                **(lmmse_kw if name == "lmmse" else {}),
            )
            rec = _Recorder(est, runs, steps, enc_rows if name == "fd" else all_rows)
            if shared is not None:
                rec.run_open_loop(shared, x0, P0)
                traj = shared
            else:
                traj = simulate(models, sensors, runs, steps, seed=eval_seed, observer=rec, **sim)
                rec.finish()
            balanced = None if mode == "open-loop" else limits(traj.states) & ~rec.diverged
            res = score_estimates(
                name,
                traj.states,
                rec.x_hat,
                rec.P,
                rec.nis,
                rec.nis_dof,
                burn_in=burn,
                seconds=rec.seconds,
                skipped=rec.skipped,
                skipped_updates=rec.skipped_updates,
                diverged=rec.diverged,
                balanced=balanced,
                timed_steps=rec.timed_steps,
            )
            if name == "lmmse":
                res.lmmse = _lmmse_check(est, traj.states, rec, balanced, lmmse_info)
            if res.diverged_runs:
                notes.append(
                    f"{name}: the estimate became non-finite in {res.diverged_runs} run(s)"
                )
            if name == "lmmse" and balanced is not None and res.balanced_fraction < 1:
                notes.append(
                    f"lmmse balanced {res.balanced_runs} of {runs} runs. "
                    + (
                        "Its window holds the past controls, which in closed loop are its own "
                        "past estimates (u = -K x_hat): coefficients learned on the Kalman "
                        "filter's loop read the filter's estimate through u, and fed back "
                        "with its own they can make the loop unstable. The outcome depends "
                        "strongly on the training data (the seed); lmmse_controls=False "
                        "leaves the controls out."
                        if lmmse_controls
                        else "It was trained on the Kalman filter's loop, not its own."
                    )
                )
            if res.runs_scored == 0:
                notes.append(f"{name}: no run to score (none balanced): its error metrics are None")
            results[name] = res
            msg = f"compare: {name}: ANEES {_fixed(res.anees)}, {res.us_per_step:.1f} us/step"
            if balanced is not None:
                msg += f", balanced {res.balanced_fraction:.2f}"
            say(msg)
        if mode == "closed-loop":
            notes.append(
                "closed loop: every estimator gets the same initial states, forces and sensor "
                "noise draws; error metrics are over the balanced runs only"
            )
        return ComparisonResult(
            env_id=env_id,
            mode=mode,
            runs=runs,
            steps=steps,
            noise_scale=noise_scale,
            seed=seed,
            sigma_force=sigma_force,
            reset_noise=s,
            dropout=dropout,
            burn_in=burn,
            dt=models.dt,
            measured=models.measured,
            angle_threshold=float(raw._angle_threshold),
            position_threshold=float(raw._position_threshold),
            estimators=results,
            notes=notes,
            seconds=time.perf_counter() - started,
        )
    finally:
        env.close()


CLEANER_ENV = "robolab/Cleaner-v0"
CLEANER_STATE_NAMES = ("px", "py", "heading")
CLEANER_STATE_UNITS = ("m", "m", "rad")


def compare_cleaner(
    layout: str = "seed-room-a",
    estimators: Sequence[str] | str = ("dr", "ekf", "ukf"),
    runs: int = 20,
    steps: int = 400,
    noise_scale: float = 1.0,
    seed: int = 0,
    progress: Progress | None = None,
) -> ComparisonResult:
    """Compare the cleaner's localisation estimators (:mod:`estimation.localization`) over
    ``runs`` runs x ``steps`` steps of the covering walk on ``layout``, scored like the
    cart-pole's (:func:`score_estimates`, heading error wrapped to [-pi, pi)).

    Open loop: the walk follower steers from the true pose; every estimator watches the
    same readings. Run ``j`` has seed ``seed + j``. The averages leave out t = 0 only (the
    filters start from the reset's own prior, so there is no transient to skip).

    Raises:
        ValueError: an unknown estimator (the message lists them), runs or steps < 1, a
            bad noise_scale or seed.
    """
    from estimation.localization import ESTIMATORS as LOC_ESTIMATORS
    from estimation.localization import run_localization, wrap_angle

    names = _check_common(estimators, LOC_ESTIMATORS, runs, steps, seed, noise_scale)
    runs, steps, seed, noise_scale = int(runs), int(steps), int(seed), float(noise_scale)
    say = progress or (lambda message: None)
    started = time.perf_counter()
    say(f"compare_cleaner: {layout}, {runs} x {steps} steps, {', '.join(names)}")
    out = run_localization(
        layout, steps=steps, seed=seed, estimators=names, runs=runs, noise_scale=noise_scale
    )
    truth = out["true"]
    burn = 1
    results: dict[str, EstimatorResult] = {}
    notes = [
        f"the {runs} runs follow the same covering walk, so at a given step they see much the "
        "same walls and their NEES are correlated: the per-step ANEES band, drawn for "
        "independent runs, is stricter than it looks (anees_steps_inside falls as runs grow "
        "even for a consistent filter)",
        "skipped counts range readings not used (dropped, unstable or gated); "
        "skipped_updates counts rejected updates or predictions",
    ]
    for name in names:
        e = out["estimators"][name]
        x, P = e["x"], e["P"]
        errors = truth - x
        errors[..., 2] = wrap_angle(errors[..., 2])
        pad = np.full((runs, 1), np.nan)
        nis = np.concatenate([pad, np.asarray(e["nis"], dtype=float)], axis=1)
        nis_dof = np.concatenate([np.zeros((runs, 1)), np.asarray(e["nis_dof"], float)], axis=1)
        diverged = ~np.isfinite(x).all(axis=(1, 2)) | ~np.isfinite(P).all(axis=(1, 2, 3))
        res = score_estimates(
            name,
            truth,
            x,
            P,
            nis,
            nis_dof,
            burn_in=burn,
            seconds=e["us_per_step"] * runs * steps / 1e6,
            skipped=e["skipped"],
            skipped_updates=e["rejected"],
            diverged=diverged,
            errors=errors,
        )
        if res.diverged_runs:
            notes.append(f"{name}: the estimate became non-finite in {res.diverged_runs} run(s)")
        results[name] = res
        say(f"compare_cleaner: {name}: ANEES {_fixed(res.anees)}, {res.us_per_step:.1f} us/step")
    return ComparisonResult(
        env_id=f"{CLEANER_ENV} ({out['layout']})",
        mode="open-loop",
        runs=runs,
        steps=steps,
        noise_scale=noise_scale,
        seed=seed,
        sigma_force=math.nan,
        reset_noise=math.nan,
        dropout=0.0,
        burn_in=burn,
        dt=float(out["dt"]),
        measured=("left_encoder", "right_encoder", "gyro_z", "ranges"),
        angle_threshold=math.nan,
        position_threshold=math.nan,
        estimators=results,
        notes=notes,
        seconds=time.perf_counter() - started,
        state_names=CLEANER_STATE_NAMES,
        state_units=CLEANER_STATE_UNITS,
        controller_label="walk follower on the true pose",
        setting_line=(
            f"readings: wheel encoders, gyro z, rangefinders; covering walk; burn-in {burn} "
            f"step ({burn * float(out['dt']):g} s); bands: two-sided "
            f"{100 * CONFIDENCE:.0f} % chi-square (runs correlated, see notes)"
        ),
    )


def _lmmse_check(
    est: Any, states: np.ndarray, rec: _Recorder, balanced: np.ndarray | None, info: dict[str, Any]
) -> dict[str, Any]:
    """Theoretical vs empirical MSE of the LMMSE over every full window (t >= k - 1)."""
    keep = ~rec.diverged if balanced is None else (~rec.diverged & balanced)
    theoretical = np.asarray(est.theoretical_mse, dtype=float)
    n = theoretical.size
    out = dict(info)
    out["theoretical_mse"] = theoretical
    if keep.sum() == 0:
        nan = np.full(n, np.nan)
        out.update(empirical_mse=nan, ratio=nan, ratio_se=nan)
        return out
    e2 = (states[keep] - rec.x_hat[keep])[:, est.k - 1 :] ** 2
    per_run = e2.mean(axis=1)  # (R, n): the runs are independent
    empirical = per_run.mean(axis=0)
    R = per_run.shape[0]
    se = per_run.std(axis=0, ddof=1) / math.sqrt(R) if R > 1 else np.full(n, np.nan)
    out["empirical_mse"] = empirical
    out["ratio"] = empirical / theoretical
    out["ratio_se"] = se / theoretical
    return out


# -- helpers --------------------------------------------------------------------------------
def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def _named(values: Any, names: Sequence[str]) -> dict[str, Any]:
    return {s: float(v) for s, v in zip(names, np.asarray(values, dtype=float), strict=True)}


def _jsonable(value: Any) -> Any:
    """Plain Python types for json.dumps; NaN and inf as None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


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


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then ``os.replace`` it there."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file private (0600); give it the permissions a new file gets.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _num(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3e}"


def _fixed(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _band(b: tuple[float, float] | None) -> str:
    return "-" if b is None or not math.isfinite(b[0]) else f"[{b[0]:.2f}, {b[1]:.2f}]"


def _yes(v: bool | None) -> str:
    return "-" if v is None else ("yes" if v else "NO")
