"""Scores of an estimator against the truth: RMSE, NEES, NIS and their chi-square bands.

The one scoring path: :func:`score_estimates` takes arrays only (R runs, T + 1 steps, n
states), so every estimation problem (the cart-pole's comparison, the cleaner's
localisation) is scored by it, into an :class:`EstimatorResult`.

* RMSE per state component over the runs and the steps ``t >= burn_in`` (:func:`rmse`), next
  to ``sqrt(mean diag P)``, what the estimator claims (:func:`predicted_rmse`).
* NEES ``e^T P^-1 e`` per run and step (:func:`nees`); ANEES its mean over runs and steps
  ``>= burn_in``, with the two-sided band of the mean of R chi-square(n) variables
  (:func:`chi2_band`). A consistent estimator's average over runs at one step falls inside
  it with probability :data:`CONFIDENCE`; the per-step ANEES is kept as a time series and
  the fraction of steps inside the band is reported.
* NIS ``y^T S^-1 y`` (:func:`nis`) averaged, with the band of the mean of R
  chi-square(m_eff) variables, m_eff the mean number of readings per update.
* Localisation from an unknown or lost pose (:func:`localisation_scores`): the share of runs
  whose pose error falls within a tolerance and stays there to the end, and how long that
  took.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats

from robolab.checks import check_number, format_bytes, memory_limit

__all__ = [
    "check_memory",
    "CONFIDENCE",
    "EstimatorResult",
    "EstimatorRun",
    "chi2_band",
    "LOCALISED_HEADING",
    "LOCALISED_POSITION",
    "jsonable",
    "localisation_scores",
    "nees",
    "nis",
    "predicted_rmse",
    "rmse",
    "score_estimates",
]

CONFIDENCE = 0.95
# A pose estimate counts as localised within these of the truth (m, rad).
LOCALISED_POSITION = 0.05
LOCALISED_HEADING = math.radians(3.0)


# -- the measures -------------------------------------------------------------------------------
def nis(y: np.ndarray, S: np.ndarray) -> float:
    """Normalized innovation squared ``y^T S^-1 y`` (chi-square with len(y) degrees of
    freedom for a consistent filter)."""
    # NIS = y^T S^-1 y
    return float(y @ np.linalg.solve(S, y))


def nees(errors: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Normalized estimation error squared ``e^T P^-1 e`` over the leading axes:
    errors (..., n), P (..., n, n) -> (...)."""
    # NEES = e^T P^-1 e
    return np.einsum("...i,...i->...", errors, np.linalg.solve(P, errors[..., None])[..., 0])


def rmse(errors: np.ndarray, burn_in: int = 0) -> np.ndarray:
    """Root-mean-square error per component over runs and steps >= burn_in:
    errors (R, T + 1, n) -> (n,)."""
    return np.sqrt(np.mean(errors[:, burn_in:] ** 2, axis=(0, 1)))


def predicted_rmse(P: np.ndarray, burn_in: int = 0) -> np.ndarray:
    """``sqrt(mean diag P)`` over runs and steps >= burn_in, what the estimator claims:
    P (R, T + 1, n, n) -> (n,)."""
    return np.sqrt(np.diagonal(P[:, burn_in:], axis1=2, axis2=3).mean(axis=(0, 1)))


def chi2_band(runs: int, dof: float, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The two-sided band of the mean of ``runs`` chi-square(dof) variables:
    ``(chi2.ppf(a/2, runs dof) / runs, chi2.ppf(1 - a/2, runs dof) / runs)``,
    ``a = 1 - confidence``."""
    if runs < 1 or not dof > 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo, hi = scipy.stats.chi2.ppf([a / 2, 1 - a / 2], runs * dof) / runs
    return (float(lo), float(hi))


def localisation_scores(
    errors: np.ndarray,
    dt: float,
    *,
    from_step: int = 0,
    target_seconds: float | None = None,
    position_tol: float = LOCALISED_POSITION,
    heading_tol: float = LOCALISED_HEADING,
) -> dict[str, Any]:
    """How soon the estimate found the robot and kept it, per run.

    ``errors`` (R, T + 1, 3): truth minus estimate ``(x, y, heading)`` (heading wrapped). A
    run is *localised* from step ``t >= from_step`` if at every step from ``t`` to the end
    the position error is below ``position_tol`` and the heading error below
    ``heading_tol``; its time is ``(t - from_step) dt``, the first such ``t``.

    Returns ``runs``, ``from_seconds``, the tolerances (``position_tol`` m,
    ``heading_tol_deg``), ``localised`` (runs) and ``localised_fraction``, ``seconds`` (per
    run; None if not localised), ``median_seconds`` and ``max_seconds`` over the runs
    localised (None if none), with ``target_seconds``: ``within_target`` and
    ``within_target_fraction``; and ``curve`` (T + 1 - from_step,), the share of runs
    localised (for good) at each step.
    """
    e = np.asarray(errors, dtype=float)[:, from_step:]
    ok = (np.hypot(e[..., 0], e[..., 1]) < position_tol) & (np.abs(e[..., 2]) < heading_tol)
    # held[r, t]: ok at t and at every later step
    held = np.flip(np.logical_and.accumulate(np.flip(ok, axis=1), axis=1), axis=1)
    localised = held[:, -1]
    first = np.argmax(held, axis=1)
    seconds = [float(f * dt) if good else None for f, good in zip(first, localised, strict=True)]
    found = [s for s in seconds if s is not None]
    runs = len(seconds)
    out: dict[str, Any] = {
        "runs": runs,
        "from_seconds": from_step * dt,
        "position_tol": position_tol,
        "heading_tol_deg": math.degrees(heading_tol),
        "localised": len(found),
        "localised_fraction": len(found) / runs if runs else math.nan,
        "median_seconds": float(np.median(found)) if found else None,
        "max_seconds": max(found) if found else None,
        "target_seconds": target_seconds,
        "within_target": None,
        "within_target_fraction": None,
        "seconds": seconds,
        "curve": held.mean(axis=0) if runs else np.zeros(0),
    }
    if target_seconds is not None:
        within = sum(s <= target_seconds for s in found)
        out["within_target"] = within
        out["within_target_fraction"] = within / runs if runs else math.nan
    return out


def jsonable(value: Any) -> Any:
    """Plain Python types for json.dumps; NaN and inf as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def _named(values: Any, names: Sequence[str]) -> dict[str, Any]:
    return {s: float(v) for s, v in zip(names, np.asarray(values, dtype=float), strict=True)}


# -- one estimator's scores ---------------------------------------------------------------------
@dataclass
class EstimatorResult:
    """One estimator's scores. Shapes: n states, T + 1 time steps.

    Attributes:
        name: the :func:`~robolab.estimation.filters.make_estimator` name.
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
        localisation: from an unknown start or after a kidnapping, the
            :func:`localisation_scores` of the runs (None otherwise).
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
    localisation: dict[str, Any] | None = None

    def to_dict(self, state_names: Sequence[str]) -> dict[str, Any]:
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
        if self.localisation is not None:
            out["localisation"] = {k: v for k, v in self.localisation.items() if k != "curve"}
        return jsonable(out)


@dataclass(frozen=True)
class EstimatorRun:
    """An estimator's output over a set of runs (:func:`robolab.estimation.compare.run_estimator`),
    with this module's scores as methods. Shapes (R runs, T steps): x_hat (R, T+1, n),
    P (R, T+1, n, n), nis (R, T+1) (NaN without an update), errors = states - x_hat,
    skipped (R,) entries skipped per run."""

    x_hat: np.ndarray
    P: np.ndarray
    nis: np.ndarray
    errors: np.ndarray
    skipped: np.ndarray

    def rmse(self, burn_in: int = 0) -> np.ndarray:
        """RMSE per state component over runs and steps >= burn_in, (n,)."""
        return rmse(self.errors, burn_in)

    def nees(self) -> np.ndarray:
        """NEES ``e^T P^-1 e`` per run and step, (R, T+1)."""
        return nees(self.errors, self.P)

    def anees(self, burn_in: int = 0) -> float:
        """Average NEES over runs and steps >= burn_in (n for a consistent estimator)."""
        return float(self.nees()[:, burn_in:].mean())

    def predicted_rmse(self, burn_in: int = 0) -> np.ndarray:
        """``sqrt(mean diag P)`` over the same steps: what the estimator claims, (n,)."""
        return predicted_rmse(self.P, burn_in)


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
            nees_ = nees(e, Ps)
            rmse_ = rmse(e, burn_in)
            predicted = predicted_rmse(Ps, burn_in)
            rmse_t = np.sqrt(np.mean(e**2, axis=0))
            anees_t = nees_.mean(axis=0)
            anees = float(nees_[:, burn_in:].mean())
        else:
            rmse_ = predicted = np.full(n, np.nan)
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
        rmse=rmse_,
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


def check_memory(runs: Any, steps: Any, floats_per_step: int) -> tuple[int, int]:
    """``(runs, steps)`` checked (integers >= 1), and refused with a ValueError naming the
    size and the limit if ``runs x (steps + 1) x floats_per_step`` float64 numbers would not
    fit in :func:`memory_limit`, before anything is allocated."""
    runs = check_number("runs", runs, 1, integer=True)
    steps = check_number("steps", steps, 1, integer=True)
    size = 8 * runs * (steps + 1) * floats_per_step
    limit = memory_limit()
    if size > limit:
        raise ValueError(
            f"{runs} runs x {steps} steps need about {format_bytes(size)} for the trajectories and "
            f"estimates, more than this machine's {format_bytes(limit)} of memory: choose fewer runs "
            "or steps"
        )
    return runs, steps
