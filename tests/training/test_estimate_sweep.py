"""Estimator sweeps (training/experiments/estimate_sweep.py): the spec, the trials, resume, compare, report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from robolab.cli import build_parser, main
from robolab.training.experiments import estimate_sweep
from robolab.training.experiments.stats import compare
from robolab.training.experiments.sweep import (
    TRIAL_FILE,
    SpecError,
    expand,
    parse_spec,
    read_trials,
    run_sweep,
)

CARTPOLE = "robolab/CartPoleContinuous-v0"
# Tiny comparisons: 2 Monte Carlo runs of 30 steps, two estimators, two noise scales.
TINY = {"estimators": "kf,fd", "runs": 2, "steps": 30, "noise_scale": [0.5, 2.0]}


def write_spec(path: Path, **spec) -> Path:
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_defaults_are_robolab_estimates():
    args = build_parser().parse_args(["estimate"])
    for key, value in estimate_sweep.DEFAULTS.items():
        assert getattr(args, key) == value, key


def test_the_product_and_the_trials_words():
    spec = parse_spec(
        {
            "estimate": {"estimators": [["kf", "fd"], "ukf"], "noise_scale": [0.5, 2.0]},
            "seeds": 3,
        }
    )
    assert spec.estimate and spec.envs == [CARTPOLE] and spec.algos == ["estimate"]
    assert spec.overrides == {"estimators": ["kf,fd", "ukf"], "noise_scale": [0.5, 2.0]}
    trials = expand(spec)
    assert len(trials) == 2 * 2 * 3 and [t.seed for t in trials[:3]] == [0, 1, 2]
    assert trials[0].name.startswith("CartPoleContinuous-v0__estimate__0__")
    assert trials[0].overrides() == ["--estimators kf,fd", "--noise-scale 0.5"]
    # one list of names is one set of estimators, not an axis
    one = parse_spec({"estimate": {"estimators": ["kf", "ukf"], "lmmse_controls": False}})
    assert one.overrides["estimators"] == ["kf,ukf"] and len(expand(one)) == 1
    assert expand(one)[0].overrides() == ["--estimators kf,ukf", "--lmmse-no-controls"]


@pytest.mark.parametrize(
    "raw, words",
    [
        ({"estimate": {"noise-scale": [1.0]}}, ["no setting 'noise-scale'", "'noise_scale'"]),
        ({"estimate": {"estimator": "kf"}}, ["did you mean 'estimators'"]),
        ({"estimate": {"steps": []}}, ["estimate.steps is an empty list"]),
        ({"estimate": {"estimators": "kf,ufk"}}, ["unknown estimator 'ufk'", "'ukf'"]),
        ({"estimate": {"estimators": "kf,kf"}}, ["lists kf twice"]),
        ({"estimate": {"mode": "closed"}}, ["unknown mode 'closed'", "'closed-loop'"]),
        ({"estimate": {"runs": [10, 0]}}, ["runs must be", "got 0"]),
        ({"estimate": {"noise_scale": -1}}, ["noise_scale must be"]),
        ({"estimate": {"layout": "seed-room-a"}}, ["layout applies to robolab/Cleaner-v0 only"]),
        (
            {"estimate": {"env": "robolab/Cleaner-v0", "mode": "closed-loop"}},
            ["mode applies to the cart-pole only"],
        ),
        (
            {"estimate": {"env": "robolab/Cleaner-v0", "estimators": "dr,kf"}},
            ["unknown estimator 'kf'", "dr, ekf, ukf"],
        ),
        ({"estimate": {"env": "robolab/CartPol-v0"}}, ["did you mean 'robolab/CartPole-v0'"]),
        ({"estimate": {"env": "robolab/GridRoom-v0"}}, ["not an env robolab estimate"]),
        ({"estimate": {"env": "robolab/Cleaner-v0", "layout": "no-such-room"}}, ["layout"]),
        ({"estimate": {"runs": 2}, "env": CARTPOLE}, ["estimate and seeds only", "under estimate"]),
        ({"estimat": {"runs": 2}, "algo": "sarsa"}, ["did you mean 'estimate'"]),
        ({"estimate": {}}, ["estimate is a mapping"]),
    ],
)
def test_bad_estimator_specs_are_refused_before_anything_runs(tmp_path, raw, words):
    out = tmp_path / "out"
    with pytest.raises(SpecError) as err:
        run_sweep(parse_spec(raw), out, log=lambda m: None)
    for word in words:
        assert word in str(err.value)
    assert not out.exists()


def test_cli_refuses_a_bad_estimator_spec_with_one_line(tmp_path, capsys):
    spec = write_spec(tmp_path / "bad.yaml", estimate={"estimators": "kf,ekff"})
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robolab sweep: error:") and "did you mean 'ekf'" in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The TINY sweep x 2 seeds (4 trials) through ``robolab sweep`` on 2 workers."""
    root = tmp_path_factory.mktemp("estimate-sweep")
    spec = write_spec(root / "est.yaml", estimate=TINY, seeds=2)
    assert main(["sweep", str(spec), "--out", str(root / "sweep"), "--workers", "2"]) == 0
    return spec, root / "sweep"


@pytest.mark.slow
def test_estimator_sweep_rows_are_robolab_estimates(swept, tmp_path, capsys):
    _, out = swept
    rows = read_trials(out)
    assert [r["status"] for r in rows] == ["done"] * 4
    assert [(r["noise_scale"], r["seed"]) for r in rows] == [
        ("0.5", "0"),
        ("0.5", "1"),
        ("2.0", "0"),
        ("2.0", "1"),
    ]
    assert {r["algo"] for r in rows} == {"estimate"} and rows[0]["estimators"] == "kf,fd"
    for row in rows:
        data = json.loads((out / row["trial"] / "comparison.json").read_text())
        assert (data["runs"], data["steps"], data["seed"]) == (2, 30, int(row["seed"]))
        for name in ("kf", "fd"):
            for component, value in data["estimators"][name]["rmse"].items():
                assert float(row[f"rmse.{name}.{component}"]) == pytest.approx(value, rel=1e-12)
            assert float(row[f"anees.{name}"]) == pytest.approx(data["estimators"][name]["anees"])
        assert json.loads((out / row["trial"] / TRIAL_FILE).read_text())["status"] == "done"
    # a trial is what robolab estimate makes of the same settings
    last = rows[3]
    assert last["overrides"] == "--estimators kf,fd --runs 2 --steps 30 --noise-scale 2.0"
    argv = ["estimate", "--env", CARTPOLE, *" ".join(last["overrides"].split()).split(" ")]
    assert main([*argv, "--seed", "1", "--out", str(tmp_path / "direct"), "--json"]) == 0
    capsys.readouterr()
    direct = json.loads((tmp_path / "direct" / "comparison.json").read_text())
    swept_one = json.loads((out / last["trial"] / "comparison.json").read_text())
    for name in ("kf", "fd"):
        assert swept_one["estimators"][name]["rmse"] == direct["estimators"][name]["rmse"]


@pytest.mark.slow
def test_estimator_sweep_resumes(swept):
    spec_path, out = swept
    spec = parse_spec(yaml.safe_load(spec_path.read_text()))
    rows = read_trials(out)
    (out / rows[2]["trial"] / TRIAL_FILE).unlink()  # as if it had been interrupted
    kept = {
        r["trial"]: (out / r["trial"] / "comparison.json").stat().st_mtime_ns
        for r in rows
        if r is not rows[2]
    }
    again = run_sweep(spec, out, workers=2, log=lambda m: None)
    assert (again.kept, again.ran, again.done) == (3, 1, 4)
    for name, mtime in kept.items():
        assert (out / name / "comparison.json").stat().st_mtime_ns == mtime
    assert [r["status"] for r in read_trials(out)] == ["done"] * 4
    assert read_trials(out)[2]["rmse.kf.x"] == rows[2]["rmse.kf.x"]  # the same seed, again


@pytest.mark.slow
def test_compare_groups_an_estimator_sweep_lower_rmse_first(swept, capsys):
    _, out = swept
    # velocities: what the encoders do not measure, where the filter leads clearly
    result = compare([out], by=["noise_scale"], component="x_dot", reps=200)
    assert result.kind == "estimator" and result.lower_is_better and result.score == "rmse"
    assert sorted(result.groups) == [
        "estimator=fd, noise_scale=0.5",
        "estimator=fd, noise_scale=2.0",
        "estimator=kf, noise_scale=0.5",
        "estimator=kf, noise_scale=2.0",
    ]
    rows = read_trials(out)
    for name, g in result.groups.items():
        estimator, noise = name.replace("estimator=", "").split(", noise_scale=")
        mine = [float(r[f"rmse.{estimator}.x_dot"]) for r in rows if r["noise_scale"] == noise]
        assert g["runs"] == 2 and g["mean"] == pytest.approx(sum(mine) / 2)
        low, high = g["mean_ci"]
        assert min(mine) <= low <= g["mean"] <= high <= max(mine)
    # the Kalman filter beats finite differences at each noise scale: P(kf < fd) is 1
    by_pair = {(p["x"], p["y"]): p for p in result.improvement}
    for noise in ("0.5", "2.0"):
        p = by_pair[(f"estimator=fd, noise_scale={noise}", f"estimator=kf, noise_scale={noise}")]
        assert (p["probability"], p["low"], p["high"]) == (0.0, 0.0, 0.0)
    # through the command, with the component chosen
    assert main(["compare", str(out), "--by", "noise_scale", "--component", "theta",
                 "--reps", "200", "--plots", "aggregates"]) == 0  # fmt: skip
    table = capsys.readouterr().out
    assert table.startswith("RMSE theta;") and "P(X < Y)" in table
    assert (out / "compare_aggregates.png").is_file()


@pytest.mark.slow
def test_report_shows_an_estimator_sweep(swept, tmp_path):
    from robolab.training.experiments.report import write_report

    _, out = swept
    page = write_report(out, tmp_path / "est.html", video=False, reps=200)
    text = page.read_text()
    assert "<h2>Comparison</h2>" in text and "RMSE x" in text
    assert "<td>estimator=fd, noise_scale=0.5</td><td>2</td>" in text and "<video" not in text
    assert "Estimator sweep" in text
