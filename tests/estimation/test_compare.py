"""The Monte Carlo comparison of estimators (robolab.estimation.compare).

Figures of the small comparison below (10 runs x 150 steps, noise scale 1, burn-in 75 steps)
when these tests were written: velocity RMSE kf 0.025 m/s and 0.038 rad/s, fd 0.14 and
0.15; kf ANEES 4.0 (band 2.44 to 5.93), ANIS 2.0; LMMSE empirical / theoretical MSE 0.93 to
1.10; LQR on the KF's estimate balanced every run. The whole file runs in about 10 s.
"""

from __future__ import annotations

import csv
import json
import math

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats
from PIL import Image

import robolab  # noqa: F401  (registers the env ids)
from robolab.estimation.compare import DEFAULT_ENV, compare, derived_seeds, run_estimator
from robolab.estimation.filters import make_estimator
from robolab.estimation.metrics import chi2_band, score_estimates
from robolab.estimation.models import ENCODERS, CartPoleModels, simulate
from robolab.estimation.report import ComparisonResult
from robolab.sensors import SensorModel
from tests.estimation.conftest import REPORT_FILES

RUNS, STEPS, SEED = 10, 150, 0
N = 4


@pytest.fixture(scope="module")
def open_loop() -> ComparisonResult:
    return compare(estimators="kf,fd,lmmse", runs=RUNS, steps=STEPS, seed=SEED)


@pytest.fixture(scope="module")
def closed_loop() -> ComparisonResult:
    return compare(estimators=("kf", "fd"), runs=RUNS, steps=STEPS, seed=SEED, mode="closed-loop")


# -- the figures ------------------------------------------------------------------------------
def test_kf_beats_finite_differences_on_velocities(open_loop) -> None:
    kf, fd = open_loop.estimators["kf"], open_loop.estimators["fd"]
    assert np.all(3 * kf.rmse[2:] < fd.rmse[2:]), (kf.rmse, fd.rmse)
    assert np.all(kf.rmse[:2] < fd.rmse[:2])
    # the difference formula's velocity error: sqrt(2) sigma / dt
    np.testing.assert_allclose(fd.rmse[2:], math.sqrt(2) * 0.002 / 0.02, rtol=0.15)


def test_kf_is_consistent(open_loop) -> None:
    kf = open_loop.estimators["kf"]
    lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], RUNS * N) / RUNS
    assert kf.anees_band == pytest.approx((lo, hi))
    assert kf.anees_inside and lo <= kf.anees <= hi
    assert kf.anees == pytest.approx(N, rel=0.15)
    assert kf.anees_steps_inside > 0.85
    assert kf.anis_inside and kf.anis == pytest.approx(2.0, rel=0.15) and kf.anis_dof == 2.0
    # it claims what it achieves: sqrt(mean diag P) near the RMSE
    np.testing.assert_allclose(kf.predicted_rmse, kf.rmse, rtol=0.2)
    assert kf.us_per_step > 0 and kf.skipped == 0 and kf.diverged_runs == 0


def test_open_loop_matches_run_estimator_on_the_same_trajectories(open_loop) -> None:
    """Every estimator is scored on one set of trajectories: simulate's with the derived
    seed, as run_estimator scores them."""
    env = gym.make(DEFAULT_ENV)
    models = CartPoleModels(env)
    sensors = SensorModel(models.model, names=ENCODERS)
    traj = simulate(models, sensors, RUNS, STEPS, seed=derived_seeds(SEED)[0])
    run = run_estimator(make_estimator("kf", models, sensors), traj, *models.initial_belief())
    kf = open_loop.estimators["kf"]
    burn = open_loop.burn_in
    assert burn == 75  # min(100, steps // 2)
    np.testing.assert_allclose(kf.rmse, run.rmse(burn), rtol=1e-12)
    assert kf.anees == pytest.approx(run.anees(burn), rel=1e-12)
    np.testing.assert_allclose(kf.example_truth, traj.states[0])
    for r in open_loop.estimators.values():
        np.testing.assert_array_equal(r.example_truth, traj.states[0])


def test_lmmse_theoretical_and_empirical_mse(open_loop) -> None:
    lm = open_loop.estimators["lmmse"]
    info = lm.lmmse
    assert info["k"] == 10 and info["training_runs"] == 100
    assert info["training_loop"] == "LQR on the true state"
    np.testing.assert_allclose(info["ratio"], info["empirical_mse"] / info["theoretical_mse"])
    # within three Monte Carlo standard errors of 1, and within 25 % at this size
    assert np.all(np.abs(info["ratio"] - 1) < 3 * info["ratio_se"] + 0.02), info
    np.testing.assert_allclose(info["ratio"], 1.0, atol=0.25)
    assert lm.anis is None  # no innovation
    assert any("lmmse was trained" in n and "open loop" in n for n in open_loop.notes)


def test_closed_loop_lqr_on_the_kalman_filter_balances(closed_loop) -> None:
    kf = closed_loop.estimators["kf"]
    assert kf.balanced_fraction == 1.0 and kf.balanced_runs == RUNS
    assert kf.runs_scored == RUNS and kf.anees_inside
    assert closed_loop.to_dict()["controller"] == "LQR on the estimate"
    # the same noise draws as the open loop: a Kalman filter's error does not depend on u
    assert kf.rmse[2] < 0.04


def test_closed_loop_detects_falls_and_scores_only_balanced_runs() -> None:
    """Started up to 0.3 rad (17 deg) from upright, beyond the 12 deg limit: runs fail."""
    res = compare(
        estimators="kf", runs=6, steps=40, seed=1, mode="closed-loop", reset_noise=0.3, burn_in=5
    )
    kf = res.estimators["kf"]
    assert 0 <= kf.balanced_fraction < 1
    assert kf.runs_scored == kf.balanced_runs < 6
    # the start states are simulate's: uniform on [-0.3, 0.3] per state variable
    env = gym.make(DEFAULT_ENV)
    models = CartPoleModels(env)
    kf_obs = make_estimator("kf", models, SensorModel(models.model, names=ENCODERS))
    traj = simulate(
        models,
        SensorModel(models.model, names=ENCODERS),
        6,
        40,
        reset_noise=0.3,
        observer=kf_obs,
        seed=derived_seeds(1)[0],
    )
    ok = np.all(np.abs(traj.states[:, :, 1]) <= math.radians(12.0), axis=1) & np.all(
        np.abs(traj.states[:, :, 0]) <= 2.4, axis=1
    )
    assert kf.balanced_runs == int(ok.sum())


# -- scoring on synthetic data ----------------------------------------------------------------
def test_score_estimates_passes_consistent_errors_and_fails_scaled_ones() -> None:
    rng = np.random.default_rng(0)
    R, T1 = 20, 200
    L = np.array([[1.0, 0, 0, 0], [0.3, 2.0, 0, 0], [0.0, 0.5, 0.1, 0], [0.2, 0, 0, 3.0]])
    P = np.broadcast_to(L @ L.T, (R, T1, N, N)).copy()
    e = rng.standard_normal((R, T1, N)) @ L.T  # e ~ N(0, P)
    truth = np.zeros((R, T1, N))
    nis = rng.chisquare(2, size=(R, T1))
    dof = np.full((R, T1), 2.0)
    kw = dict(burn_in=10, seconds=0.01, skipped=0, skipped_updates=0, diverged=np.zeros(R, bool))
    good = score_estimates("good", truth, truth - e, P, nis, dof, **kw)
    assert good.anees_inside and good.anees == pytest.approx(N, rel=0.05)
    assert good.anis_inside and good.anis_dof == 2.0
    np.testing.assert_allclose(good.rmse, np.sqrt(np.diag(L @ L.T)), rtol=0.1)
    assert good.us_per_step == pytest.approx(1e6 * 0.01 / (R * (T1 - 1)))
    bad = score_estimates("bad", truth, truth - 1.5 * e, P, 2 * nis, dof, **kw)
    assert not bad.anees_inside and bad.anees == pytest.approx(2.25 * N, rel=0.05)
    assert not bad.anis_inside
    # a diverged run is left out of the scores (and counted)
    x_hat = truth - e
    x_hat[3] = np.nan
    div = np.zeros(R, bool)
    div[3] = True
    part = score_estimates("part", truth, x_hat, P, nis, dof, **{**kw, "diverged": div})
    assert part.runs_scored == R - 1 and part.diverged_runs == 1
    assert part.anees_band == chi2_band(R - 1, N) and math.isfinite(part.anees)


def test_chi2_band() -> None:
    lo, hi = chi2_band(50, 4)
    assert (lo, hi) == pytest.approx(tuple(scipy.stats.chi2.ppf([0.025, 0.975], 200) / 50))
    assert lo < 4 < hi


# -- output -----------------------------------------------------------------------------------
def test_table_names_every_estimator(open_loop, closed_loop) -> None:
    text = open_loop.table()
    for name in ("kf", "fd", "lmmse"):
        assert any(line.startswith(name + " ") for line in text.splitlines()), name
    assert "open-loop" in text and "ANEES" in text and "us/step" in text
    header = next(line for line in text.splitlines() if line.startswith("estimator"))
    rows = [line for line in text.splitlines() if line.split(" ")[0] in ("kf", "fd", "lmmse")]
    assert all(len(row) == len(header) for row in rows[:3])  # fixed width
    assert "balanced" in closed_loop.table() and "balanced" not in header


def test_to_dict_is_json(open_loop) -> None:
    d = json.loads(json.dumps(open_loop.to_dict(), allow_nan=False))
    assert d["mode"] == "open-loop" and d["runs"] == RUNS and d["steps"] == STEPS
    assert set(d["estimators"]) == {"kf", "fd", "lmmse"}
    kf = d["estimators"]["kf"]
    assert set(kf["rmse"]) == {"x", "theta", "x_dot", "theta_dot"}
    assert kf["anees_inside"] is True and len(kf["anees_band"]) == 2
    assert d["estimators"]["lmmse"]["anis"] is None
    assert "timeseries" not in d
    ts = open_loop.to_dict(timeseries=True)["timeseries"]["kf"]
    assert len(ts["rmse"]) == STEPS + 1 and len(ts["anees"]) == STEPS + 1


def test_write_makes_files_that_parse(open_loop, tmp_path) -> None:
    paths = open_loop.write(tmp_path / "out")
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == sorted(REPORT_FILES)  # no temporary files left
    assert {p.name for p in paths.values()} == set(REPORT_FILES)

    data = json.loads((out / "comparison.json").read_text())
    assert data["estimators"]["kf"]["anees"] == pytest.approx(open_loop.estimators["kf"].anees)
    assert len(data["timeseries"]["fd"]["anees"]) == STEPS + 1

    with open(out / "comparison.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert set(rows[0]) == {"estimator", "metric", "component", "value"}
    got = {(r["estimator"], r["metric"], r["component"]): r["value"] for r in rows}
    assert float(got[("kf", "rmse", "x_dot")]) == pytest.approx(open_loop.estimators["kf"].rmse[2])
    assert float(got[("fd", "anees", "")]) == pytest.approx(open_loop.estimators["fd"].anees)
    assert got[("lmmse", "anis", "")] == ""
    assert ("lmmse", "lmmse_theoretical_mse", "theta") in got

    with open(out / "timeseries.csv", newline="") as f:
        ts = list(csv.DictReader(f))
    assert len(ts) == 3 * (STEPS + 1)
    kf_rows = [r for r in ts if r["estimator"] == "kf"]
    assert [int(r["t"]) for r in kf_rows] == list(range(STEPS + 1))
    np.testing.assert_allclose(
        [float(r["rmse_theta_dot"]) for r in kf_rows], open_loop.estimators["kf"].rmse_t[:, 3]
    )

    for name in ("estimates.png", "rmse_vs_time.png", "anees_vs_time.png"):
        with Image.open(out / name) as im:
            im.verify()
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size[0] > 500 and im.size[1] > 300
    # writing again replaces the files in place
    open_loop.write(out, plot=["fd"])
    assert sorted(p.name for p in out.iterdir()) == sorted(REPORT_FILES)
    with pytest.raises(ValueError, match="plot must name estimators"):
        open_loop.write(out, plot=["ukf"])
    # a file where the directory goes is named, not FileExistsError's [Errno 17]
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(ValueError, match="a_file is a file, not a directory"):
        open_loop.write(tmp_path / "a_file")


def test_progress_goes_to_the_callback_not_stdout(capsys) -> None:
    messages: list[str] = []
    compare(estimators="fd", runs=2, steps=10, progress=messages.append)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert messages and all(isinstance(m, str) for m in messages)
    assert any("fd" in m for m in messages)


def test_seeded_runs_repeat() -> None:
    a = compare(estimators="kf", runs=2, steps=20, seed=5)
    b = compare(estimators="kf", runs=2, steps=20, seed=5)
    c = compare(estimators="kf", runs=2, steps=20, seed=6)
    np.testing.assert_array_equal(a.estimators["kf"].rmse_t, b.estimators["kf"].rmse_t)
    assert not np.array_equal(a.estimators["kf"].rmse_t, c.estimators["kf"].rmse_t)


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"estimators": "kf,particle"},
            r"unknown estimator.*'particle'.*fd, kf, sskf, ekf, ukf, lmmse",
        ),
        ({"estimators": ["kf", "kf"]}, "more than once"),
        ({"estimators": ""}, "no estimators"),
        ({"runs": 0}, "runs must be an integer >= 1"),
        ({"steps": 0}, "steps must be an integer >= 1"),
        ({"runs": 2.5}, "runs must be an integer"),
        ({"noise_scale": 0.0}, "noise_scale must be a number > 0"),
        ({"noise_scale": -1.0}, "noise_scale must be a number > 0"),
        ({"noise_scale": float("nan")}, "noise_scale"),
        ({"mode": "closed"}, "unknown mode 'closed'.*open-loop, closed-loop"),
        ({"env_id": "robolab/Cleaner-v0"}, "not a cart-pole.*robolab/CartPoleContinuous-v0"),
        ({"env_id": "robolab/Nope-v0"}, "unknown env.*robolab/CartPole-v0"),
        ({"burn_in": 10}, r"burn_in must be an integer in \[0, steps\)"),
        ({"dropout": 1.0}, "dropout"),
        ({"lmmse_k": 0}, "lmmse_k"),
    ],
)
def test_bad_inputs(kwargs, message) -> None:
    args = {"estimators": "kf", "runs": 1, "steps": 5, **kwargs}
    with pytest.raises(ValueError, match=message):
        compare(**args)
