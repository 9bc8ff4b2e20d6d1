"""robolab compare (training/experiments/stats.py): rliable's intervals on hand-written runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robolab.cli import main
from robolab.training.experiments import stats
from robolab.training.experiments.stats import CURVE_REPS, POI_REPS, compare

rliable_metrics = pytest.importorskip("rliable.metrics", reason="pip install rliable")
from rliable import library  # noqa: E402

from .evaluated_runs import LEVELS, write_run  # noqa: E402


@pytest.fixture
def calls(monkeypatch) -> dict[str, int]:
    """How often the IQM and P(X > Y) score a resample (they still compute)."""
    calls = {"iqm": 0, "poi": 0}
    real_iqm, real_poi = stats.iqm, stats.probability_of_improvement

    def counted_iqm(scores):
        calls["iqm"] += 1
        return real_iqm(scores)

    def counted_poi(x, y):
        calls["poi"] += 1
        return real_poi(x, y)

    monkeypatch.setattr(stats, "iqm", counted_iqm)
    monkeypatch.setattr(stats, "probability_of_improvement", counted_poi)
    return calls


def test_iqm_and_probability_of_improvement_are_rliables_numbers():
    # compare scores each resample with NumPy forms of rliable's aggregate_iqm and
    # probability_of_improvement (rliable's call scipy at ~1 ms a call): the same numbers,
    # on ties, uneven run counts, several tasks and the sizes where the trim cut rounds
    rng = np.random.default_rng(3)
    for trial in range(300):
        runs_x, runs_y, tasks = rng.integers(1, 13), rng.integers(1, 13), rng.integers(1, 4)
        x = rng.integers(0, 6, (runs_x, tasks)).astype(float) * (1.0 if trial % 2 else 97.3)
        y = (
            rng.normal(2.5, 2.0, (runs_y, tasks))
            if trial % 3 == 0
            else rng.integers(0, 6, (runs_y, tasks)).astype(float)
        )
        assert stats.iqm(x) == pytest.approx(rliable_metrics.aggregate_iqm(x), rel=1e-12, abs=1e-12)
        assert stats.probability_of_improvement(x, y) == pytest.approx(
            rliable_metrics.probability_of_improvement(x, y), abs=1e-12
        )
    same = rng.normal(size=(7, 2))
    assert stats.probability_of_improvement(same, same.copy()) == 0.5
    # the learning curves' per-point IQM is the same IQM at each point
    curves = rng.normal(size=(10, 1, 8))
    np.testing.assert_allclose(
        stats._iqm_columns(curves),
        [rliable_metrics.aggregate_iqm(curves[..., k]) for k in range(8)],
        rtol=1e-12,
    )


def test_every_resample_is_scored(sweep, calls):
    root, _ = sweep
    compare([root], reps=100, curves=False)
    # 3 groups x (100 resamples + the point estimate + arch's first call); 3 pairs likewise
    assert calls == {"iqm": 3 * 102, "poi": 3 * 102}


def test_probability_of_improvement_takes_its_own_resamples(sweep, calls):
    root, _ = sweep
    result = compare([root], reps=POI_REPS + 100, curves=False)
    # poi_reps defaults to min(reps, POI_REPS)
    assert calls == {"iqm": 3 * (POI_REPS + 102), "poi": 3 * (POI_REPS + 2)}
    assert (result.reps, result.poi_reps) == (POI_REPS + 100, POI_REPS)
    calls.update(iqm=0, poi=0)
    result = compare([root], reps=150, poi_reps=120, curves=False)
    assert calls == {"iqm": 3 * 152, "poi": 3 * 122}
    saved = result.to_dict()
    assert (saved["reps"], saved["poi_reps"]) == (150, 120)
    assert "[95 % interval, 120 resamples]" in result.table()
    with pytest.raises(ValueError, match="poi_reps must be"):
        compare([root], reps=150, poi_reps=10)


def test_learning_curves_have_a_band_at_every_evaluation(sweep):
    root, _ = sweep
    result = compare([root], reps=100)
    assert result.curve_reps == min(100, CURVE_REPS)
    for curve in result.curves.values():
        assert len(curve["timesteps"]) == 8
        assert all(
            lo <= m <= hi
            for lo, m, hi in zip(curve["low"], curve["iqm"], curve["high"], strict=True)
        )
        assert curve["high"][-1] > curve["low"][-1]


def test_intervals_are_rliables_on_the_same_numbers(sweep):
    root, finals = sweep
    state = np.random.get_state()
    result = compare([root], reps=100, seed=7)
    # compare leaves NumPy's global generator as it was
    assert np.array_equal(np.random.get_state()[1], state[1])

    score_dict = {f"CartPole-v0 {a}": np.array(v)[:, None] for a, v in sorted(finals.items())}

    def aggregates(x):
        return np.array(
            [
                rliable_metrics.aggregate_iqm(x),
                rliable_metrics.aggregate_mean(x),
                rliable_metrics.aggregate_median(x),
                rliable_metrics.aggregate_optimality_gap(x, 475.0),
            ]
        )

    np.random.seed(7)  # rliable's bootstrap draws from the global generator
    points, intervals = library.get_interval_estimates(score_dict, aggregates, reps=100)
    names = list(score_dict)
    pairs = {
        f"{x}|{y}": [score_dict[x], score_dict[y]]
        for i, x in enumerate(names)
        for y in names[i + 1 :]
    }
    p_points, p_intervals = library.get_interval_estimates(
        pairs, rliable_metrics.probability_of_improvement, reps=100
    )
    assert list(result.groups) == names
    for name in names:
        g = result.groups[name]
        got = [g[k] for k in ("iqm", "mean", "median", "optimality_gap")]
        np.testing.assert_allclose(got, points[name], rtol=1e-12)
        ci = np.array([g[f"{k}_ci"] for k in ("iqm", "mean", "median", "optimality_gap")]).T
        np.testing.assert_allclose(ci, intervals[name], rtol=1e-12)
        assert g["runs"] == 10
    assert len(result.improvement) == 3
    for p in result.improvement:
        key = f"{p['x']}|{p['y']}"
        assert p["probability"] == pytest.approx(p_points[key], abs=1e-12)
        assert [p["low"], p["high"]] == pytest.approx(np.ravel(p_intervals[key]), abs=1e-12)
    # the levels 450 > 400 > 300 come out in order, with the intervals around them
    iqms = {a: result.groups[f"CartPole-v0 {a}"]["iqm"] for a in LEVELS}
    assert iqms["expected-sarsa"] > iqms["q-learning"] > iqms["sarsa"]
    low, high = result.groups["CartPole-v0 sarsa"]["iqm_ci"]
    assert low < iqms["sarsa"] < high and high < 400


def test_steps_to_target_and_reached_fraction(tmp_path):
    # seed s first reaches 475 at evaluation s + 2 (timesteps 1000 * (s + 2)); seed 4 never
    for seed in range(5):
        curve = [100.0] * 6
        if seed < 4:
            curve[seed + 1] = 480.0
        write_run(tmp_path, "q-learning", seed, curve)
    group = compare([tmp_path], reps=100).groups["CartPole-v0 q-learning"]
    reach = group["to_target"]
    assert reach["reached"] == 4 and reach["fraction"] == pytest.approx(0.8)
    assert reach["timesteps"]["median"] == pytest.approx(3500.0)
    assert (reach["timesteps"]["min"], reach["timesteps"]["max"]) == (2000.0, 5000.0)
    assert reach["episodes"]["median"] == pytest.approx(87.5)
    assert group["mean"] == pytest.approx(100.0)  # the final evaluation, not the best
    best_result = compare([tmp_path], reps=100, which="best")
    best = best_result.groups["CartPole-v0 q-learning"]
    assert best["mean"] == pytest.approx((4 * 480 + 100) / 5)
    # the table and compare.json say which evaluation scored the runs
    assert best_result.table().startswith("best evaluation return;")
    assert best_result.to_dict()["which"] == "best"
    assert compare([tmp_path], reps=100).table().startswith("final evaluation return;")


def test_group_by_a_setting_and_did_you_mean(sweep):
    root, _ = sweep
    result = compare([root], by=["alpha"], reps=100)
    assert sorted(result.groups) == ["alpha=0.1", "alpha=0.2", "alpha=0.30000000000000004"]
    with pytest.raises(ValueError, match="did you mean 'alpha'"):
        compare([root], by=["alpah"], reps=100)


def test_trials_csv_adds_settings_and_drops_unfinished(tmp_path):
    runs = [write_run(tmp_path, "sarsa", s, [100.0 + 10 * s]) for s in range(4)]
    rows = ["index,trial,status,env_kwargs.layout"] + [
        f"{i},{r.name},{'failed' if i == 3 else 'done'},{'a' if i < 2 else 'b'}"
        for i, r in enumerate(runs)
    ]
    (tmp_path / "trials.csv").write_text("\n".join(rows) + "\n")
    result = compare([tmp_path], by=["env_kwargs.layout"], reps=100)
    groups = {k: g["runs"] for k, g in result.groups.items()}
    assert groups == {"env_kwargs.layout=a": 2, "env_kwargs.layout=b": 1}
    assert result.groups["env_kwargs.layout=b"]["mean"] == pytest.approx(120.0)


def test_estimator_comparisons_lower_rmse_is_the_improvement(tmp_path):
    rng = np.random.default_rng(2)
    for seed in range(6):
        folder = tmp_path / f"estimate-{seed}"
        folder.mkdir()
        estimators = {
            name: {"rmse": {"x": level + rng.normal(0, 0.01), "theta": 1.0}}
            for name, level in (("kf", 0.05), ("fd", 0.2))
        }
        data = {"env": "robolab/CartPoleContinuous-v0", "seed": seed, "state_names": ["x", "theta"]}
        (folder / "comparison.json").write_text(json.dumps(data | {"estimators": estimators}))
    result = compare([tmp_path], reps=100)
    assert result.kind == "estimator" and result.lower_is_better
    assert result.groups["fd"]["runs"] == 6
    assert result.groups["kf"]["iqm"] == pytest.approx(0.05, abs=0.02)
    (p,) = result.improvement
    assert (p["x"], p["y"], p["probability"]) == ("fd", "kf", 0.0)
    with pytest.raises(ValueError, match="components are x, theta"):
        compare([tmp_path], component="v", reps=100)


def test_cli_compare_writes_files_and_one_json_object(sweep, capsys):
    root, _ = sweep
    assert main(["compare", str(root), "--reps", "100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["files"]) == {"json", "csv", "aggregates", "profiles", "curves"}
    for path in out["files"].values():
        assert (root / path.split("/")[-1]).stat().st_size > 100
    csv_lines = (root / "compare.csv").read_text().splitlines()
    assert len(csv_lines) == 4 and csv_lines[0].startswith("group,runs,tasks,iqm,iqm_low")
    assert json.loads((root / "compare.json").read_text())["groups"].keys() == out["groups"].keys()
    curve = out["curves"]["CartPole-v0 sarsa"]
    assert len(curve["timesteps"]) == 8 and all(
        lo <= m <= hi for lo, m, hi in zip(curve["low"], curve["iqm"], curve["high"], strict=True)
    )
    assert main(["compare", str(root), "--reps", "100", "--out", str(root / "c")]) == 0
    table = capsys.readouterr().out
    assert "CartPole-v0 expected-sarsa    10" in table and "P(X > Y)" in table


def test_cli_compare_writes_only_the_plots_asked_for(sweep, tmp_path, capsys):
    root, _ = sweep
    out = tmp_path / "c"
    argv = ["compare", str(root), "--reps", "100", "--out", str(out), "--json"]
    assert main([*argv, "--plots", "aggregates"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["files"]) == {"json", "csv", "aggregates"}
    assert all(c is None for c in result["curves"].values())  # their bootstrap was skipped
    assert sorted(p.name for p in out.iterdir()) == [
        "compare.csv",
        "compare.json",
        "compare_aggregates.png",
    ]
    assert main([*argv, "--plots", "none"]) == 0
    assert set(json.loads(capsys.readouterr().out)["files"]) == {"json", "csv"}
    assert main([*argv, "--plots", "aggregates,curvs"]) == 2
    err = capsys.readouterr().err
    assert "unknown plot 'curvs'" in err and "did you mean 'curves'" in err


def test_cli_compare_bad_input_is_one_line(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "missing")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert main(["compare", str(tmp_path)]) == 2
    assert "found no evaluated runs" in capsys.readouterr().err


def test_rliable_comes_without_archs_volatility_models_and_arch_stays_whole():
    # compare imports rliable (its bootstrap is arch.bootstrap) without arch's __init__ and
    # the statsmodels it pulls in; the package still answers every name once asked
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from robolab.training.experiments.stats import _library\n"
        "_library()\n"
        "print(any(m.startswith('statsmodels') for m in sys.modules))\n"
        "import arch\n"
        "from arch import arch_model\n"
        "print(callable(arch_model), bool(arch.__version__))\n"
        "try:\n"
        "    arch.no_such_name\n"
        "except AttributeError:\n"
        "    print('AttributeError')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert done.stdout.split("\n")[:3] == ["False", "True True", "AttributeError"]


def test_reps_are_bounded_by_memory_and_the_error_gives_the_largest(sweep, monkeypatch, capsys):
    from robolab import checks

    root, _ = sweep
    argv = ["compare", str(root), "--plots", "none"]
    # a trillion resamples: refused before anything is allocated (rliable keeps them all)
    assert main([*argv, "--reps", str(10**12)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robolab compare: error: reps must be an integer from 100 to ")
    assert "72 bytes a resample: 1000000000000 would need 65.5 TiB" in err and "of memory" in err
    assert main([*argv, "--poi-reps", str(10**12)]) == 2
    assert "poi_reps must be an integer from 100 to" in capsys.readouterr().err
    for value in ("0", "-5", "99"):
        for flag in ("--reps", "--poi-reps"):
            assert main([*argv, flag, value]) == 2
            assert "_reps must be" in capsys.readouterr().err.replace("reps must", "_reps must")
    # the bound is the memory over the real arrays: 72 bytes a resample plus 4 copies of a
    # group's 10 scores
    monkeypatch.setattr(checks, "memory_limit", lambda: 100_000)
    largest = (100_000 - 4 * 8 * 10) // 72
    with pytest.raises(ValueError, match=f"from 100 to {largest}, got {largest + 1} "):
        compare([root], reps=largest + 1, curves=False, profiles=False)
    assert compare([root], reps=largest, curves=False, profiles=False).reps == largest


def test_the_memory_bound_is_what_rliable_holds():
    # tracemalloc's peak of rliable's get_interval_estimates grows by bootstrap_bytes a resample
    import tracemalloc

    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(10, 2)), rng.normal(size=(8, 2))
    stats._library()
    for func, count, data in (
        (stats.aggregate_func(475.0), 4, {"a": x}),
        (stats.probability_of_improvement, 1, {"a|b": [x, y]}),
    ):
        library.get_interval_estimates(data, func, reps=100)  # imports and caches, untraced
        peaks = []
        for reps in (1000, 3000):
            tracemalloc.start()
            library.get_interval_estimates(data, func, reps=reps)
            peaks.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
        per_resample = (peaks[1] - peaks[0]) / 2000
        assert per_resample == pytest.approx(stats.bootstrap_bytes(1, count), rel=0.1)
        assert peaks[1] >= stats.bootstrap_bytes(3000, count)


def test_a_long_bootstrap_reports_its_progress(sweep, monkeypatch):
    root, _ = sweep
    heard: list[str] = []
    monkeypatch.setattr(stats, "PROGRESS_SECONDS", 0.0)  # every resample
    compare([root], reps=100, curves=False, profiles=False, progress=heard.append)
    aggregates = [m for m in heard if m.startswith("bootstrap of the aggregates: ")]
    assert len(aggregates) == 3 * 102  # 3 groups x (100 resamples + 2 point estimates)
    assert aggregates[-1].startswith("bootstrap of the aggregates: 306 of 306 resamples (100 %")
    assert sum(m.startswith("bootstrap of P(X > Y): ") for m in heard) == 3 * 102
