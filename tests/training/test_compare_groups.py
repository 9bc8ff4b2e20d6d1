"""robolab compare's groups (training/experiments/compare_groups.py): never two envs' raw scores in one
group; envs pooled only on scores normalised per env, as rliable's tasks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robolab.cli import main
from robolab.training.experiments.stats import compare

rliable_metrics = pytest.importorskip("rliable.metrics", reason="pip install rliable")
from rliable import library  # noqa: E402

from .evaluated_runs import write_run  # noqa: E402

CARTPOLE = {"q-learning": [96.0, 104.0, 110.0], "sarsa": [60.0, 70.0, 90.0]}
GRID = {"q-learning": [0.15, 0.17, 0.2], "sarsa": [0.1, 0.12, 0.16]}


@pytest.fixture
def two_envs(tmp_path):
    """Three seeds of two algorithms on the cart-pole (returns ~100) and the grid room
    (returns ~0.15)."""
    for algo in CARTPOLE:
        for seed in range(3):
            write_run(tmp_path, algo, seed, [10.0, CARTPOLE[algo][seed]])
            write_run(tmp_path, algo, seed, [0.0, GRID[algo][seed]], env="robolab/GridRoom-v0")
    return tmp_path


def test_by_algo_over_two_envs_keeps_the_envs_apart(two_envs, capsys):
    argv = ["compare", str(two_envs), "--by", "algo", "--reps", "100", "--plots", "none"]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["split_by_env"] and sorted(out["groups"]) == [
        "env=CartPole-v0, algo=q-learning",
        "env=CartPole-v0, algo=sarsa",
        "env=GridRoom-v0, algo=q-learning",
        "env=GridRoom-v0, algo=sarsa",
    ]
    for name, g in out["groups"].items():
        levels = (CARTPOLE if "CartPole" in name else GRID)[name.split("algo=")[1]]
        assert g["runs"] == 3 and g["tasks"] == [g["trials"][0]["task"]]
        assert g["mean"] == pytest.approx(np.mean(levels))
    # P(X > Y) only between groups of the same env
    pairs = {
        (p["x"].split(",")[0], p["y"].split(",")[0]) for p in out["probability_of_improvement"]
    }
    assert pairs == {("env=CartPole-v0", "env=CartPole-v0"), ("env=GridRoom-v0", "env=GridRoom-v0")}
    assert main(argv) == 0
    assert "grouped by env too" in capsys.readouterr().out


def test_normalised_scores_pool_the_envs_as_rliables_tasks(two_envs, capsys):
    result = compare([two_envs], reps=100, seed=3, normalize="min-max", curves=False)
    assert not result.split_by_env and sorted(result.groups) == ["q-learning", "sarsa"]
    ranges = result.normalization["ranges"]
    assert ranges["robolab/CartPole-v0"] == {"low": 60.0, "high": 110.0, "from": "runs"}
    assert ranges["robolab/GridRoom-v0"] == {"low": 0.1, "high": 0.2, "from": "runs"}

    def scaled(levels, low, high):
        return (np.array(levels) - low) / (high - low)

    score_dict = {
        algo: np.stack([scaled(CARTPOLE[algo], 60, 110), scaled(GRID[algo], 0.1, 0.2)], axis=1)
        for algo in ("q-learning", "sarsa")
    }
    np.random.seed(3)
    points, intervals = library.get_interval_estimates(
        score_dict,
        lambda x: np.array([rliable_metrics.aggregate_iqm(x), rliable_metrics.aggregate_mean(x)]),
        reps=100,
    )
    for algo, g in result.groups.items():
        # every run counted: 3 seeds x 2 envs
        assert (g["runs"], g["found"], g["tasks"]) == (6, 6, sorted(ranges))
        np.testing.assert_allclose([g["iqm"], g["mean"]], points[algo], rtol=1e-12)
        np.testing.assert_allclose(
            [g["iqm_ci"], g["mean_ci"]], intervals[algo].T, rtol=1e-12, atol=1e-12
        )
        raw = {t["path"]: t["raw_score"] for t in g["trials"]}
        assert sorted(raw.values()) == sorted(CARTPOLE[algo] + GRID[algo])
    (p,) = result.improvement
    assert p["probability"] == pytest.approx(
        rliable_metrics.probability_of_improvement(score_dict["q-learning"], score_dict["sarsa"])
    )
    # the normalisation is named in the table, compare.json and compare.csv
    table = result.table()
    assert table.startswith("final evaluation return, min-max normalised per env;")
    assert "CartPole-v0 60 to 110" in table and "GridRoom-v0 0.1 to 0.2" in table
    files = result.write(two_envs / "out")
    assert json.loads(files["json"].read_text())["normalization"]["method"] == "min-max"
    head, *rows = files["csv"].read_text().splitlines()
    assert all(row.split(",")[head.split(",").index("normalization")] == "min-max" for row in rows)


def test_a_target_is_on_the_normalised_scale(two_envs):
    assert compare([two_envs], reps=100, normalize="min-max", curves=False).target is None
    result = compare([two_envs], reps=100, normalize="min-max", target=0.45, curves=False)
    g = result.groups["q-learning"]
    # q-learning's normalised scores: (0.72, 0.88, 1) and (0.5, 0.7, 1); all reach 0.45
    assert g["to_target"]["reached"] == 6 and g["optimality_gap"] == pytest.approx(0.0)


def test_an_env_whose_runs_all_score_the_same_needs_its_range(tmp_path, capsys):
    for seed in range(2):
        write_run(tmp_path, "q-learning", seed, [500.0])
        write_run(tmp_path, "q-learning", seed, [0.1 + seed / 10], env="robolab/GridRoom-v0")
    argv = ["compare", str(tmp_path), "--reps", "100", "--plots", "none", "--normalize", "min-max"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "its 2 runs all score 500" in err and "--normalize-range CartPole-v0=LOW:HIGH" in err
    assert main([*argv, "--normalize-range", "CartPole-v0=0:500", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cartpole = out["normalization"]["ranges"]["robolab/CartPole-v0"]
    assert cartpole == {"low": 0.0, "high": 500.0, "from": "given"}
    assert sorted(t["score"] for t in out["groups"]["q-learning"]["trials"]) == [0, 1, 1, 1]


@pytest.mark.parametrize(
    "words, error",
    [
        (["--normalize-range", "CartPole-v0=0:500"], "--normalize-range needs --normalize"),
        (["--normalize", "min-max", "--normalize-range", "CartPole-v0=0"], "give ENV=LOW:HIGH"),
        (["--normalize", "min-max", "--normalize-range", "Pong-v5=0:21"], "no compared run is"),
        (["--normalize", "min-max", "--normalize-range", "CartPole-v0=5:5"], "HIGH > LOW"),
    ],
)
def test_bad_normalisation_words_are_one_line(two_envs, capsys, words, error):
    assert main(["compare", str(two_envs), "--reps", "100", "--plots", "none", *words]) == 2
    err = capsys.readouterr().err
    assert error in err and err.count("\n") == 1


def test_a_normalised_group_needs_as_many_runs_of_each_env(two_envs, capsys):
    write_run(two_envs, "sarsa", 7, [10.0, 80.0])  # a fourth cart-pole seed of sarsa
    argv = ["compare", str(two_envs), "--reps", "100", "--plots", "none", "--normalize", "min-max"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "group 'sarsa' has 4 of CartPole-v0, 3 of GridRoom-v0" in err and "--skip-bad" in err
    assert main([*argv, "--skip-bad", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["groups"]["sarsa"]["runs"], out["groups"]["sarsa"]["found"]) == (6, 7)
    (item,) = out["left_out"]
    assert (
        item["path"].endswith("CartPole-v0__sarsa__7__x") and "beyond the 3 runs" in item["reason"]
    )


def test_a_run_left_out_is_counted_in_its_own_envs_group(tmp_path, capsys):
    # --by algo: the cart-pole runs scored, the grid room's one run damaged; its env is known
    # from its config, so it counts in a group of its own env, not in the cart-pole's
    for seed in range(3):
        write_run(tmp_path, "q-learning", seed, [100.0 + seed])
    run = write_run(tmp_path, "q-learning", 0, [0.1], env="robolab/GridRoom-v0")
    (run / "eval.csv").write_text("episode,timesteps,mean_return\n")
    argv = ["compare", str(tmp_path), "--by", "algo", "--reps", "100", "--plots", "none"]
    assert main([*argv, "--skip-bad", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["found"] == {
        "env=CartPole-v0, algo=q-learning": 3,
        "env=GridRoom-v0, algo=q-learning": 1,
    }
    assert list(out["groups"]) == ["env=CartPole-v0, algo=q-learning"]
    assert main([*argv, "--skip-bad"]) == 0
    table = capsys.readouterr().out
    assert "env=GridRoom-v0, algo=q-learning     0      1" in table
