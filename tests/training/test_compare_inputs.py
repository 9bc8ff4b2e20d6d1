"""robolab compare reads every run strictly (training/experiments/compare_inputs.py): a run that cannot be
scored is an error naming its file and line, or with --skip-bad a warning listing it, never
a silent omission or a misread score."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from robolab.cli import main
from robolab.training import runs
from robolab.training.experiments.compare_inputs import Unscorable, collect

from .evaluated_runs import EVAL_HEAD, write_run

pytest.importorskip("rliable", reason="pip install rliable")

RETURNS = [100.0, 120.0, 139.35]


@pytest.fixture
def three(tmp_path):
    """Three evaluated runs of one algorithm; the last (seed 2) is the one a test damages."""
    root = tmp_path / "runs"
    made = [write_run(root, "q-learning", s, [r + s for r in RETURNS]) for s in range(3)]
    return root, made[2]


def _compare(capsys, *args: str, out=None) -> tuple[int, dict | None, str]:
    """``robolab compare ARGS --json`` (its files beside the first directory): its exit
    status, its JSON object (None unless 0) and its stderr."""
    out = out or Path(args[0]).parent / "compare_out"
    code = main(["compare", *args, "--reps", "100", "--plots", "none", "--json", "--out", str(out)])
    text, err = capsys.readouterr()
    return code, (json.loads(text) if code == 0 else None), err


def _eval(run, text: str | bytes) -> None:
    data = text.encode() if isinstance(text, str) else text
    (run / runs.EVAL).write_bytes(data)


def _rows(values, coverage="") -> list[str]:
    return [
        f"{25 * (k + 1)},{1000 * (k + 1)},{v},1.0,0.0,{coverage},0.1" for k, v in enumerate(values)
    ]


GOOD = "\n".join([EVAL_HEAD, *_rows([102.0, 122.0, 141.35])]) + "\n"

# How an eval.csv gets damaged, and the words that must name it (each error names the file).
DAMAGE = {
    # the last row cut short mid-number: "139." read as 139 before
    "cut mid-number": (GOOD[: GOOD.rindex("141.") + 4], "line 4 is cut short"),
    "cut mid-row, no number yet": (GOOD[: GOOD.rindex("\n", 0, -1) + 4], "line 4 is cut short"),
    "header only": (EVAL_HEAD + "\n", "holds no evaluations (only its header)"),
    "header cut short": (EVAL_HEAD[:20], "line 1 is cut short"),
    "empty": ("", "is empty"),
    "unrelated text": ("Dear diary,\ntoday the runs went well.\n", "line 1 is not the header"),
    "another file's header": (
        "episode,return,length,epsilon,wall_time,timesteps\n1,9.0,9,0.5,0.1,9\n",
        "has no mean_return column",
    ),
    "nan final return": (GOOD.replace("141.35", "nan"), "line 4: its mean_return is nan"),
    "inf final return": (GOOD.replace("141.35", "inf"), "line 4: its mean_return is inf"),
    "-inf earlier return": (GOOD.replace("122.0", "-inf"), "line 3: its mean_return is -inf"),
    "nan timesteps": (GOOD.replace(",3000,", ",nan,"), "line 4: its timesteps is nan"),
    "blank line inside": (GOOD.replace("\n", "\n\n", 2), "line 2 is blank"),
    "blank line at the end": (GOOD + "\n", "line 5 is blank"),
    "extra column": (GOOD.replace(",0.1\n", ",0.1,7\n", 1), "line 2 has 8 fields"),
    "decimal comma": (GOOD.replace("141.35", "141,35"), "line 4 has 8 fields"),
    "missing column": (GOOD.replace(",1.0,0.0,,0.1\n", ",1.0,0.0,0.1\n", 1), "has 6 fields"),
    "word for a number": (GOOD.replace("122.0", "n/a"), "line 3: its mean_return is 'n/a'"),
    "thousands separator": (GOOD.replace(",3000,", ",3_000,"), "its timesteps is '3_000'"),
    "empty final return": (GOOD.replace("141.35", ""), "line 4: its mean_return is empty"),
    "empty timesteps": (GOOD.replace(",3000,", ",,"), "line 4: its timesteps is empty"),
    "rows out of order": (
        "\n".join([EVAL_HEAD, *_rows([102.0, 122.0])[::-1]]) + "\n",
        "line 3: timesteps 1000 after 2000",
    ),
    "two runs in one file": (GOOD + GOOD, "line 5: its timesteps is 'timesteps'"),
    "not UTF-8": (GOOD.encode().replace(b"141.35", b"141\xb735"), "line 4 is not UTF-8"),
    "zero-filled tail": (GOOD.encode()[:-20] + b"\0" * 20, "line 4 holds NUL bytes"),
}


@pytest.mark.parametrize("damage", DAMAGE, ids=list(DAMAGE))
def test_a_damaged_eval_csv_is_an_error_naming_the_file_and_line(three, capsys, damage):
    root, run = three
    text, words = DAMAGE[damage]
    _eval(run, text)
    code, _, err = _compare(capsys, str(root))
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert f"{run / runs.EVAL}" in err and words in err, err
    assert "--skip-bad" in err


@pytest.mark.parametrize("damage", ["cut mid-number", "nan final return", "header only"])
def test_skip_bad_leaves_the_run_out_and_says_so_everywhere(three, capsys, damage):
    root, run = three
    _eval(run, DAMAGE[damage][0])
    code, out, err = _compare(capsys, str(root), "--skip-bad")
    assert code == 0
    assert "left out 1 trial that cannot be scored" in err and str(run / runs.EVAL) in err
    group = out["groups"]["CartPole-v0 q-learning"]
    assert (group["runs"], group["found"]) == (2, 3)
    assert [t["score"] for t in group["trials"]] == [139.35, 140.35]  # seeds 0 and 1 only
    (item,) = out["left_out"]
    assert item["path"] == str(run) and item["group"] == "CartPole-v0 q-learning"
    assert DAMAGE[damage][1] in item["reason"]
    saved = (root.parent / "compare_out" / "compare.csv").read_text().splitlines()
    head, row = saved[0].split(","), saved[1].split(",")
    assert (row[head.index("runs")], row[head.index("found")]) == ("2", "3")
    # the table too, without --json
    assert main(["compare", str(root), "--reps", "100", "--plots", "none", "--skip-bad",
                 "--out", str(root.parent / "t")]) == 0  # fmt: skip
    table = capsys.readouterr().out
    assert "found" in table.splitlines()[2] and "1 trial left out" in table


def test_a_cut_short_last_row_is_not_read_as_a_smaller_score(three, capsys):
    # "139." of "139.35": the row is complete only once its newline is written
    root, run = three
    _eval(run, GOOD[: GOOD.rindex("141.") + 4])
    with pytest.raises(Unscorable, match="cut short"):
        collect([root])
    trials = collect([root], skip_bad=True).trials
    assert sorted(t.score for t in trials) == [139.35, 140.35]


def test_byte_order_mark_and_crlf_read_as_written(three, capsys):
    # a spreadsheet's save: the same numbers, not damage
    root, run = three
    _eval(run, "\ufeff" + GOOD.replace("\n", "\r\n"))
    code, out, _ = _compare(capsys, str(root))
    assert code == 0
    scores = [t["score"] for t in out["groups"]["CartPole-v0 q-learning"]["trials"]]
    assert scores == [139.35, 140.35, 141.35]


def test_rows_that_csvlog_writes_read_strictly(tmp_path, capsys):
    # what the trainers write (None as empty, nan in a column compare does not score) passes
    run = write_run(tmp_path / "runs", "q-learning", 0, [1.0])
    (run / runs.EVAL).unlink()
    log = runs.CsvLog(run / runs.EVAL, runs.EVAL_COLUMNS)
    for k in range(3):
        log.write(
            {
                "episode": 25 * (k + 1),
                "timesteps": 1000 * (k + 1),
                "mean_return": 100.0 + k / 3,
                "std_return": float("nan") if k == 0 else 1.5,
                "success_rate": None,
                "mean_coverage": None,
                "wall_time": 0.25,
            }
        )
    log.close()
    (trial,) = collect([tmp_path / "runs"]).trials
    assert trial.score == 100.0 + 2 / 3 and [p[0] for p in trial.curve] == [1000, 2000, 3000]


@pytest.mark.parametrize(
    "config, words",
    [
        (None, "has no config.yaml"),
        ("env: [unclosed\n", "is not valid YAML"),
        ("- just\n- a list\n", "does not hold a run's settings"),
        ("algo: q-learning\n", "does not hold a run's settings"),
        (b"env: \xff\xfe\n", "is not valid YAML"),
    ],
    ids=["missing", "not YAML", "a list", "no env", "not UTF-8"],
)
def test_a_run_whose_config_is_missing_or_damaged_is_an_error(three, capsys, config, words):
    root, run = three
    if config is None:
        (run / "config.yaml").unlink()
    else:
        (run / "config.yaml").write_bytes(config.encode() if isinstance(config, str) else config)
    code, _, err = _compare(capsys, str(root))
    assert code == 2 and str(run) in err and words in err and err.count("\n") == 1, err
    code, out, err = _compare(capsys, str(root), "--skip-bad")
    assert code == 0 and out["groups"]["CartPole-v0 q-learning"]["runs"] == 2
    (item,) = out["left_out"]
    assert item["group"] is None and words in item["reason"]  # its group is unknown


def test_a_run_without_eval_csv_is_an_error(three, capsys):
    root, run = three
    (run / runs.EVAL).unlink()
    code, _, err = _compare(capsys, str(root))
    assert code == 2 and f"{run} has no eval.csv" in err


def test_a_named_directory_without_evaluations_is_an_error_not_silence(three, tmp_path, capsys):
    root, _ = three
    other = tmp_path / "other"
    for seed in range(2):
        _eval(write_run(other, "sarsa", seed, [1.0]), EVAL_HEAD + "\n")
    code, _, err = _compare(capsys, str(root), str(other))
    assert code == 2 and str(other) in err and "holds no evaluations" in err
    code, out, err = _compare(capsys, str(root), str(other), "--skip-bad")
    assert code == 0 and f"{other} yields no trial that could be scored" in err
    assert out["unscored_dirs"] == [str(other)]
    assert out["found"]["CartPole-v0 sarsa"] == 2 and "CartPole-v0 sarsa" not in out["groups"]
    # an empty directory named beside a good one
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = _compare(capsys, str(root), str(empty))
    assert code == 2 and f"{empty} yields no evaluated run" in err and "holds none" in err
    code, out, err = _compare(capsys, str(root), str(empty), "--skip-bad")
    assert code == 0 and out["unscored_dirs"] == [str(empty)] and str(empty) in err
    # a directory inside another one named is not empty: its runs are the other's
    code, out, _ = _compare(capsys, str(root), str(root / "CartPole-v0__q-learning__0__x"))
    assert code == 0 and out["groups"]["CartPole-v0 q-learning"]["runs"] == 3


def test_the_same_run_twice_is_not_two_seeds(three, tmp_path, capsys):
    root, run = three
    shutil.copytree(run, tmp_path / "backup" / run.name)
    code, _, err = _compare(capsys, str(root), str(tmp_path / "backup"))
    assert code == 2 and "again (identical config.yaml, seed 2)" in err
    code, out, err = _compare(capsys, str(root), str(tmp_path / "backup"), "--skip-bad")
    assert code == 0 and out["groups"]["CartPole-v0 q-learning"]["runs"] == 3
    assert out["unscored_dirs"] == [str(tmp_path / "backup")]
    # two seeds of the same settings are two runs
    assert len(collect([root]).trials) == 3


def test_a_symbolic_link_loop_is_walked_once(three, capsys):
    root, _ = three
    (root / "loop").symlink_to(root, target_is_directory=True)
    code, out, _ = _compare(capsys, str(root))
    assert code == 0 and out["groups"]["CartPole-v0 q-learning"]["runs"] == 3


def test_runs_without_the_scored_column_are_an_error_not_dropped(tmp_path, capsys):
    # --score coverage over cleaner runs and cart-pole runs, whose env reports no coverage
    root = tmp_path / "runs"
    for seed in range(3):
        write_run(root, "q-learning", seed, [10.0])  # coverage empty in every row
        run = write_run(root, "q-learning", seed, [1.0], env="robolab/Cleaner-v0")
        _eval(run, "\n".join([EVAL_HEAD, *_rows([1.0, 2.0], coverage=0.5 + seed / 10)]) + "\n")
    code, _, err = _compare(capsys, str(root), "--score", "coverage")
    assert code == 2 and "has no mean_coverage in any row" in err and "--score return" in err
    code, out, err = _compare(capsys, str(root), "--score", "coverage", "--skip-bad")
    assert code == 0 and "left out 3 trials" in err
    assert out["groups"]["Cleaner-v0 q-learning"]["runs"] == 3
    assert out["found"] == {"CartPole-v0 q-learning": 3, "Cleaner-v0 q-learning": 3}
    # a header without the column at all
    run = root / "CartPole-v0__q-learning__0__x"
    _eval(run, "episode,timesteps,mean_return\n25,1000,10.0\n")
    code, _, err = _compare(capsys, str(run), "--score", "coverage")
    assert code == 2 and "has no mean_coverage column" in err


def _sweep(root, statuses, evaluations=None):
    made = [write_run(root, "sarsa", s, [100.0, 110.0 + s]) for s in range(len(statuses))]
    rows = ["index,trial,env,algo,seed,status,evaluations"] + [
        f"{i},{r.name},robolab/CartPole-v0,sarsa,{i},{status},{(evaluations or {}).get(i, 2)}"
        for i, (r, status) in enumerate(zip(made, statuses, strict=True))
    ]
    (root / "trials.csv").write_text("\n".join(rows) + "\n")
    return made


def test_sweep_trials_not_finished_are_said_and_counted(tmp_path, capsys):
    made = _sweep(tmp_path / "sweep", ["done", "done", "failed"])
    code, out, err = _compare(capsys, str(tmp_path / "sweep"))
    assert code == 0 and "note: left out 1 trial that did not finish" in err
    assert str(made[2]) in err and "status 'failed'" in err
    group = out["groups"]["CartPole-v0 sarsa"]
    assert (group["runs"], group["found"]) == (2, 3)


def test_a_sweep_trial_listed_but_missing_is_an_error(tmp_path, capsys):
    made = _sweep(tmp_path / "sweep", ["done", "done", "done", "pending"])
    shutil.rmtree(made[1])
    shutil.rmtree(made[3])  # a pending trial has no directory yet: not an error
    code, _, err = _compare(capsys, str(tmp_path / "sweep"))
    assert code == 2 and "trials.csv line 3 lists" in err and f"{made[1]} is missing" in err
    code, out, err = _compare(capsys, str(tmp_path / "sweep"), "--skip-bad")
    assert code == 0 and out["found"]["CartPole-v0 sarsa"] == 4
    assert out["groups"]["CartPole-v0 sarsa"]["runs"] == 2
    assert "did not finish" in err and "cannot be scored" in err


def test_a_sweep_trial_whose_eval_csv_lost_rows_is_an_error(tmp_path, capsys):
    # cut at a line ending, eval.csv looks whole; trials.csv recorded how many rows it had
    _sweep(tmp_path / "sweep", ["done", "done"], evaluations={1: 3})
    code, _, err = _compare(capsys, str(tmp_path / "sweep"))
    assert code == 2 and "has 2 evaluations where" in err and "trials.csv line 3 records 3" in err


@pytest.mark.parametrize(
    "damage, words",
    [
        (lambda t: t[:-5], "line 3 is cut short"),
        (lambda t: t.replace("status", "state").replace("trial,", "name,"), "names no run"),
        (lambda t: t + t.splitlines()[1] + "\n", "line 4 lists"),
        (lambda t: t.replace(",done,", ",done,extra,", 1), "line 2 has 8 fields"),
    ],
    ids=["cut short", "no run column", "a trial twice", "extra field"],
)
def test_a_damaged_trials_csv_is_an_error(tmp_path, capsys, damage, words):
    made = _sweep(tmp_path / "sweep", ["done", "done"])
    path = tmp_path / "sweep" / "trials.csv"
    path.write_text(damage(path.read_text()))
    code, _, err = _compare(capsys, str(tmp_path / "sweep"))
    assert code == 2 and str(path) in err and words in err and err.count("\n") == 1, err
    code, out, err = _compare(capsys, str(tmp_path / "sweep"), "--skip-bad")
    # no run of a sweep whose index is damaged is used
    assert code == 2 and "found no evaluated runs" in err and f"{made[0]}: its sweep's" in err


def _estimate(folder, rmse, env="robolab/CartPoleContinuous-v0", seed=0):
    folder.mkdir(parents=True)
    data = {"env": env, "seed": seed, "state_names": ["x", "theta"]}
    data["estimators"] = {name: {"rmse": {"x": v, "theta": 1.0}} for name, v in rmse.items()}
    (folder / "comparison.json").write_text(json.dumps(data))
    return folder / "comparison.json"


@pytest.mark.parametrize(
    "text, words",
    [
        ('{"env": "robolab/CartPoleContinuous-v0", "estim', "is not valid JSON"),
        ("[1, 2]", "is not an estimator comparison"),
        ('{"env": "robolab/CartPoleContinuous-v0", "estimators": {}}', "compares no estimators"),
        (b'{"env": "\xff"}', "is not valid JSON"),
    ],
    ids=["cut short", "a list", "no estimators", "not UTF-8"],
)
def test_a_damaged_comparison_json_is_an_error(tmp_path, capsys, text, words):
    for seed in range(3):
        _estimate(tmp_path / f"e{seed}", {"kf": 0.05 + seed / 100, "fd": 0.2}, seed=seed)
    path = tmp_path / "e2" / "comparison.json"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    code, _, err = _compare(capsys, str(tmp_path))
    assert code == 2 and str(path) in err and words in err and err.count("\n") == 1, err
    code, out, _ = _compare(capsys, str(tmp_path), "--skip-bad")
    assert code == 0 and out["groups"]["kf"]["runs"] == 2


def test_an_estimator_without_its_rmse_is_an_error_not_dropped(tmp_path, capsys):
    for seed in range(3):
        _estimate(tmp_path / f"e{seed}", {"kf": 0.05, "fd": None if seed == 1 else 0.2}, seed=seed)
    code, _, err = _compare(capsys, str(tmp_path))
    assert code == 2 and "the RMSE of x of fd is missing" in err and "--component" in err
    code, out, _ = _compare(capsys, str(tmp_path), "--skip-bad")
    assert code == 0 and (out["groups"]["fd"]["runs"], out["groups"]["fd"]["found"]) == (2, 3)
    # the same comparison twice is one, not two seeds
    shutil.copytree(tmp_path / "e0", tmp_path / "e0-copy")
    code, _, err = _compare(capsys, str(tmp_path), "--skip-bad")
    assert code == 0 and "e0-copy is" in err and "again" in err


def test_estimator_comparisons_of_two_envs_are_not_pooled(tmp_path, capsys):
    for seed in range(2):
        _estimate(tmp_path / f"c{seed}", {"kf": 0.05, "fd": 0.2}, seed=seed)
        _estimate(
            tmp_path / f"l{seed}", {"kf": 3.0, "fd": 9.0}, env="robolab/Cleaner-v0", seed=seed
        )
    code, out, _ = _compare(capsys, str(tmp_path))
    assert code == 0 and out["split_by_env"]
    assert out["groups"]["Cleaner-v0 kf"]["mean"] == pytest.approx(3.0)
    assert out["groups"]["CartPoleContinuous-v0 kf"]["mean"] == pytest.approx(0.05)


def test_collect_keeps_every_trial_of_a_clean_tree(three):
    root, _ = three
    found = collect([root])
    assert sorted(t.score for t in found.trials) == [139.35, 140.35, 141.35]
    assert found.left_out == [] and found.empty == []
