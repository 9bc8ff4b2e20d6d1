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
from training.config import ConfigError, parse_overrides, resolve
from training.discretize import Bins, DiscretizeAction, DiscretizeObservation, tabular_env

REPO = Path(__file__).resolve().parents[2]


def _train(tmp_path, capsys, *argv: str) -> dict:
    code = main(["train", "--runs", str(tmp_path / "runs"), "--json", *argv])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def test_train_writes_a_complete_run_that_evaluate_and_render_accept(tmp_path, capsys) -> None:
    summary = _train(
        tmp_path,
        capsys,
        "--env",
        "robolab/CartPole-v0",
        "--algo",
        "q-learning",
        "--episodes",
        "60",
        "--seed",
        "3",
        "eval_every=20",
        "eval_episodes=2",
    )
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
    assert (
        main(
            [
                "render",
                "--policy",
                str(run),
                "--out",
                str(video),
                "--max-steps",
                "30",
                "--width",
                "96",
                "--height",
                "64",
                "--json",
            ]
        )
        == 0
    )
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
        (["--env", "robolab/CartPole-v0", "--algo", "dqn-lite"], "unknown algorithm 'dqn-lite'"),
        (["--env", "robolab/Nope-v0", "--algo", "sarsa"], "unknown env 'robolab/Nope-v0'"),
        (
            ["--env", "robolab/CartPole-v0", "--algo", "sarsa", "epsilom=0.2"],
            "no setting 'epsilom' (did you mean 'epsilon'?)",
        ),
        (
            ["--env", "robolab/CartPole-v0", "--algo", "sarsa", "epsilon=1.5"],
            "epsilon must be a number in [0, 1], got 1.5",
        ),
        (
            ["--env", "robolab/CartPole-v0", "--algo", "n-step-sarsa", "n=0"],
            "n must be an integer >= 1, got 0",
        ),
        (
            ["--env", "robolab/CartPole-v0", "--algo", "sarsa", "bins.bins=[3,0,3,6]"],
            "bins.bins must be integers >= 1",
        ),
        (
            ["--env", "robolab/CartPole-v0", "--algo", "sarsa", "alpha=fast"],
            "alpha must be a number in (0, 1], got 'fast'",
        ),
        (
            ["--env", "robolab/CartPole-v0", "--algo", "sarsa", "--episodes", "0"],
            "episodes must be an integer >= 1",
        ),
        (
            ["--env", "robolab/GridRoom-v0", "--algo", "sarsa", "env_kwargs.layout=nowhere"],
            "no layout named 'nowhere'",
        ),
    ],
)
def test_bad_input_fails_before_training(argv, message, tmp_path, capsys) -> None:
    assert main(["train", "--runs", str(tmp_path / "runs"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()  # nothing was trained or written


def test_evaluate_refuses_what_is_not_a_run(tmp_path, capsys) -> None:
    assert main(["evaluate", str(tmp_path)]) == 2
    assert "is not a run directory" in capsys.readouterr().err


def test_ctrl_c_keeps_the_q_table_and_the_metrics(tmp_path) -> None:
    runs = tmp_path / "runs"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robolab.cli",
            "train",
            "--env",
            "robolab/CartPole-v0",
            "--algo",
            "q-learning",
            "--episodes",
            "100000",
            "--runs",
            str(runs),
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    deadline = time.monotonic() + 60
    metrics = None
    while time.monotonic() < deadline:
        found = list(runs.glob("*/metrics.csv"))
        if found and len(found[0].read_text().splitlines()) > 20:
            metrics = found[0]
            break
        time.sleep(0.2)
    assert metrics is not None, "training did not start"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "interrupted after" in out
    run = metrics.parent
    rows = len(metrics.read_text().splitlines()) - 1
    assert rows > 20
    from training.tabular import TabularAgent

    agent = TabularAgent.load(run / "q_table.npz")
    assert agent.episode == rows  # every finished episode is in both the table and the CSV
    assert (run / "learning_curve.png").is_file()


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
