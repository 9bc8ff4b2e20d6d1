"""Fit the slip terms of :class:`robolab.estimation.odometry.OdometryNoise` on the simulated cleaner.

The cleaner follows the exact covering walk (``robolab.controllers``' ``"exact"``) with
noise-free sensors; at every control step the odometry input (:func:`odometry_input` of two
:func:`read_sensors` read-outs) is compared with the true motion from the same start pose:

* travel: the true chord along the odometry's mid-heading minus the encoders' chord,
  variance ``(r / 2)^2 wheel_slip (|d_left| + |d_right|)``;
* heading: the true heading change minus ``gyro_z dt``, variance
  ``gyro_floor + gyro_step |dtheta|``;
* lateral: the true chord across the mid-heading, variance ``lateral_slip |ds|``.

The errors are correlated over a few steps, so each term is fitted by maximum likelihood to
the errors summed over windows of ``n`` consecutive steps (non-overlapping, zero-mean
Gaussian, the variance summed over the window): one value per window length. The
recommended value of a term is the geometric mean over the window lengths, the middle of
what short and long horizons want. ``python benchmarks/cleaner.py --only odometry-fit``
prints the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize

from robolab.checks import check_number
from robolab.estimation.odometry import CleanerGeometry, odometry_input, read_sensors
from robolab.geometry import wrap_angle

__all__ = ["OdometryFit", "WINDOWS", "fit_odometry_noise", "odometry_errors"]

WINDOWS = (1, 2, 5, 10, 20, 50)


def odometry_errors(
    layout: str = "seed-room-a", steps: int = 1000, runs: int = 3, seed: int = 0
) -> dict[str, np.ndarray]:
    """Per-step odometry errors along the exact walk, noise-free sensors, ``runs`` x ``steps``.

    Returns arrays of shape (runs, steps): ``travel``, ``heading``, ``lateral`` (the errors,
    m, rad, m), ``wheel`` (``|d_left| + |d_right|``, rad), ``turn`` (``|gyro_z dt|``, rad),
    ``ds`` (``|ds|`` of the encoders, m), and ``dt`` (s) and ``radius`` (m).
    """
    from robolab.controllers import builtin_policy
    from robolab.estimation.localization import walk_env

    steps = check_number("steps", steps, 1, integer=True)
    runs = check_number("runs", runs, 1, integer=True)
    env = walk_env(layout, steps)
    raw = env.unwrapped
    g = CleanerGeometry.from_env(raw)
    out = {
        k: np.zeros((runs, steps))
        for k in ("travel", "heading", "lateral", "wheel", "turn", "ds", "skid")
    }
    rng = np.random.default_rng(seed)
    try:
        for j in range(runs):
            obs, _ = env.reset(seed=seed + j)
            policy = builtin_policy("exact", env, seed=seed + j)
            reading = read_sensors(raw, rng, 0.0)
            x0, y0 = raw.robot_position()
            h0 = raw.robot_heading()
            for t in range(steps):
                obs, _, terminated, truncated, info = env.step(policy(obs))
                if "physics_warning" in info:
                    raise RuntimeError(f"run {j}, step {t}: {info['physics_warning']}")
                new = read_sensors(raw, rng, 0.0)
                u = odometry_input(reading, new)
                reading = new
                x1, y1 = raw.robot_position()
                h1 = raw.robot_heading()
                ds = g.wheel_radius * 0.5 * (u["d_left"] + u["d_right"])
                dtheta = u["gyro_z"] * g.dt
                a = 0.5 * dtheta
                chord = ds * (math.sin(a) / a if abs(a) > 1e-9 else 1.0)
                mid = h0 + a
                dx, dy = x1 - x0, y1 - y0
                along = dx * math.cos(mid) + dy * math.sin(mid)
                out["travel"][j, t] = along - chord
                out["lateral"][j, t] = -dx * math.sin(mid) + dy * math.cos(mid)
                out["heading"][j, t] = wrap_angle(h1 - h0 - dtheta)
                out["wheel"][j, t] = abs(u["d_left"]) + abs(u["d_right"])
                out["turn"][j, t] = abs(dtheta)
                out["ds"][j, t] = abs(ds)
                # The encoders' heading change against the gyro's: a skid's signature.
                encoder_turn = g.wheel_radius * (u["d_right"] - u["d_left"]) / g.track
                out["skid"][j, t] = (encoder_turn - dtheta) ** 2
                x0, y0, h0 = x1, y1, h1
                if terminated or truncated:
                    raise RuntimeError(f"run {j} ended after {t + 1} of {steps} steps")
    finally:
        env.close()
    return {**out, "dt": np.float64(g.dt), "radius": np.float64(g.wheel_radius)}


def _windows(values: np.ndarray, n: int) -> np.ndarray:
    """Sums over non-overlapping windows of ``n`` steps, per run, flattened."""
    runs, steps = values.shape
    k = steps // n
    return values[:, : k * n].reshape(runs, k, n).sum(axis=2).ravel()


def _scale_ml(errors: np.ndarray, exposure: np.ndarray) -> float:
    """ML of ``theta`` for ``e ~ N(0, theta a)``: the mean of ``e^2 / a`` (over ``a > 0``)."""
    keep = exposure > 1e-12
    return float(np.mean(errors[keep] ** 2 / exposure[keep]))


def _sum_ml(errors: np.ndarray, exposures: list[np.ndarray]) -> list[float]:
    """ML of ``theta >= 0`` for ``e ~ N(0, sum_i theta_i a_i)`` (log-parametrised)."""
    e2 = errors**2
    a = np.array(exposures)

    def nll(p: np.ndarray) -> float:
        var = np.exp(p) @ a + 1e-30
        return float(np.sum(np.log(var) + e2 / var))

    start = np.log([max(_scale_ml(errors, x) / len(a), 1e-14) for x in a])
    res = scipy.optimize.minimize(
        nll, start, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 4000}
    )
    return [float(v) for v in np.exp(res.x)]


@dataclass(frozen=True)
class OdometryFit:
    """The fitted slip terms per window length, their recommended values and the errors' rms.

    ``per_window[name]``: one value per entry of ``windows``; ``recommended[name]``: their
    geometric mean; ``rms``: per-step rms of the travel (m), heading (rad) and lateral (m)
    errors; ``dt`` (s) the control step they were measured at.
    """

    windows: tuple[int, ...]
    per_window: dict[str, tuple[float, ...]]
    recommended: dict[str, float]
    rms: dict[str, float]
    dt: float
    runs: int
    steps: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "windows": list(self.windows),
            "per_window": {k: [float(f"{v:.3g}") for v in vs] for k, vs in self.per_window.items()},
            "recommended": {k: float(f"{v:.3g}") for k, v in self.recommended.items()},
            "rms_per_step": {k: float(f"{v:.3g}") for k, v in self.rms.items()},
            "dt": self.dt,
            "runs": self.runs,
            "steps": self.steps,
        }


def fit_odometry_noise(
    layout: str = "seed-room-a",
    steps: int = 1000,
    runs: int = 3,
    seed: int = 0,
    windows: tuple[int, ...] = WINDOWS,
) -> OdometryFit:
    """Fit ``wheel_slip``, ``wheel_skid``, ``gyro_step``, ``gyro_floor``, ``gyro_skid`` and
    ``lateral_slip`` (see the module)."""
    e = odometry_errors(layout, steps, runs, seed)
    r2 = float(e["radius"]) ** 2 / 4
    names = ("wheel_slip", "wheel_skid", "gyro_step", "gyro_floor", "gyro_skid", "lateral_slip")
    per: dict[str, list[float]] = {k: [] for k in names}
    for n in windows:
        skid = _windows(e["skid"], n)
        # travel: (r/2)^2 (wheel_slip (|d_left| + |d_right|) + 2 wheel_skid k^2)
        slip, wheel_skid = _sum_ml(
            _windows(e["travel"], n), [r2 * _windows(e["wheel"], n), 2 * r2 * skid]
        )
        per["wheel_slip"].append(slip)
        per["wheel_skid"].append(wheel_skid)
        count = np.full(skid.shape, float(n))
        step, floor, gyro_skid = _sum_ml(
            _windows(e["heading"], n), [_windows(e["turn"], n), count, skid]
        )
        per["gyro_step"].append(step)
        per["gyro_floor"].append(floor)
        per["gyro_skid"].append(gyro_skid)
        per["lateral_slip"].append(_scale_ml(_windows(e["lateral"], n), _windows(e["ds"], n)))
    recommended = {k: float(np.exp(np.mean(np.log(np.maximum(v, 1e-30))))) for k, v in per.items()}
    rms = {k: float(np.sqrt(np.mean(e[k] ** 2))) for k in ("travel", "heading", "lateral")}
    return OdometryFit(
        windows=tuple(windows),
        per_window={k: tuple(v) for k, v in per.items()},
        recommended=recommended,
        rms=rms,
        dt=float(e["dt"]),
        runs=runs,
        steps=steps,
    )
