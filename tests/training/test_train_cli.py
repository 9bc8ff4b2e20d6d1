"""`robolab train`, `evaluate` and `render` on tabular runs; bad input; Ctrl-C."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robolab.cli import main
from robolab.training.config import ConfigError, parse_overrides, resolve
from robolab.training.tabular.discretize import (
    Bins,
    DiscretizeAction,
    DiscretizeObservation,
    tabular_env,
)
from tests.processes import default_sigint

from .at_episode import KILL_9, at_episode

REPO = Path(__file__).resolve().parents[2]


def _train(tmp_path, capsys, *argv: str) -> dict:
    code = main(["train", "--runs", str(tmp_path / "runs"), "--json", *argv])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def _argv(env: str, algo: str, *rest: str) -> list[str]:
    """`--env robolab/ENV --algo ALGO` and the rest of a `train` command line."""
    return ["--env", f"robolab/{env}", "--algo", algo, *rest]


def test_train_writes_a_complete_run_that_evaluate_and_render_accept(tmp_path, capsys) -> None:
    argv = _argv("CartPole-v0", "q-learning", "--episodes", "60", "--seed", "3")
    summary = _train(tmp_path, capsys, *argv, "eval_every=20", "eval_episodes=2")
    run = Path(summary["run"])
    assert run.name.startswith("CartPole-v0__q-learning__3__")
    for name in ("config.yaml", "metrics.csv", "eval.csv", "q_table.npz", "learning_curve.png"):
        assert (run / name).is_file(), name
    with (run / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 60 and list(rows[0]) == [
        "episode",
        "return",
        "length",
        "epsilon",
        "wall_time",
        "timesteps",
    ]
    assert int(rows[-1]["timesteps"]) == summary["timesteps"]
    assert float(rows[0]["epsilon"]) == 1.0 > float(rows[-1]["epsilon"])
    assert (run / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    assert main(["evaluate", str(run), "--episodes", "5", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 5 and result["success_rate"] is not None
    assert result["mean_return"] > 9  # any greedy table keeps the pole up for a few steps
    video = tmp_path / "greedy.mp4"
    render = ["render", "--policy", str(run), "--out", str(video), "--max-steps", "30"]
    assert main([*render, "--width", "96", "--height", "64", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] <= 31 and video.is_file()


def test_train_on_the_grid_and_the_discrete_cleaner(tmp_path, capsys) -> None:
    summary = _train(
        tmp_path,
        capsys,
        "--env",
        "robolab/GridRoom-v0",
        "--algo",
        "sarsa",
        "--episodes",
        "30",
        "env_kwargs.layout=seed-room-wind",
        "env_kwargs.task=coverage",
        "env_kwargs.observation=frontier",
    )
    assert summary["episodes"] == 30
    summary = _train(
        tmp_path,
        capsys,
        "--env",
        "robolab/CleanerDiscrete-v0",
        "--algo",
        "q-learning",
        "--episodes",
        "2",
        "max_episode_steps=5",
        "eval_every=2",
        "eval_episodes=1",
    )
    assert summary["timesteps"] == 10
    assert main(["evaluate", summary["run"], "--episodes", "1", "--json"]) == 0
    assert "mean_coverage" in json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(
    "argv, message",
    [
        (_argv("CartPole-v0", "dqn-lite"), "unknown algorithm 'dqn-lite'"),
        (_argv("Nope-v0", "sarsa"), "unknown env 'robolab/Nope-v0'"),
        (
            _argv("CartPole-v0", "sarsa", "epsilom=0.2"),
            "no setting 'epsilom' (did you mean 'epsilon'?)",
        ),
        (
            _argv("CartPole-v0", "sarsa", "epsilon=1.5"),
            "epsilon must be a number in [0, 1], got 1.5",
        ),
        (_argv("CartPole-v0", "n-step-sarsa", "n=0"), "n must be an integer >= 1, got 0"),
        (
            _argv("CartPole-v0", "sarsa", "bins.bins=[3,0,3,6]"),
            "bins.bins[1] must be an integer >= 1, got 0",
        ),
        # nested settings are checked as the top-level ones are, each against what takes it
        (
            _argv("CartPole-v0", "sarsa", "bins.bin=[2,2,2,2]"),
            "bins has no key 'bin' (did you mean 'bins'?); it takes low, high and bins",
        ),
        (_argv("CartPole-v0", "sarsa", "bins.nosuch=3"), "bins has no key 'nosuch'; it takes"),
        (
            _argv("CartPole-v0", "sarsa", "bins={edges: [[0.0]], low: [0.0]}"),
            "bins takes edges, or low, high and bins, not both",
        ),
        (
            _argv("CartPole-v0", "sarsa", "bins.low=[0,0]"),
            "bins.low must be a list of 4 numbers (one per entry of bins.bins), got [0, 0]",
        ),
        (
            _argv("CartPole-v0", "sarsa", "bins={edges: [[0.0], [0.1, 0.0]]}"),
            "bins.edges[1] must be strictly increasing, got [0.1, 0.0]",
        ),
        (
            _argv("CartPole-v0", "sarsa", "bins={low: [0], high: [1], bins: [2]}"),
            "bins have 1 dimensions but the observation is Box(",
        ),
        (
            _argv("GridRoom-v0", "sarsa", "bins={low: [0], high: [1], bins: [2]}"),
            "bins: robolab/GridRoom-v0 needs no bins",
        ),
        (
            _argv("CartPole-v0", "sarsa", "env_kwargs.tsk=swingup"),
            "env_kwargs: robolab/CartPole-v0 has no argument 'tsk' (did you mean 'task'?); "
            "it takes task, action_type,",
        ),
        (
            _argv("CleanerMaps-v0", "sarsa", "env_kwargs.rewards.clen=1"),
            "unknown reward weight 'clen' (did you mean 'clean'?)",
        ),
        (
            _argv("CartPole-v0", "sarsa", "algos.q-lerning.alpha=0.5"),
            "algos has no algorithm 'q-lerning' (did you mean 'q-learning'?)",
        ),
        (
            _argv("CartPole-v0", "sarsa", "algos.q-learning.alfa=0.5"),
            "(algos.q-learning): there is no setting 'alfa' (did you mean 'alpha'?)",
        ),
        (
            _argv(
                "CartPole-v0",
                "sarsa",
                "env_wrapper={robolab.estimation.observe:CartPoleEstimate: {observ: raw}}",
            ),
            "env_wrapper robolab.estimation.observe:CartPoleEstimate has no argument 'observ' "
            "(did you mean 'observe'?)",
        ),
        (_argv("TeamGrid-v0", "sarsa", "env_kwargs.robts=2"), "(did you mean 'robots'?)"),
        (
            _argv("CartPole-v0", "sarsa", "alpha=fast"),
            "alpha must be a number in (0, 1], got 'fast'",
        ),
        (_argv("CartPole-v0", "sarsa", "--episodes", "0"), "episodes must be an integer >= 1"),
        (_argv("GridRoom-v0", "sarsa", "env_kwargs.layout=nowhere"), "no layout named 'nowhere'"),
        (
            _argv("CartPole-v0", "q-learning", "--seed", "-1"),
            "--seed must be an integer >= 0, got -1",
        ),
        (
            _argv("CartPole-v0", "q-learning", "alpha=[1,"),
            "override 'alpha=[1,': '[1,' is not a YAML value",
        ),
        (
            _argv("CartPole-v0", "q-learning", "gamma=.nan"),
            "gamma must be a number in [0, 1], got nan",
        ),
        (_argv("CartPole-v0", "sarsa", "q_init=.inf"), "q_init must be a finite number, got inf"),
    ],
)
def test_bad_input_fails_before_training(argv, message, tmp_path, capsys) -> None:
    assert main(["train", "--runs", str(tmp_path / "runs"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()  # nothing was trained or written


def test_a_config_file_that_is_not_yaml_is_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("alpha: [1,\n")
    argv = ["train", "--runs", str(tmp_path / "runs"), "--env", "robolab/CartPole-v0"]
    assert main([*argv, "--algo", "q-learning", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad} is not valid YAML" in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()


def test_a_run_that_fails_before_training_leaves_no_directory(tmp_path, monkeypatch) -> None:
    from robolab.fileio import DiskFullError, disk_full_error
    from robolab.training import runs
    from robolab.training.tabular.loop import train_tabular

    def full(run, config):
        raise disk_full_error(run / runs.CONFIG)

    monkeypatch.setattr(runs, "save_config", full)
    with pytest.raises(DiskFullError):
        train_tabular(resolve("robolab/CartPole-v0", "sarsa", episodes=2), tmp_path, False)
    assert list(tmp_path.iterdir()) == []


def test_evaluate_refuses_what_is_not_a_run(tmp_path, capsys) -> None:
    assert main(["evaluate", str(tmp_path)]) == 2
    assert "is not a run directory" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    runs = tmp_path_factory.mktemp("runs")
    argv = _argv("CartPole-v0", "sarsa", "--episodes", "2")
    assert main(["train", "--runs", str(runs), "--json", *argv]) == 0
    return next(runs.iterdir())


def _not_a_table(path: Path, kind: str) -> None:
    if kind == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(100))
    elif kind == "another npz":
        with path.open("wb") as f:  # (savez would add .npz to model.zip)
            np.savez(f, x=np.zeros(3))
    else:  # text
        path.write_text("episode,return\n")


@pytest.mark.parametrize("kind", ["random bytes", "another npz", "text"])
@pytest.mark.parametrize("command", ["evaluate", "render"])
@pytest.mark.parametrize("name", ["garbage.npz", "model.zip"])
def test_a_file_that_is_no_policy_says_what_it_is_and_what_a_policy_can_be(
    kind, command, name, tmp_path, tiny_run, capsys
) -> None:
    outside = tmp_path / name
    _not_a_table(outside, kind)
    argv = [command, str(outside)] if command == "evaluate" else [command, "--policy", str(outside)]
    assert main([*argv, "--out", str(tmp_path / "v.mp4")] if command == "render" else argv) == 2
    err = capsys.readouterr().err
    assert f"{outside} is a file outside any run directory (no config.yaml beside it)" in err
    assert "give a built-in name (random, lqr," in err and "a run directory that" in err
    assert "is not a run directory" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("kind", "words"),
    [
        ("random bytes", "is not a readable Q-table: robolab writes a table as a .npz (zip)"),
        ("another npz", "is a .npz archive but not a robolab Q-table (it holds x, and no config)"),
        ("text", "is not a readable Q-table: robolab writes a table as a .npz (zip)"),
    ],
)
def test_a_file_in_a_tabular_run_that_is_no_table_says_so(kind, words, tiny_run, capsys) -> None:
    inside = tiny_run / "garbage.npz"
    _not_a_table(inside, kind)
    try:
        assert main(["evaluate", str(inside), "--episodes", "1"]) == 2
    finally:
        inside.unlink()
    err = capsys.readouterr().err
    assert f"{inside} {words}" in err and "pickled" not in err


def _start_training(
    runs: Path, cwd: Path, *extra: str, kill_9_at: int | None = None
) -> subprocess.Popen:
    """``robolab train`` as a process; ``kill_9_at=N``: it SIGKILLs itself as episode N begins."""
    robolab = [sys.executable, "-m", "robolab.cli"]
    if kill_9_at is not None:
        robolab = at_episode(kill_9_at, KILL_9)
    return subprocess.Popen(
        [
            *robolab,
            "train",
            *_argv("CartPole-v0", "q-learning", "--runs", str(runs), *extra),
        ],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        preexec_fn=default_sigint,
    )


def _wait_for_rows(proc: subprocess.Popen, runs: Path, rows: int) -> Path:
    deadline = time.monotonic() + 180  # generous: CI machines can be busy
    while time.monotonic() < deadline and proc.poll() is None:
        found = list(runs.glob("*/metrics.csv"))
        if found and len(found[0].read_text().splitlines()) > rows:
            return found[0]
        time.sleep(0.1)
    proc.kill()
    out, err = proc.communicate()
    raise AssertionError(f"training did not get to {rows} episodes: {err[-2000:]}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_keeps_the_q_table_the_metrics_and_a_checkpoint(tmp_path, sig) -> None:
    runs = tmp_path / "runs"
    proc = _start_training(runs, tmp_path, "--episodes", "100000")
    metrics = _wait_for_rows(proc, runs, 20)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    said = int(out.split("interrupted after ")[1].split()[0])
    run = metrics.parent
    rows = len(metrics.read_text().splitlines()) - 1
    assert said == rows > 20  # what it says is what metrics.csv holds
    from robolab.training.tabular.agents import TabularAgent, read_extra

    agent = TabularAgent.load(run / "q_table.npz")
    assert agent.episode == rows  # every finished episode is in both the table and the CSV
    newest = sorted((run / "checkpoints").glob("*_agent.npz"))[-1]
    assert read_extra(newest)["episode"] == rows
    assert (run / "learning_curve.png").is_file()
    assert f"resume with: robolab train --resume {run}" in out


def test_config_layers_and_overrides(tmp_path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text("alpha: 0.3\nalgos:\n  sarsa:\n    gamma: 0.9\n")
    config = resolve(
        "robolab/CartPole-v0",
        "sarsa",
        config_file=path,
        overrides=parse_overrides(["epsilon_end=0.05", "bins.bins=[1,6,1,6]"]),
    )
    assert config.alpha == 0.3 and config.gamma == 0.9 and config.epsilon_end == 0.05
    assert config.bins["bins"] == [1, 6, 1, 6] and config.bins["low"][0] == -2.4  # merged
    with pytest.raises(ConfigError, match="not key=value"):
        parse_overrides(["alpha"])


def test_bins_round_trip_and_clipping() -> None:
    bins = Bins.uniform([-1.0, 0.0], [1.0, 10.0], [4, 5])
    assert bins.shape == (4, 5) and bins.n == 20
    assert bins.digitize(np.array([-0.9, 0.5])) == (0, 0)
    assert bins.digitize(np.array([-50.0, 50.0])) == (0, 4)  # clipped into the end bins
    assert bins.digitize(np.array([0.1, 4.1])) == (2, 2)
    for i in range(bins.n):
        assert bins.ravel(bins.unravel(i)) == i
    assert bins.index(np.array([0.6, 9.0])) == bins.ravel((3, 4))
    with pytest.raises(ValueError, match="bins\\[1\\] must be an integer >= 1"):
        Bins.uniform([0, 0], [1, 1], [2, 0])


def test_wrappers_turn_box_spaces_into_discrete_ones() -> None:
    env = tabular_env("robolab/CartPoleSwingup-v0", action_levels=5)
    assert isinstance(env, DiscretizeAction) and isinstance(env.env, DiscretizeObservation)
    assert env.action_space.n == 5
    np.testing.assert_allclose(env.table.ravel(), [-1.0, -0.5, 0.0, 0.5, 1.0])
    obs, _ = env.reset(seed=0)
    assert 0 <= obs < env.observation_space.n
    obs, *_ = env.step(4)
    assert env.unwrapped.data.ctrl[0] == 1.0


# -- best policy, checkpoints, resume, lock ---------------------------------------------------------
SMALL = ["eval_every=10", "eval_episodes=2", "checkpoint_every=7"]


def _metrics(run: Path, name: str = "metrics.csv") -> list[dict[str, str]]:
    with (run / name).open() as f:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(f)]


def _small_config(episodes: int = 60, seed: int = 5, algo: str = "q-learning"):
    from robolab.training.config import parse_overrides

    return resolve(
        "robolab/CartPole-v0", algo, overrides=parse_overrides(SMALL), episodes=episodes, seed=seed
    )


def test_a_run_hands_back_its_best_evaluation_and_final_on_request(tmp_path, capsys) -> None:
    from robolab.training.evaluate import evaluate
    from robolab.training.policies import load_policy
    from robolab.training.tabular.agents import TabularAgent, read_extra

    argv = _argv("CartPole-v0", "q-learning", "--episodes", "60", "--seed", "5")
    summary = _train(tmp_path, capsys, *argv, *SMALL)
    run = Path(summary["run"])
    evals = [float(r["mean_return"]) for r in _metrics(run, "eval.csv")]
    best = 10 * (int(np.argmax(evals)) + 1)  # the first of the highest evaluations
    assert (
        read_extra(run / "q_table_best.npz")["episode"] == best == summary["best_eval"]["episode"]
    )
    assert summary["best_eval"]["mean_return"] == max(evals)
    assert TabularAgent.load(run / "q_table_best.npz").episode == best
    assert TabularAgent.load(run / "q_table.npz").episode == 60

    figures = {}
    for which in ("best", "final"):
        assert (
            main(
                ["evaluate", str(run), "--episodes", "5", "--json"]
                + (["--final"] if which == "final" else [])
            )
            == 0
        )
        figures[which] = json.loads(capsys.readouterr().out)
        env, policy = load_policy(run, which=which)
        assert figures[which]["mean_return"] == evaluate(env, policy, 5)["mean_return"]
    assert figures["best"]["policy_file"].endswith("q_table_best.npz")
    assert figures["final"]["policy_file"].endswith("q_table.npz")
    assert figures["best"]["which"] == "best" and figures["final"]["which"] == "final"


def _sigterm_at(monkeypatch, episode: int) -> None:
    from robolab.training.tabular import loop as train

    real, count = train.run_episode, [0]

    def run_episode(env, agent):
        count[0] += 1
        if count[0] == episode:  # arrives mid-episode
            os.kill(os.getpid(), signal.SIGTERM)
        return real(env, agent)

    monkeypatch.setattr(train, "run_episode", run_episode)


@pytest.mark.parametrize("algo", ["q-learning", "mc-off-policy"])
def test_sigterm_then_resume_writes_what_an_uninterrupted_run_writes(
    tmp_path, monkeypatch, algo
) -> None:
    from robolab.training.tabular.agents import TabularAgent
    from robolab.training.tabular.loop import resume_tabular, train_tabular

    whole = train_tabular(_small_config(algo=algo), tmp_path / "a", progress=False)
    with monkeypatch.context() as m:
        _sigterm_at(m, 33)
        cut = train_tabular(_small_config(algo=algo), tmp_path / "b", progress=False)
    assert cut.interrupted and cut.episodes == 33 == len(_metrics(cut.run))
    again = resume_tabular(cut.run, progress=False)
    assert again.resumed_from == 33 and again.episodes == 60
    assert _metrics(again.run) == _metrics(whole.run)  # every column but wall_time
    assert _metrics(again.run, "eval.csv") == _metrics(whole.run, "eval.csv")
    assert again.best_eval == whole.best_eval
    for name in ("q_table.npz", "q_table_best.npz"):
        a, b = TabularAgent.load(whole.run / name), TabularAgent.load(again.run / name)
        np.testing.assert_array_equal(a.Q.to_arrays()["values"], b.Q.to_arrays()["values"])


@pytest.mark.slow
def test_kill_9_then_resume_writes_what_an_uninterrupted_run_writes(tmp_path) -> None:
    from robolab.training.tabular.loop import resume_tabular, train_tabular

    runs = tmp_path / "runs"
    argv = ["--episodes", "200", "--seed", "5", *SMALL]
    proc = _start_training(runs, tmp_path, *argv, kill_9_at=41)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == -signal.SIGKILL, err
    (run,) = runs.iterdir()
    assert len(_metrics(run)) == 40  # every row whole and flushed as its episode ended
    again = resume_tabular(run, progress=False)
    whole = train_tabular(_small_config(episodes=200), tmp_path / "whole", progress=False)
    assert again.resumed_from == 35  # the last checkpoint (every 7 episodes) before the kill
    assert _metrics(again.run) == _metrics(whole.run)
    assert _metrics(again.run, "eval.csv") == _metrics(whole.run, "eval.csv")


def test_a_corrupted_checkpoint_is_skipped_for_the_one_before(tmp_path, capsys) -> None:
    from robolab.training.tabular.loop import resume_tabular, train_tabular

    whole = train_tabular(_small_config(episodes=30), tmp_path / "a", progress=False)
    run = train_tabular(_small_config(episodes=30), tmp_path / "b", progress=False).run
    newest = sorted((run / "checkpoints").glob("*_agent.npz"))[-1]  # episode 30
    newest.write_bytes(newest.read_bytes()[:100])
    again = resume_tabular(run, progress=False)
    assert again.resumed_from == 28 and "does not match its SHA-256" in capsys.readouterr().err
    assert _metrics(again.run) == _metrics(whole.run)


def test_a_second_writer_of_a_run_is_refused(tmp_path, capsys) -> None:
    from robolab.training import runs
    from robolab.training.tabular.loop import train_tabular

    run = train_tabular(_small_config(episodes=20), tmp_path, progress=False).run
    before = (run / "metrics.csv").read_bytes()
    with runs.lock(run):  # another process's resume holds the run
        assert main(["train", "--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert "is in use by another robolab process" in err and "Traceback" not in err
    assert (run / "metrics.csv").read_bytes() == before


def test_a_full_disk_keeps_whole_rows_and_says_so(tmp_path, monkeypatch, capsys) -> None:
    import errno

    from robolab.training import runs
    from robolab.training.tabular.loop import resume_tabular

    real = os.write
    state = {"rows": 0}

    def write(fd, data):
        if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")) == "metrics.csv":
            state["rows"] += 1
            if state["rows"] == 26:  # the header, then 24 rows fit, then half a row
                real(fd, data[: len(data) // 2])
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    with monkeypatch.context() as m:
        m.setattr(os, "write", write)
        argv = ["train", "--runs", str(tmp_path), "--env", "robolab/CartPole-v0"]
        code = main([*argv, "--algo", "q-learning", "--episodes", "60", "--seed", "5", *SMALL])
    err = capsys.readouterr().err
    assert code == 2 and "no space left on" in err and "--resume" in err, err
    (run,) = tmp_path.iterdir()
    text = (run / "metrics.csv").read_text()
    assert text.endswith("\n") and len(_metrics(run)) == 24  # whole rows only
    assert not list(run.rglob(".*.part*"))  # no partial files left behind
    whole = _small_config()
    assert runs.load_config(run)["episodes"] == whole.episodes
    again = resume_tabular(run, progress=False)
    assert again.resumed_from == 21 and again.episodes == 60


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda run: (run / "config.yaml").write_text(""), "does not hold a run's settings"),
        (lambda run: (run / "config.yaml").write_text("env: [a,\n"), "is not valid YAML"),
        (
            lambda run: (run / "config.yaml").write_text(
                (run / "config.yaml").read_text().replace("alpha: 0.2", "alpha: fast")
            ),
            "alpha must be a number in (0, 1], got 'fast'",
        ),
        (
            lambda run: (run / "config.yaml").write_text(
                (run / "config.yaml").read_text().replace("- 12", "- 7")
            ),
            "config.yaml was edited",
        ),
    ],
)
def test_resume_of_a_damaged_run_is_one_line(tmp_path, capsys, damage, message) -> None:
    from robolab.training.tabular.loop import train_tabular

    config = _small_config(episodes=10)
    config.alpha = 0.2
    run = train_tabular(config, tmp_path, progress=False).run
    damage(run)
    assert main(["train", "--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


@pytest.mark.parametrize("keep", [0, 100])
def test_evaluate_of_an_empty_or_truncated_table_is_one_line(tmp_path, capsys, keep) -> None:
    from robolab.training.tabular.loop import train_tabular

    run = train_tabular(_small_config(episodes=10), tmp_path, progress=False).run
    for name in ("q_table.npz", "q_table_best.npz"):
        (run / name).write_bytes((run / name).read_bytes()[:keep])
    for flag in ([], ["--final"]):
        assert main(["evaluate", str(run), "--episodes", "1", *flag]) == 2
        err = capsys.readouterr().err
        assert "is not a readable Q-table" in err and "Traceback" not in err


def test_evaluate_and_render_refuse_a_negative_seed(tmp_path, capsys) -> None:
    assert main(["evaluate", "lqr", "--seed", "-1"]) == 2
    assert "--seed must be an integer >= 0, got -1" in capsys.readouterr().err
    assert main(["render", "--policy", "lqr", "--seed", "-3"]) == 2
    assert "--seed must be an integer >= 0, got -3" in capsys.readouterr().err


# Libraries that `robolab train` has no use for, and the parser none at all.
NOT_FOR_TRAIN = ("matplotlib", "pandas", "rliable", "robolab.estimation")
NOT_FOR_THE_PARSER = (*NOT_FOR_TRAIN, "torch", "stable_baselines3", "robolab.training.train")


def _loaded(code: str, modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` (or their submodules) a fresh Python has imported after ``code``."""
    check = (
        f"\nimport json, sys\nprint(json.dumps([m for m in {modules!r} "
        "if any(n == m or n.startswith(m + '.') for n in sys.modules)]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code + check], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.splitlines()[-1])


def test_the_parser_builds_without_the_learning_libraries() -> None:
    code = "from robolab.cli import build_parser\nbuild_parser().parse_args(['envs'])"
    assert _loaded(code, NOT_FOR_THE_PARSER) == []


@pytest.mark.parametrize(
    "argv, unused",
    [
        (
            ["--algo", "q-learning", "--episodes", "20", "eval_every=10", "eval_episodes=1"],
            NOT_FOR_TRAIN,
        ),
        (
            ["--algo", "ppo", "--timesteps", "64", "n_envs=1", "n_steps=32", "batch_size=32"]
            + ["n_epochs=1", "eval_freq=32", "eval_episodes=1", "checkpoint_freq=32"],
            (*NOT_FOR_TRAIN, "robolab.training.tabular"),  # a deep run has no table
        ),
    ],
    ids=["tabular", "deep"],
)
def test_train_loads_no_library_it_does_not_use(tmp_path, argv, unused) -> None:
    runs_root = tmp_path / "runs"
    command = ["train", "--env", "robolab/CartPole-v0", *argv, "--json", "--runs", str(runs_root)]
    code = f"from robolab.cli import main\nassert main({command!r}) == 0"
    assert _loaded(code, unused) == []
    (run,) = runs_root.iterdir()
    assert (run / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_deep_run_hands_back_best_model_by_default_and_model_with_final(tmp_path) -> None:
    from robolab.training import runs
    from robolab.training.policies import policy_source

    run = tmp_path / "CartPole-v0__ppo__0__x"
    run.mkdir()
    runs.save_config(run, {"env": "robolab/CartPole-v0", "algo": "ppo", "seed": 0})
    (run / "policy.json").write_text("{}")
    assert policy_source(run) == run / "policy.json"  # no best yet: the final one
    (run / "best_policy.json").write_text("{}")
    assert policy_source(run) == run / "best_policy.json"
    assert policy_source(run, "final") == run / "policy.json"
    # SB3's pickled files only when trusted (a code-free file there comes first).
    (run / "best_model.zip").write_bytes(b"best")
    (run / "best_policy.json").unlink()
    with pytest.raises(ValueError, match="best_model.zip is a pickle"):
        policy_source(run)
    assert policy_source(run, trust_pickles=True) == run / "best_model.zip"
    with pytest.raises(ValueError, match="which must be 'best' or 'final'"):
        policy_source(run, "last")


def test_render_takes_a_table_file_as_well_as_a_run(tmp_path, capsys) -> None:
    from robolab.training.tabular.loop import train_tabular

    run = train_tabular(_small_config(episodes=10), tmp_path, progress=False).run
    video = tmp_path / "best.gif"
    argv = ["render", "--policy", str(run / "q_table_best.npz"), "--out", str(video)]
    assert main([*argv, "--max-steps", "3", "--width", "32", "--height", "32", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] <= 4 and video.is_file()


# -- damaged files are named, with the line -------------------------------------------------------
# The file, its text, and what report (the lenient reader of runs) and compare (which reads
# evaluations strictly) say of it.
DAMAGE = {
    "a word for a number": (
        "1,2,3,4,5,6,7\nabc,1,1,1,1,1,1\n",
        {"report": "line 3: episode is 'abc', not", "compare": "line 3: its episode is 'abc'"},
    ),
    "too many values": (
        "1,2,3,4,5,6,7,8,9\n",
        {
            "report": "line 2: more values than its 7 columns",
            "compare": "line 2 has 9 fields where the header has 7",
        },
    ),
    "a NUL byte": (
        "1,2,3\x00,4,5,6,7\n",
        {
            "report": "line 2: mean_return is '3\\x00', not a number",
            "compare": "line 2 holds NUL bytes",
        },
    ),
    "not text": (
        b"\xff\xfe\x00",
        {"report": "is not a CSV text file (not UTF-8)", "compare": "line 1 is not UTF-8 text"},
    ),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
@pytest.mark.parametrize("command", ["compare", "report"])
def test_a_damaged_csv_is_named_with_its_line(damage, command, tiny_run, tmp_path, capsys):
    import shutil

    run = tmp_path / tiny_run.name
    shutil.copytree(tiny_run, run)
    text, said = DAMAGE[damage]
    words = said[command]
    head = "episode,timesteps,mean_return,std_return,success_rate,mean_coverage,wall_time\n"
    path = run / "eval.csv"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(head + text)
    out = str(tmp_path / ("out" if command == "compare" else "r.html"))
    extra = ["--no-video"] if command == "report" else ["--plots", "none"]
    assert main([command, str(run), "--out", out, *extra]) == 2
    err = capsys.readouterr().err
    assert f"{path}" in err and words in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("config.yaml", "env: [robolab/CartPole-v0\n", "is not valid YAML (expected ',' or ']'"),
        ("comparison.json", "{bad", "is not valid JSON (Expecting property name enclosed in"),
    ],
)
def test_damaged_yaml_and_json_are_named_with_their_line(name, text, words, tmp_path, capsys):
    folder = tmp_path / "thing"
    folder.mkdir()
    (folder / name).write_text(text)
    assert main(["report", str(folder), "--no-video"]) == 2
    err = capsys.readouterr().err
    assert f"{folder / name} {words}" in err and "line " in err and "<unicode string>" not in err


def test_a_bad_yaml_config_file_is_named_with_its_line_for_tabular_and_deep(tmp_path, capsys):
    bad = tmp_path / "mine.yaml"
    bad.write_text("alpha: [0.1,\n")
    for algo in ("sarsa", "ppo"):
        assert main(["train", *_argv("CartPole-v0", algo), "--config", str(bad)]) == 2
        err = capsys.readouterr().err
        expected = "expected the node content, but found '<stream end>' at line 2, column 1"
        assert f"{bad} is not valid YAML ({expected}); fix the file" in err, err
