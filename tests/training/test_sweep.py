"""robolab sweep: the spec, the product, trials.csv, resume, signals, and the Ray backend."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from robolab.cli import main
from robolab.fileio import DirectoryLockedError
from robolab.training import runs
from robolab.training.config import resolve
from robolab.training.experiments.spec import SpecError
from robolab.training.experiments.sweep import (
    TRIAL_FILE,
    expand,
    load_spec,
    parse_spec,
    read_trials,
    run_sweep,
)
from robolab.training.tabular.loop import train_tabular
from tests.processes import default_sigint

from .at_episode import at_episode, hold_for_ctrl_c

ROOT = Path(__file__).resolve().parents[2]
CARTPOLE = "robolab/CartPole-v0"
# Tiny tabular trials: 20 episodes, one evaluation of 5 episodes at the end.
SMALL = {"episodes": 20, "eval_every": 20, "eval_episodes": 5}


def write_spec(path: Path, **spec) -> Path:
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def metrics_but_wall_time(run: Path) -> list[dict[str, str]]:
    with (run / runs.METRICS).open() as f:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(f)]


# -- the spec --------------------------------------------------------------------------------------
def test_product_counts_and_orders_trials():
    spec = parse_spec(
        {
            "env": CARTPOLE,
            "algo": ["q-learning", "sarsa"],
            "seeds": 3,
            "overrides": {"alpha": [0.1, 0.5], "env_kwargs": {"reset_noise_scale": [0.01, 0.05]}},
        }
    )
    trials = expand(spec)
    assert len(trials) == 2 * 3 * 2 * 2
    assert spec.seeds == [0, 1, 2]
    assert list(spec.overrides) == ["alpha", "env_kwargs.reset_noise_scale"]
    # seeds of one setting are neighbours; the names are unique and stable
    assert [t.seed for t in trials[:3]] == [0, 1, 2]
    assert trials[0].overrides() == ["alpha=0.1", "env_kwargs.reset_noise_scale=0.01"]
    assert len({t.name for t in trials}) == len(trials)
    assert [t.name for t in expand(spec)] == [t.name for t in trials]
    assert trials[0].name.startswith("CartPole-v0__q-learning__0__")


@pytest.mark.parametrize(
    "raw, words",
    [
        ({"env": CARTPOLE, "algo": "q-learning", "seed": 3}, ["'seed'", "did you mean 'seeds'"]),
        ({"env": CARTPOLE, "algo": "q-learnin"}, ["q-learnin", "did you mean 'q-learning'"]),
        ({"env": "robolab/CartPol-v0", "algo": "sarsa"}, ["unknown env", "did you mean"]),
        ({"env": CARTPOLE, "algo": []}, ["algo is an empty list"]),
        (
            {"env": CARTPOLE, "algo": "sarsa", "overrides": {"alpha": []}},
            ["overrides.alpha", "empty"],
        ),
        ({"env": CARTPOLE, "algo": "sarsa", "seeds": 0}, ["seeds must be a count >= 1"]),
        ({"env": CARTPOLE, "algo": "sarsa", "seeds": [1, 1]}, ["seeds lists 1 twice"]),
        ({"algo": "sarsa"}, ["env is missing"]),
    ],
)
def test_bad_spec_shapes_are_refused(raw, words):
    with pytest.raises(SpecError) as err:
        parse_spec(raw)
    for word in words:
        assert word in str(err.value)


@pytest.mark.parametrize(
    "raw, words",
    [
        # robolab train's own refusal, with its nearest name
        (
            {"env": CARTPOLE, "algo": "sarsa", "overrides": {"alpah": [0.1, 0.2]}},
            ["no setting 'alpah'", "did you mean 'alpha'"],
        ),
        ({"env": CARTPOLE, "algo": "sarsa", "overrides": {"gamma": [0.9, 2.0]}}, ["gamma"]),
        # an algorithm that cannot act in the env
        ({"env": "robolab/CartPoleContinuous-v0", "algo": "dqn"}, ["DQN needs a discrete"]),
        ({"env": CARTPOLE, "algo": "ppo", "overrides": {"episodes": 30}}, ["use timesteps"]),
    ],
)
def test_specs_that_would_fail_are_refused_before_anything_runs(tmp_path, raw, words):
    out = tmp_path / "out"
    with pytest.raises(SpecError) as err:
        run_sweep(parse_spec(raw), out)
    for word in words:
        assert word in str(err.value)
    assert not out.exists()


def test_cli_refuses_a_bad_spec_with_one_line(tmp_path, capsys):
    spec = write_spec(tmp_path / "bad.yaml", env=CARTPOLE, algo="sarsa", overide={"alpha": 1})
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "robolab sweep: error:" in err and "did you mean 'overrides'" in err
    assert "Traceback" not in err


# -- running, determinism, resume ------------------------------------------------------------------
@pytest.fixture
def small_spec(tmp_path) -> Path:
    return write_spec(
        tmp_path / "small.yaml",
        env=CARTPOLE,
        algo="q-learning",
        seeds=[0, 1],
        overrides={**SMALL, "alpha": [0.1, 0.5]},
    )


def test_local_sweep_writes_runs_that_match_robolab_train(tmp_path, small_spec):
    out = tmp_path / "sweep"
    result = run_sweep(load_spec(small_spec), out, workers=2, log=lambda m: None)
    assert (result.trials, result.done, result.ran, result.failed) == (4, 4, 4, 0)
    rows = read_trials(out)
    assert [r["status"] for r in rows] == ["done"] * 4
    assert [r["alpha"] for r in rows] == ["0.1", "0.1", "0.5", "0.5"]
    assert [r["seed"] for r in rows] == ["0", "1", "0", "1"]
    for row in rows:
        run = out / row["trial"]
        evals = runs.read_csv(run / runs.EVAL)
        assert int(row["train_episodes"]) == 20 and int(row["evaluations"]) == 1
        assert float(row["final_return"]) == pytest.approx(evals[-1]["mean_return"])
        assert float(row["best_return"]) == pytest.approx(max(e["mean_return"] for e in evals))
        assert float(row["wall_time"]) > 0
        assert json.loads((run / TRIAL_FILE).read_text())["status"] == "done"
    saved = yaml.safe_load((out / "sweep.yaml").read_text())
    assert saved["spec"]["seeds"] == [0, 1] and len(saved["trials"]) == 4
    # a trial is what robolab train makes of the same settings
    row = rows[3]
    config = resolve(CARTPOLE, "q-learning", seed=1, overrides={**SMALL, "alpha": 0.5})
    direct = train_tabular(config, runs_root=tmp_path / "direct", progress=False)
    assert metrics_but_wall_time(out / row["trial"]) == metrics_but_wall_time(direct.run)
    assert row["overrides"] == "episodes=20 eval_every=20 eval_episodes=5 alpha=0.5"


def test_rerun_keeps_done_trials_and_runs_the_rest_once(tmp_path, small_spec):
    out = tmp_path / "sweep"
    spec = load_spec(small_spec)
    run_sweep(spec, out, workers=2, log=lambda m: None)
    rows = read_trials(out)
    # trial 1 "interrupted" (no trial.json), trial 2 failed: both run again from scratch
    (out / rows[1]["trial"] / TRIAL_FILE).unlink()
    failed = out / rows[2]["trial"] / TRIAL_FILE
    failed.write_text(json.dumps({"status": "failed", "error": "boom"}))
    (out / rows[2]["trial"] / "stale.txt").write_text("left by the failed attempt")
    kept = {r["trial"]: (out / r["trial"] / runs.METRICS).stat().st_mtime_ns for r in rows}
    again = run_sweep(spec, out, workers=2, log=lambda m: None)
    assert (again.kept, again.ran, again.done) == (2, 2, 4)
    for i in (0, 3):
        name = rows[i]["trial"]
        assert (out / name / runs.METRICS).stat().st_mtime_ns == kept[name]
    assert not (out / rows[2]["trial"] / "stale.txt").exists()
    assert [r["status"] for r in read_trials(out)] == ["done"] * 4
    # a third run has nothing left to do
    third = run_sweep(spec, out, workers=2, log=lambda m: None)
    assert (third.kept, third.ran) == (4, 0)


def test_a_different_spec_is_refused_in_the_same_directory(tmp_path, small_spec):
    out = tmp_path / "sweep"
    spec = load_spec(small_spec)
    spec.seeds = [0]
    spec.overrides["alpha"] = [0.1]
    run_sweep(spec, out, workers=1, log=lambda m: None)
    other = load_spec(small_spec)
    with pytest.raises(SpecError, match="holds another sweep"):
        run_sweep(other, out, workers=1, log=lambda m: None)


def test_a_failing_trial_is_its_row_not_the_sweeps_end(tmp_path, monkeypatch):
    import robolab.training.tabular.loop

    real = robolab.training.tabular.loop.train_tabular

    def flaky(config, *args, **kwargs):
        if config.seed == 0:
            raise RuntimeError("the env could not be built on this worker")
        return real(config, *args, **kwargs)

    # the local pool forks, so its workers see the patched function
    monkeypatch.setattr(robolab.training.tabular.loop, "train_tabular", flaky)
    spec = parse_spec({"env": CARTPOLE, "algo": "q-learning", "seeds": 2, "overrides": SMALL})
    result = run_sweep(spec, tmp_path / "sweep", workers=2, log=lambda m: None)
    rows = read_trials(tmp_path / "sweep")
    assert [r["status"] for r in rows] == ["failed", "done"]
    assert rows[0]["error"] == "RuntimeError: the env could not be built on this worker"
    assert (result.done, result.failed) == (1, 1)
    # the rerun runs the failed trial again, and only it
    monkeypatch.setattr(robolab.training.tabular.loop, "train_tabular", real)
    again = run_sweep(spec, tmp_path / "sweep", workers=2, log=lambda m: None)
    assert (again.kept, again.ran, again.done) == (1, 1, 2)


# -- signals ---------------------------------------------------------------------------------------
def _sweep_process(
    spec: Path, out: Path, workers: int = 2, hold: tuple[int, Path] | None = None
) -> subprocess.Popen:
    """The sweep as a process; ``hold=(N, HELD)``: each worker holds its trial at episode N
    until the sweep passes on a Ctrl-C (at_episode.hold_for_ctrl_c)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    robolab = [sys.executable, "-m", "robolab.cli"]
    if hold is not None:
        robolab = at_episode(hold[0], hold_for_ctrl_c(str(hold[1])))
    return subprocess.Popen(
        [
            *robolab,
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            str(workers),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )


def _wait_for(condition, timeout: float = 300.0) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.1)


def _training(out: Path) -> list[Path]:
    """Trial directories with a metrics.csv that has rows (a trial under way or done)."""
    return [p.parent for p in out.glob("*/" + runs.METRICS) if len(p.read_text().splitlines()) > 2]


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_a_rerun_finishes(tmp_path):
    episodes, held_at = 1000, 30
    spec = write_spec(
        tmp_path / "long.yaml",
        env=CARTPOLE,
        algo="q-learning",
        seeds=4,
        overrides={"episodes": episodes, "eval_every": 0, "max_episode_steps": 20},
    )
    out, held = tmp_path / "sweep", tmp_path / "held"
    held.mkdir()
    proc = _sweep_process(spec, out, hold=(held_at, held))
    try:
        _wait_for(lambda: len(list(held.iterdir())) == 2 or proc.poll() is not None)
        proc.send_signal(signal.SIGINT)  # two trials held under way, two not started
        _, err = proc.communicate(timeout=300)  # a busy machine: episodes can take seconds
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err
    rows = read_trials(out)
    # The two trials stopped after the episode under way; the other two never started.
    assert [r["status"] for r in rows] == ["interrupted"] * 2 + ["pending"] * 2, rows
    for row in rows[:2]:  # stopped after an episode, its files kept
        assert int(row["train_episodes"]) == held_at
        assert len(runs.read_csv(out / row["trial"] / runs.METRICS)) == held_at
        assert not (out / row["trial"] / TRIAL_FILE).read_text().count('"done"')
    result = run_sweep(load_spec(spec), out, workers=2, log=lambda m: None)
    assert (result.kept, result.ran, result.done) == (0, 4, 4)
    for row in read_trials(out):  # each trial ran once, from its first episode
        assert int(row["train_episodes"]) == episodes
        assert len(runs.read_csv(out / row["trial"] / runs.METRICS)) == episodes


def _unlocked(run: Path) -> bool:
    """Whether no process holds ``run``'s lock (taken and let go at once)."""
    try:
        with runs.lock(run):
            return True
    except DirectoryLockedError:
        return False


@pytest.mark.slow
def test_sigkill_half_way_loses_no_finished_trial(tmp_path):
    spec = write_spec(
        tmp_path / "kill.yaml",
        env=CARTPOLE,
        algo="q-learning",
        seeds=6,
        overrides={"episodes": 60, "eval_every": 60, "eval_episodes": 2},
    )
    out = tmp_path / "sweep"
    proc = _sweep_process(spec, out)
    _wait_for(lambda: sum(r["status"] == "done" for r in read_trials(out)) >= 2)
    proc.kill()
    proc.communicate(timeout=60)
    done_before = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("*/" + TRIAL_FILE)}
    assert len(done_before) >= 2
    # The workers die with the sweep (PR_SET_PDEATHSIG): soon no trial is being written. A
    # worker that lived on would finish its trial, which the rerun would then keep.
    _wait_for(lambda: all(_unlocked(run) for run in out.iterdir() if run.is_dir()), 60.0)
    result = run_sweep(load_spec(spec), out, workers=2, log=lambda m: None)
    assert result.done == 6 and result.kept == len(done_before)
    assert result.ran == 6 - len(done_before)
    for name, mtime in done_before.items():
        assert (out / name / TRIAL_FILE).stat().st_mtime_ns == mtime


# -- Ray -------------------------------------------------------------------------------------------
@pytest.fixture
def ray_head():
    """A head this test starts and stops itself (see robolab.training.experiments.sweep.local_ray_head)."""
    pytest.importorskip("ray")
    from robolab.training.experiments.sweep import local_ray_head

    with local_ray_head(num_cpus=2) as address:
        yield address


@pytest.mark.slow
def test_ray_backend_gives_the_local_backends_trials(tmp_path, small_spec, ray_head):
    spec = load_spec(small_spec)
    local = run_sweep(spec, tmp_path / "local", workers=2, log=lambda m: None)
    # results sent back as files (workers without the driver's disk)
    shipped = run_sweep(
        spec, tmp_path / "ray", address=ray_head, ship_files=True, log=lambda m: None
    )
    assert (local.done, shipped.done) == (4, 4)
    local_rows, ray_rows = read_trials(tmp_path / "local"), read_trials(tmp_path / "ray")
    ignore = {"wall_time"}
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ignore} for r in rows]  # noqa: E731
    assert strip(ray_rows) == strip(local_rows)
    for row in local_rows:
        a, b = tmp_path / "local" / row["trial"], tmp_path / "ray" / row["trial"]
        assert metrics_but_wall_time(a) == metrics_but_wall_time(b)
        assert (b / "q_table_best.npz").is_file() and (b / TRIAL_FILE).is_file()
    # and through the command, on the shared disk
    cli = main(["sweep", str(small_spec), "--out", str(tmp_path / "cli"), "--address", ray_head])
    assert cli == 0
    assert strip(read_trials(tmp_path / "cli")) == strip(local_rows)
    # an estimator sweep takes the same path: the same rows as on the local pool
    estimate = parse_spec({"estimate": {"estimators": "kf,fd", "runs": 2, "steps": 30}, "seeds": 2})
    local = run_sweep(estimate, tmp_path / "est-local", workers=2, log=lambda m: None)
    shipped = run_sweep(
        estimate, tmp_path / "est-ray", address=ray_head, ship_files=True, log=lambda m: None
    )
    assert (local.done, shipped.done) == (2, 2)
    est_rows = read_trials(tmp_path / "est-local")
    assert strip(read_trials(tmp_path / "est-ray")) == strip(est_rows)
    assert float(est_rows[0]["rmse.kf.x"]) > 0
    for row in est_rows:
        assert (tmp_path / "est-ray" / row["trial"] / "comparison.json").is_file()


def test_train_tabular_writes_the_run_directory_it_is_given(tmp_path):
    config = resolve(CARTPOLE, "q-learning", seed=0, overrides=SMALL)
    run = tmp_path / "a" / "b" / "trial"
    result = train_tabular(config, progress=False, run_dir=run)
    assert result.run == run and len(runs.read_csv(run / runs.METRICS)) == 20
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x.txt").write_text("someone's file")
    with pytest.raises(FileExistsError, match="already holds files"):
        train_tabular(config, progress=False, run_dir=busy)
    assert sorted(p.name for p in busy.iterdir()) == ["x.txt"]


@pytest.mark.slow
def test_sweep_report_writes_the_page_at_the_end(tmp_path, capsys):
    spec = write_spec(
        tmp_path / "r.yaml", env=CARTPOLE, algo="q-learning", seeds=2, overrides=SMALL
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--report", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 2 and summary["report"] == str(out / "report.html")
    text = (out / "report.html").read_text()
    assert "<h2>Comparison</h2>" in text and "<td>CartPole-v0 q-learning</td><td>2</td>" in text


def test_the_pool_runs_longer_trials_first(tmp_path):
    spec = parse_spec(
        {
            "env": CARTPOLE,
            "algo": "q-learning",
            "seeds": 1,
            "overrides": {"episodes": [5, 15], "eval_every": 5, "eval_episodes": 1},
        }
    )
    messages: list[str] = []
    run_sweep(spec, tmp_path / "sweep", workers=1, log=messages.append)
    ended = [m.split()[2] for m in messages if m.startswith("sweep: [")]
    names = [r["trial"] for r in read_trials(tmp_path / "sweep")]  # product order: 5, then 15
    assert ended == [names[1], names[0]]


def test_a_worker_that_dies_is_a_failed_trial_and_the_sweep_goes_on(tmp_path, monkeypatch):
    import robolab.training.experiments.sweep

    real = robolab.training.experiments.sweep.run_trial

    def dies(trial, run_dir):
        if trial["seed"] == 0:
            os._exit(3)  # the worker process ends without a row (killed, out of memory)
        return real(trial, run_dir)

    monkeypatch.setattr(
        robolab.training.experiments.sweep, "run_trial", dies
    )  # the pool forks: workers see it
    spec = parse_spec({"env": CARTPOLE, "algo": "q-learning", "seeds": 2, "overrides": SMALL})
    messages: list[str] = []
    result = run_sweep(spec, tmp_path / "sweep", workers=1, log=messages.append)
    rows = read_trials(tmp_path / "sweep")
    assert [r["status"] for r in rows] == ["failed", "done"]
    assert rows[0]["error"] == "its worker process died (exit code 3)"
    assert (result.done, result.failed) == (1, 1) and "(0.0 s)" in messages[1]


# -- limits, exit codes and messages ---------------------------------------------------------------
def test_a_failed_trial_makes_the_command_exit_non_zero_and_names_it(tmp_path, monkeypatch, capsys):
    import robolab.training.tabular.loop

    real = robolab.training.tabular.loop.train_tabular

    def flaky(config, *args, **kwargs):
        if config.seed == 1:
            raise RuntimeError("the env could not be built on this worker")
        return real(config, *args, **kwargs)

    monkeypatch.setattr(
        robolab.training.tabular.loop, "train_tabular", flaky
    )  # the pool forks: workers see it
    spec = write_spec(
        tmp_path / "s.yaml", env=CARTPOLE, algo="q-learning", seeds=3, overrides=SMALL
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    name = read_trials(out)[1]["trial"]
    assert summary["done"] == 2 and summary["failed"] == 1  # the others finished
    error = "RuntimeError: the env could not be built on this worker"
    assert summary["failed_trials"] == [{"trial": name, "error": error}]
    # without --json: the failed trial and its error on a line of their own
    assert main(["sweep", str(spec), "--out", str(tmp_path / "text"), "--workers", "2"]) == 1
    text = capsys.readouterr().out
    assert f"failed: {read_trials(tmp_path / 'text')[1]['trial']}: {error}" in text
    assert "run the same command again to resume" in text
    # the rerun runs the failed trial, and exits 0 once every trial is done
    monkeypatch.setattr(robolab.training.tabular.loop, "train_tabular", real)
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["failed_trials"] == []


def test_sizes_past_the_bounds_are_refused_with_the_count_and_the_bound(tmp_path):
    from robolab.training.experiments.spec import MAX_TRIALS
    from robolab.training.experiments.sweep import MAX_WORKERS

    base = {"env": CARTPOLE, "algo": "q-learning"}
    cases = [
        ({**base, "seeds": MAX_TRIALS + 1}, [f"{MAX_TRIALS + 1} trials", f"at most {MAX_TRIALS}"]),
        ({**base, "seeds": 100_000_000}, ["100000000 trials", f"at most {MAX_TRIALS}"]),
        (  # the product: 2 algos x 101 alphas x 50 seeds
            {
                "env": CARTPOLE,
                "algo": ["q-learning", "sarsa"],
                "seeds": 50,
                "overrides": {"alpha": [round(0.001 + i / 200, 4) for i in range(101)]},
            },
            ["10100 trials (2 algos x 101 alpha x 50 seeds)", f"at most {MAX_TRIALS}"],
        ),
        ({**base, "seeds": list(range(MAX_TRIALS + 1))}, ["seeds lists 10001 values"]),
        ({**base, "seeds": [2**32]}, ["seeds must be integers in [0, 4294967295]"]),
        (  # an estimator sweep counts its axes the same way
            {"estimate": {"noise_scale": [0.5 + i / 100 for i in range(200)]}, "seeds": 60},
            ["12000 trials (200 noise_scale x 60 seeds)"],
        ),
    ]
    for raw, words in cases:
        with pytest.raises(SpecError) as err:
            parse_spec(raw)
        for word in words:
            assert word in str(err.value), (word, str(err.value))
    spec = parse_spec({**base, "seeds": 1, "overrides": SMALL})
    for workers, words in [
        (0, "--workers must be an integer >= 1, got 0"),
        (MAX_WORKERS + 1, f"--workers must be at most {MAX_WORKERS} (local worker processes)"),
        (10**6, f"--workers must be at most {MAX_WORKERS} (local worker processes)"),
    ]:
        with pytest.raises(SpecError) as err:
            run_sweep(spec, tmp_path / "w", workers=workers, log=lambda m: None)
        assert words in str(err.value)
    assert not (tmp_path / "w").exists()


def test_a_spec_or_config_path_that_is_a_directory_says_so(tmp_path, capsys):
    specs = tmp_path / "specs"
    specs.mkdir()
    write_spec(specs / "small.yaml", env=CARTPOLE, algo="q-learning", overrides=SMALL)
    assert main(["sweep", str(specs), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"sweep spec '{specs}' is a directory, not a file (it holds small.yaml)" in err
    assert "does not exist" not in err and "Traceback" not in err
    # a spec's config that is a directory
    spec = write_spec(tmp_path / "c.yaml", env=CARTPOLE, algo="q-learning", config="specs")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert f"config file '{specs}' is a directory, not a file" in capsys.readouterr().err
    # --out that is a file
    taken = tmp_path / "taken"
    taken.write_text("a file")
    assert main(["sweep", str(specs / "small.yaml"), "--out", str(taken)]) == 2
    assert f"--out {taken} is a file, not a directory" in capsys.readouterr().err


def test_a_damaged_sweep_yaml_says_so_and_how_to_recover(tmp_path, small_spec):
    out = tmp_path / "sweep"
    spec = load_spec(small_spec)
    run_sweep(spec, out, workers=2, log=lambda m: None)
    whole = (out / "sweep.yaml").read_bytes()
    # cut anywhere (mid-spec, mid-list of trials, mid-name), emptied, or overwritten
    cuts = [whole[:n] for n in range(0, len(whole), max(1, len(whole) // 23))]
    for damaged in [*cuts, whole[:-3], b"\x00\xff garbage", b"[1, 2"]:
        (out / "sweep.yaml").write_bytes(damaged)
        with pytest.raises(SpecError) as err:
            run_sweep(spec, out, workers=2, log=lambda m: None)
        text = str(err.value)
        assert f"{out / 'sweep.yaml'} is damaged" in text, (damaged, text)
        assert f"delete {out / 'sweep.yaml'} and run the same command again" in text
        assert "another sweep" not in text
    # the recovery it names: the finished trials are kept
    (out / "sweep.yaml").unlink()
    again = run_sweep(spec, out, workers=2, log=lambda m: None)
    assert (again.kept, again.ran, again.done) == (4, 0, 4)
    assert (out / "sweep.yaml").read_bytes() == whole
    # a whole sweep.yaml of another spec is still "another sweep"
    other = load_spec(small_spec)
    other.seeds = [0, 1, 2]
    with pytest.raises(SpecError, match="holds another sweep"):
        run_sweep(other, out, workers=2, log=lambda m: None)


@pytest.mark.parametrize("where", ["trial.json", "checkpoint"])
def test_a_full_disk_in_a_worker_is_one_line_from_the_driver(tmp_path, monkeypatch, capfd, where):
    import errno

    import robolab.training.experiments.sweep
    import robolab.training.runs
    from robolab.fileio import disk_full_error

    module = robolab.training.experiments.sweep if where == "trial.json" else robolab.training.runs
    real = module.atomic_write_text

    def full(path, text):
        # what a worker writes last, or a checkpoint's manifest in the middle of training
        if Path(path).name == TRIAL_FILE or Path(path).parent.name == "checkpoints":
            error = OSError(errno.ENOSPC, "No space left on device", str(path))
            raise disk_full_error(path) from error
        return real(path, text)

    monkeypatch.setattr(module, "atomic_write_text", full)  # the pool forks: workers see it
    spec = write_spec(
        tmp_path / "d.yaml", env=CARTPOLE, algo="q-learning", seeds=3, overrides=SMALL
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 2
    captured = capfd.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert "Traceback" not in captured.err and "Errno" not in captured.err, captured.err
    errors = [line for line in lines if "no space left" in line]
    assert errors == [lines[-1]] and lines[-1].startswith("robolab sweep: error: no space left on ")
    assert str(out / read_trials(out)[0]["trial"]) in lines[-1]
    assert lines[-1].endswith("and run the command again")  # the sweep's command, not train's
    # the sweep stopped at the first such trial; trials.csv says which failed
    assert [r["status"] for r in read_trials(out)] == ["failed", "pending", "pending"]


# -- Ray: reaching a cluster, and losing it --------------------------------------------------------
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("token", [False, True])
def test_ray_address_where_nothing_listens_says_so(tmp_path, monkeypatch, capsys, token):
    pytest.importorskip("ray")
    if token:  # with a token Ray retried for ever; without one it blamed the token
        path = tmp_path / "token"
        path.write_text("0123456789abcdef" * 4)
        monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(path))
    else:
        monkeypatch.delenv("RAY_AUTH_TOKEN_PATH", raising=False)
        monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.ray/auth_token either
    address = f"127.0.0.1:{_free_port()}"
    spec = write_spec(tmp_path / "s.yaml", env=CARTPOLE, algo="q-learning", overrides=SMALL)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--address", address]) == 2
    err = capsys.readouterr().err
    assert (
        f"robolab sweep: error: could not reach a Ray cluster: nothing is listening at {address}"
        in err
    )
    assert "token" not in err.lower() and "Traceback" not in err
    assert not (out / ".sweep-token").exists()
    assert main(["sweep", str(spec), "--out", str(out), "--address", "localhost"]) == 2
    assert "is not HOST:PORT" in capsys.readouterr().err


def test_ray_address_where_no_ray_answers_gives_up_in_time(tmp_path):
    pytest.importorskip("ray")
    token = tmp_path / "token"
    token.write_text("0123456789abcdef" * 4)
    # In a process of its own: the connection Ray keeps trying ends with that process.
    script = f"""
import socket, sys, threading
from robolab.training.experiments.sweep import parse_spec, run_sweep
server = socket.socket()  # accepts connections and says nothing, as no Ray head does
server.bind(("127.0.0.1", 0))
server.listen()
threading.Thread(target=lambda: [server.accept() for _ in range(100)], daemon=True).start()
address = "127.0.0.1:%d" % server.getsockname()[1]
spec = parse_spec({{"env": "{CARTPOLE}", "algo": "q-learning", "overrides": {SMALL!r}}})
try:
    run_sweep(spec, {str(tmp_path / "out")!r}, address=address, connect_timeout=3.0)
except RuntimeError as err:
    print(address, "|", err)
"""
    env = dict(os.environ, PYTHONPATH=str(ROOT), RAY_AUTH_TOKEN_PATH=str(token))
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    address, _, text = done.stdout.partition(" | ")
    assert f"the Ray cluster at {address} did not answer within 3 s" in text, done
    assert "ray get-auth-token --generate" in text and "RAY_AUTH_TOKEN_PATH" in text
    assert not (tmp_path / "out" / ".sweep-token").exists()


@pytest.mark.slow
def test_a_head_that_dies_mid_sweep_ends_with_robolabs_summary(tmp_path, ray_head):
    # Two short trials finish; two long ones (100,000 episodes: minutes) are under way when
    # the head is killed. Ray alone ended the driver a minute later without a summary.
    spec = write_spec(
        tmp_path / "die.yaml",
        env=CARTPOLE,
        algo="q-learning",
        seeds=2,
        overrides={"episodes": [20, 100_000], "eval_every": 0, "max_episode_steps": 20},
    )
    out = tmp_path / "sweep"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    command = [sys.executable, "-m", "robolab.cli", "sweep", str(spec), "--out", str(out)]
    command += ["--address", ray_head]
    # A driver without the head's token, or with another one, is told how to get it.
    wrong = tmp_path / "wrong-token"
    wrong.write_text("f" * 64)
    for token in (None, wrong):
        other = {k: v for k, v in env.items() if k != "RAY_AUTH_TOKEN_PATH"}
        other["HOME"] = str(tmp_path)  # no ~/.ray/auth_token
        if token is not None:
            other["RAY_AUTH_TOKEN_PATH"] = str(token)
        refused = subprocess.run(command, env=other, capture_output=True, text=True, timeout=300)
        assert refused.returncode == 2, refused.stderr
        assert f"the Ray cluster at {ray_head} refused this driver's authentication token" in (
            refused.stderr
        )
        assert "ray get-auth-token --generate" in refused.stderr
        assert "Traceback" not in refused.stderr
    proc = subprocess.Popen(
        command,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for(lambda: sum(r["status"] == "done" for r in read_trials(out)) >= 2)
        _wait_for(lambda: len(_training(out)) >= 3)  # a long trial under way
        ray_head.kill()
        stdout, stderr = proc.communicate(timeout=120)  # Ray would end it after 60 s
    finally:
        proc.kill()
    assert proc.returncode == 1, stderr
    assert f"sweep stopped: the Ray cluster at {ray_head} went away" in stdout
    assert "2 of 4 trials done" in stdout and "run the same command again to resume" in stdout
    assert [r["status"] for r in read_trials(out)] == ["done", "done", "interrupted", "interrupted"]
    assert not (out / ".sweep-token").exists()
    assert "Traceback" not in stderr


def test_trials_that_die_with_their_head_stop_the_sweep_with_its_reason(tmp_path, monkeypatch):
    """When every running trial fails because its node died and the head's port refuses
    connections, the sweep stops with the cluster named, whichever comes first (a test of the
    order, with a stand-in for Ray: on a real cluster the tasks can fail before the port is
    next looked at)."""
    import types

    from robolab.training.experiments import sweep as sweep_module

    class NodeDiedError(Exception):
        pass

    class FakeRay:
        exceptions = types.SimpleNamespace(NodeDiedError=NodeDiedError)

        def is_initialized(self) -> bool:
            return True  # connected already: nothing to start or shut down

        def remote(self, **_: object):
            return lambda fn: types.SimpleNamespace(remote=lambda *a: object())

        def wait(self, refs, num_returns, timeout):
            return refs[:num_returns], refs[num_returns:]

        def get(self, ref):
            raise NodeDiedError("the node running this task died")

        def cancel(self, ref, force=False) -> None:
            pass

    monkeypatch.setattr(sweep_module, "_import_ray", lambda: FakeRay())
    monkeypatch.setattr(
        sweep_module, "_unreachable", lambda address, timeout: "nothing is listening at it"
    )
    rows = []
    todo = [sweep_module.Trial(i, CARTPOLE, "q-learning", i) for i in range(2)]
    stopped = sweep_module._run_ray(
        tmp_path, todo, "127.0.0.1:1", lambda t, row: rows.append(row), ship=False
    )
    assert stopped == "the Ray cluster at 127.0.0.1:1 went away (nothing is listening at it)"
    assert [r["status"] for r in rows] == ["interrupted", "interrupted"]
