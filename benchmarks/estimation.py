"""State estimators on the cart-pole, one JSON object per measurement (stdout and
``benchmarks/results/estimation.jsonl``), all measured in this one process.

* ``config``: what was run (env, estimators, runs, steps, noise scales, seed) and the versions
  of MuJoCo, filterpy and NumPy.
* ``timing``: microseconds per step (``predict(u)`` + ``update(z)``) of each estimator of
  :mod:`robolab.estimation.filters` on the same readings and controls (LQR on the true state, noise
  scale 1), next to a bare ``filterpy.kalman.KalmanFilter`` (``predict(u)`` + ``update(z)``)
  on the same linear model; best of ``--repeats`` timed passes over ``--timing-runs`` runs.
* ``comparison``: per noise scale (``--noise-scales``, default 0.5, 1, 2, 4), mode (open
  loop: LQR on the true state; closed loop: LQR on the estimate) and estimator, from
  :func:`robolab.estimation.compare.compare` with ``--runs`` x ``--steps``: RMSE per state
  component, ANEES and its 95 % chi-square band, ANIS, the closed-loop fraction of runs
  balanced, and for the LMMSE its empirical / theoretical MSE.
  In closed loop the LMMSE is also run without the controls in its window
  (``use_controls: false``): with them, its window holds its own past estimates.
* ``pf_cost`` (``--only pf``): the cleaner's particle filter against the EKF and UKF on
  seed-room-a (the exact walk from the known start, ``--pf-runs`` x 400 steps): RMSE,
  ANEES and microseconds per step with 1,000 and 10,000 particles, each with the likelihood
  field and with the ray-cast likelihood, and with KLD-sampling (the default).
* ``pf_ratio`` (``--only pf``): the cart-pole's particle filter against the Kalman filter
  (the exact MMSE estimator of the linear-Gaussian model) on the comparison's runs, open
  loop: RMSE(PF) / RMSE(KF) per component and ANEES at 100, 1,000 and 10,000 particles.
* ``target``: each target with its value and whether it is met: KF and UKF ANEES inside the
  band at noise 1 (open loop); LQR + KF balances >= 95 % of the closed-loop runs at noise 1;
  the LMMSE's empirical MSE within 5 % of its theoretical value (open loop, noise 1, every
  component; its Monte Carlo standard error is given beside it), on the comparison's runs and
  on ``--lmmse-runs`` (200) runs with as many training runs.
* ``total``: the wall seconds of the whole.

The default (50 runs x 500 steps, six estimators, four noise scales, both modes) takes a few
minutes on two cores. Run: ``python benchmarks/estimation.py`` (``--help`` for the options;
``--noise-scales 1`` for the figures at the MJCF noise alone; ``--only pf`` for the particle filters,
about ten minutes).
"""

from __future__ import annotations

import argparse
import time

import filterpy
import filterpy.kalman
import gymnasium as gym
import mujoco
import numpy as np
from _record import add_arguments, record

import robolab  # noqa: F401  (registers the ids)
from robolab.estimation.compare import DEFAULT_ENV, compare
from robolab.estimation.filters import ESTIMATORS, make_estimator
from robolab.estimation.models import ENCODERS, STATE_NAMES, CartPoleModels, simulate
from robolab.sensors import SensorModel


def _emit(**measurement: object) -> None:
    record("estimation", **measurement)


def _best(run, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def timing(env_id: str, estimators: list[str], runs: int, steps: int, repeats: int, seed: int):
    env = gym.make(env_id)
    models = CartPoleModels(env)
    sensors = SensorModel(models.model, names=ENCODERS)
    traj = simulate(models, sensors, runs, steps, seed=seed)
    x0, P0 = models.initial_belief()
    # what the loops feed: Python floats for u (as simulate gives), (m,) arrays for z
    us = [[float(u) for u in traj.controls[r]] for r in range(runs)]
    zs = [[traj.readings[r, t].copy() for t in range(steps + 1)] for r in range(runs)]
    n_steps = runs * steps

    # the bare filterpy Kalman filter on the same model
    R, Q = sensors.noise_covariance(), models.process_noise(1.0)
    bare = filterpy.kalman.KalmanFilter(dim_x=4, dim_z=models.m, dim_u=1)
    bare.F, bare.B, bare.H, bare.Q, bare.R = models.A, models.B, models.H, Q, R
    u_arrays = [[np.array([u]) for u in row] for row in us]

    def run_bare() -> None:
        for r in range(runs):
            bare.x, bare.P = x0.copy(), P0.copy()
            bare.update(zs[r][0])
            z, u = zs[r], u_arrays[r]
            for t in range(1, steps + 1):
                bare.predict(u=u[t - 1])
                bare.update(z[t])

    bare_us = 1e6 * _best(run_bare, repeats) / n_steps
    _emit(
        measurement="timing",
        estimator="filterpy.KalmanFilter",
        us_per_step=round(bare_us, 2),
        steps=n_steps,
        repeats=repeats,
        note="bare filterpy predict(u) + update(z), same F, B, H, Q, R",
    )

    training = simulate(models, sensors, 100, steps, seed=seed + 1)
    for name in estimators:
        kw = {"training": training} if name == "lmmse" else {}
        est = make_estimator(name, models, sensors, **kw)

        def run_est(est=est) -> None:
            for r in range(runs):
                est.reset(x0, P0)
                est.update(zs[r][0])
                z, u = zs[r], us[r]
                predict, update = est.predict, est.update
                for t in range(1, steps + 1):
                    predict(u[t - 1])
                    update(z[t])

        us_step = 1e6 * _best(run_est, repeats) / n_steps
        _emit(
            measurement="timing",
            estimator=name,
            us_per_step=round(us_step, 2),
            vs_filterpy=round(us_step / bare_us, 2),
            steps=n_steps,
            repeats=repeats,
        )
    env.close()


def pf_cost(runs: int, seed: int) -> None:
    """The cleaner's particle filter beside the EKF and UKF (seed-room-a, the exact walk)."""
    from robolab.estimation.localization import run_localization

    cases = [("ekf", {}), ("ukf", {}), ("pf", {})]
    for n in (1_000, 10_000):
        for likelihood in ("field", "raycast"):
            cases.append(("pf", {"particles": n, "likelihood": likelihood}))
    for name, kw in cases:
        out = run_localization(
            "seed-room-a",
            steps=400,
            runs=runs,
            seed=seed,
            estimators=(name,),
            estimator_kwargs={name: kw},
        )
        r = out["estimators"][name]
        _emit(
            measurement="pf_cost",
            estimator=name,
            particles=kw.get("particles", "kld" if name == "pf" else None),
            likelihood=kw.get("likelihood", "field" if name == "pf" else None),
            runs=runs,
            steps=400,
            rmse_position_mm=round(1e3 * r["rmse_position"], 3),
            rmse_heading_mrad=round(1e3 * r["rmse_heading"], 3),
            anees=round(r["anees"], 3),
            anees_band=[round(b, 3) for b in r["anees_band"]],
            us_per_step=round(r["us_per_step"], 1),
        )


def pf_ratio(env_id: str, runs: int, steps: int, seed: int) -> None:
    """The cart-pole's particle filter against the Kalman filter on the same readings."""
    from robolab.estimation.compare import DEFAULT_BURN_IN, derived_seeds, run_estimator
    from robolab.estimation.metrics import chi2_band

    env = gym.make(env_id)
    models = CartPoleModels(env)
    sensors = SensorModel(models.model, names=ENCODERS)
    traj = simulate(models, sensors, runs, steps, seed=derived_seeds(seed)[0])
    x0, P0 = models.initial_belief()
    burn = min(DEFAULT_BURN_IN, steps // 2)
    kf = run_estimator(make_estimator("kf", models, sensors), traj, x0, P0)
    band = chi2_band(runs, models.n)
    for n in (100, 1_000, 10_000):
        est = make_estimator("pf", models, sensors, particles=n, seed=seed)
        start = time.perf_counter()
        pf = run_estimator(est, traj, x0, P0)
        seconds = time.perf_counter() - start
        ratio = pf.rmse(burn) / kf.rmse(burn)
        anees = pf.anees(burn)
        _emit(
            measurement="pf_ratio",
            particles=n,
            runs=runs,
            steps=steps,
            burn_in=burn,
            rmse_ratio={s: round(float(v), 4) for s, v in zip(STATE_NAMES, ratio, strict=True)},
            worst_ratio=round(float(ratio.max()), 4),
            anees=round(anees, 3),
            kf_anees=round(kf.anees(burn), 3),
            anees_band=[round(b, 3) for b in band],
            anees_inside=bool(band[0] <= anees <= band[1]),
            inflated=est.inflated,
            us_per_step=round(1e6 * seconds / (runs * steps), 1),
        )
    env.close()


def _rounded(d: dict[str, float | None], digits: int = 6) -> dict[str, float | None]:
    return {k: (None if v is None else float(f"{v:.{digits}g}")) for k, v in d.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default=DEFAULT_ENV)
    # the particle filter has its own part (--only pf)
    parser.add_argument("--estimators", default=",".join(e for e in ESTIMATORS if e != "pf"))
    parser.add_argument("--runs", type=int, default=50, help="Monte Carlo runs per comparison")
    parser.add_argument("--steps", type=int, default=500, help="control steps per run")
    parser.add_argument("--noise-scales", default="0.5,1,2,4")
    parser.add_argument("--timing-runs", type=int, default=10, help="runs per timed pass")
    parser.add_argument("--repeats", type=int, default=3, help="timed passes; the best is kept")
    parser.add_argument(
        "--lmmse-runs", type=int, default=200, help="runs (and training runs) of the LMMSE check"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--only", choices=("kalman", "pf"), default=None, help="one part (default both)"
    )
    parser.add_argument("--pf-runs", type=int, default=3, help="runs of the cleaner's pf_cost")
    add_arguments(parser)
    args = parser.parse_args()
    estimators = [s.strip() for s in args.estimators.split(",") if s.strip()]
    scales = [float(s) for s in args.noise_scales.split(",")]

    _emit(
        measurement="config",
        env=args.env,
        estimators=estimators,
        runs=args.runs,
        steps=args.steps,
        noise_scales=scales,
        seed=args.seed,
        mujoco=mujoco.__version__,
        filterpy=filterpy.__version__,
        numpy=np.__version__,
    )
    started = time.perf_counter()
    if args.only in (None, "pf"):
        pf_cost(args.pf_runs, args.seed)
        pf_ratio(args.env, args.runs, args.steps, args.seed)
        if args.only == "pf":
            _emit(measurement="total", seconds=round(time.perf_counter() - started, 1))
            return
    timing(args.env, estimators, args.timing_runs, args.steps, args.repeats, args.seed)

    at_one: dict[str, object] = {}
    for scale in scales:
        for mode in ("open-loop", "closed-loop"):
            res = compare(
                args.env, estimators, args.runs, args.steps, scale, mode=mode, seed=args.seed
            )
            if scale == 1.0:
                at_one[mode] = res
            results = list(res.estimators.items())
            if mode == "closed-loop" and "lmmse" in estimators:
                # the LMMSE without the controls in its window, which in closed loop are its
                # own past estimates
                alt = compare(
                    args.env,
                    ["lmmse"],
                    args.runs,
                    args.steps,
                    scale,
                    mode=mode,
                    seed=args.seed,
                    lmmse_controls=False,
                )
                results += list(alt.estimators.items())
            for name, r in results:
                d = r.to_dict(res.state_names)
                line = {
                    "measurement": "comparison",
                    "noise_scale": scale,
                    "mode": mode,
                    "estimator": name,
                    "runs": r.runs,
                    "runs_scored": r.runs_scored,
                    "burn_in": res.burn_in,
                    "rmse": _rounded(d["rmse"], 4),
                    "anees": None if d["anees"] is None else round(d["anees"], 3),
                    "anees_band": [None if b is None else round(b, 3) for b in d["anees_band"]],
                    "anees_inside": r.anees_inside,
                    "anis": None if r.anis is None else round(r.anis, 3),
                    "anis_inside": r.anis_inside,
                    "us_per_step": round(r.us_per_step, 1),
                    "balanced_fraction": r.balanced_fraction,
                }
                if name == "lmmse":
                    line["use_controls"] = d["lmmse"]["use_controls"]
                if r.lmmse is not None:
                    line["lmmse_mse_ratio"] = _rounded(d["lmmse"]["ratio"], 4)
                    line["lmmse_mse_ratio_se"] = _rounded(d["lmmse"]["ratio_se"], 2)
                _emit(**line)

    if "open-loop" in at_one:
        open_loop = at_one["open-loop"]
        for name in ("kf", "ukf"):
            if name in open_loop.estimators:
                r = open_loop.estimators[name]
                _emit(
                    measurement="target",
                    target=f"{name} ANEES inside its 95 % band at noise 1 (open loop)",
                    value=round(r.anees, 3),
                    band=[round(b, 3) for b in r.anees_band],
                    met=r.anees_inside,
                )
        if "lmmse" in open_loop.estimators:
            # the comparison's own runs, and (the Monte Carlo error of the x component is
            # 3 % at 50 runs) a larger set of runs and training runs
            big = compare(
                args.env,
                ["lmmse"],
                args.lmmse_runs,
                args.steps,
                1.0,
                seed=args.seed,
                lmmse_training_runs=args.lmmse_runs,
            )
            for label, res in (("comparison", open_loop), ("large", big)):
                lm = res.estimators["lmmse"].lmmse
                worst = float(np.max(np.abs(lm["ratio"] - 1.0)))
                _emit(
                    measurement="target",
                    target="lmmse empirical MSE within 5 % of its theoretical MSE (open loop, noise 1)",
                    runs=res.runs,
                    training_runs=lm["training_runs"],
                    components=list(res.state_names),
                    ratio=[round(float(v), 4) for v in lm["ratio"]],
                    ratio_se=[round(float(v), 4) for v in lm["ratio_se"]],
                    worst_deviation=round(worst, 4),
                    met=worst <= 0.05,
                    measured_on=label,
                )
    if "closed-loop" in at_one and "kf" in at_one["closed-loop"].estimators:
        r = at_one["closed-loop"].estimators["kf"]
        _emit(
            measurement="target",
            target="LQR + KF balances >= 95 % of the closed-loop runs at noise 1",
            value=r.balanced_fraction,
            met=r.balanced_fraction >= 0.95,
        )
    _emit(measurement="total", seconds=round(time.perf_counter() - started, 1))


if __name__ == "__main__":
    main()
