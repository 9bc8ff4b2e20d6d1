"""Independent Q-learning on TeamGrid: one table per robot, an ordinary run, evaluate vs the plan."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from robolab.cli import main
from robolab.envs.team_grid import TeamGridEnv
from robolab.training.config import resolve
from robolab.training.tabular.agents import TabularAgent
from robolab.training.tabular.team import greedy_team_episode, team_episode, train_team_tabular

# Three tiles in a row above the entrance: two robots need 4 moves each by the plan (one
# each way), but they leave the doorway one after another, so the team needs 5 steps.
TINY = "#####\n#...#\n##E##\n"


@pytest.fixture
def room(tmp_path):
    path = tmp_path / "tiny.txt"
    path.write_text(TINY)
    return path


def test_team_episode_trains_one_table_per_robot():
    env = TeamGridEnv(robots=2, layout=TINY, observation="frontier", max_steps=50)
    config = resolve("robolab/TeamGrid-v0", "q-learning", overrides={"env_kwargs": {}})
    from robolab.training.tabular.loop import make_tabular_agent

    n = env.observation_space("robot_0").n
    agents = [make_tabular_agent(config, n, 4) for _ in range(2)]
    out = team_episode(env, agents)
    # every robot learnt from every step it was in the room, into its own table
    assert max(a.t for a in agents) == out["length"] and min(a.t for a in agents) >= 1
    q0, q1 = (a.Q.to_arrays()["values"] for a in agents)
    assert q0.shape == q1.shape == (n, 4) and not np.array_equal(q0, q1)


def test_cli_train_and_evaluate_a_team_run_against_the_plan(tmp_path, room, capsys):
    runs_root = tmp_path / "runs"
    argv = ["train", "--env", "robolab/TeamGrid-v0", "--algo", "q-learning", "--runs"]
    argv += [str(runs_root), "--episodes", "80", "--json", "env_kwargs.robots=2"]
    argv += [f"env_kwargs.layout={room}", "eval_every=10", "max_episode_steps=40"]
    argv += ["epsilon_decay=0.95"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    run = summary["run"]
    assert summary["episodes"] == 80 and summary["env"] == "robolab/TeamGrid-v0"
    with open(f"{run}/metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 80 and sum(int(r["length"]) for r in rows) == summary["timesteps"]
    with open(f"{run}/eval.csv") as f:
        assert len(list(csv.DictReader(f))) == 8
    for name in ("q_table_robot_0", "q_table_robot_1", "q_table_best_robot_0"):
        assert TabularAgent.load(f"{run}/{name}.npz").n_actions == 4
    assert main(["evaluate", run, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["robots"] == 2 and result["plan_makespan"] == 4 and result["plan_optimal"]
    assert result["finished"] and result["coverage"] == 1.0
    assert result["makespan"] >= 5 and result["makespan_ratio"] == result["makespan"] / 4
    assert [w[0] for w in result["walks"].values()] == [[2, 2], [2, 2]]
    assert main(["evaluate", run]) == 0
    assert "exact team plan 4 (optimal)" in capsys.readouterr().out
    assert main(["train", "--resume", run]) == 2
    assert "cannot be resumed" in capsys.readouterr().err


def test_greedy_team_of_the_best_tables_is_what_eval_csv_recorded(tmp_path, room):
    config = resolve(
        "robolab/TeamGrid-v0",
        "q-learning",
        episodes=40,
        overrides={"env_kwargs": {"layout": str(room)}, "eval_every": 20, "max_episode_steps": 30},
    )
    result = train_team_tabular(config, runs_root=tmp_path, progress=False)
    agents = [TabularAgent.load(result.run / f"q_table_best_robot_{i}.npz") for i in range(2)]
    env = TeamGridEnv(robots=2, layout=TINY, observation="frontier", max_steps=30)
    replay = greedy_team_episode(env, agents)
    assert replay["steps"] == result.best_eval["steps"]
    assert replay["coverage"] == result.best_eval["coverage"]


def test_team_runs_refuse_dyna_planning(tmp_path):
    config = resolve(
        "robolab/TeamGrid-v0", "q-learning", overrides={"planning": "dyna", "episodes": 2}
    )
    with pytest.raises(ValueError, match="planning=none"):
        train_team_tabular(config, runs_root=tmp_path / "runs", progress=False)
    assert not (tmp_path / "runs").exists()


def test_a_sweep_trains_team_runs(tmp_path, room):
    from robolab.training.experiments.sweep import parse_spec, read_trials, run_sweep

    overrides = {"env_kwargs": {"layout": str(room)}, "episodes": 10, "eval_every": 5}
    overrides["max_episode_steps"] = 20
    spec = parse_spec(
        {"env": "robolab/TeamGrid-v0", "algo": "q-learning", "seeds": 1, "overrides": overrides}
    )
    result = run_sweep(spec, tmp_path / "sweep", workers=1, log=lambda m: None)
    rows = read_trials(tmp_path / "sweep")
    assert result.done == 1 and rows[0]["status"] == "done" and int(rows[0]["train_episodes"]) == 10
    trial = tmp_path / "sweep" / rows[0]["trial"]
    assert (trial / "q_table_best_robot_1.npz").is_file()


def test_a_sweep_spec_names_team_ids_with_did_you_mean():
    from robolab.training.experiments.spec import SpecError
    from robolab.training.experiments.sweep import parse_spec

    spec = parse_spec({"env": ["robolab/TeamGrid-v0", "TeamCleaner-v0"], "algo": "ppo"})
    assert spec.envs == ["robolab/TeamGrid-v0", "TeamCleaner-v0"]
    with pytest.raises(SpecError, match="did you mean 'robolab/TeamGrid-v0'"):
        parse_spec({"env": "robolab/TeamGird-v0", "algo": "q-learning"})


@pytest.mark.slow  # trains, renders and reports: several seconds
def test_render_report_and_compare_a_team_sweep(tmp_path, room, capsys):
    from robolab.training.experiments.report import write_report
    from robolab.training.experiments.sweep import parse_spec, read_trials, run_sweep

    overrides = {"env_kwargs": {"layout": str(room)}, "episodes": 20, "eval_every": 10}
    overrides["max_episode_steps"] = 20
    spec = parse_spec(
        {"env": "robolab/TeamGrid-v0", "algo": "q-learning", "seeds": 2, "overrides": overrides}
    )
    sweep = tmp_path / "sweep"
    assert run_sweep(spec, sweep, workers=1, log=lambda m: None).done == 2
    run = sweep / read_trials(sweep)[0]["trial"]
    # robolab render RUN: the greedy team of the best tables, one frame a step and the first
    out = tmp_path / "team.mp4"
    assert main(["render", str(run), "--out", str(out), "--json"]) == 0
    video = json.loads(capsys.readouterr().out)
    steps = video["episodes"][0]["steps"]
    assert out.stat().st_size > 0 and video["frames"] == steps + 1 and 1 <= steps <= 20
    assert main(["render", str(run), "--layout", "seed-room-a"]) == 2
    assert "drop --layout" in capsys.readouterr().err
    # robolab report RUN: its page with the video of the best policy
    page = write_report(run, progress=lambda m: None)
    assert "<video" in page.read_text() and (run / "video.mp4").is_file()
    # robolab compare SWEEP: one group (env, algo) of the two seeds
    assert main(["compare", str(sweep), "--reps", "100", "--json"]) == 0
    groups = json.loads(capsys.readouterr().out)["groups"]
    assert len(groups) == 1 and next(iter(groups.values()))["runs"] == 2
