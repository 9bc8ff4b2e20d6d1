"""Periodic evaluations of team PPO runs: eval.csv, best_model.zip, and the commands
that read them (evaluate, sweep's trials.csv, compare, report)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robolab.team import TeamPolicy
from robolab.training import runs
from robolab.training.deep.run import EVAL_SEED_OFFSET, resolve_deep, train_deep

SMALL = "######\n#....#\n#....#\n#....#\n##E###"
# 2 robots = 2 SB3 slots: a rollout of 64 steps is 128 timesteps; evaluations every 256.
TINY = {
    "env_kwargs": {"robots": 2, "layout": SMALL, "max_steps": 30},
    "n_envs": 1,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "eval_freq": 256,
    "eval_episodes": 2,
    "checkpoint_freq": 0,
}


def _tiny(n_timesteps: int = 1024, seed: int = 0, **overrides):
    return resolve_deep(
        "robolab/TeamCleaner-v0",
        "ppo",
        n_timesteps=n_timesteps,
        seed=seed,
        overrides={**TINY, **overrides},
    )


@pytest.fixture(scope="module")
def team_run(tmp_path_factory):
    """A tiny team PPO run with four evaluations (trained once for the tests below)."""
    config = _tiny(eval_same_episodes=True)
    result = train_deep(config, runs_root=tmp_path_factory.mktemp("runs"), progress=False)
    return result.run


def _replay(run, which: str, seeds) -> dict:
    """The run's saved policy (``which``) played on ``seeds`` in the run's own team env."""
    from robolab.training.policies import DeepPolicy
    from robolab.training.team_runs import evaluate_team, make_team_env

    env = make_team_env(runs.load_config(run))
    try:
        return evaluate_team(env, TeamPolicy(DeepPolicy(run, which=which)), seeds)
    finally:
        env.close()


def test_a_team_run_writes_an_evaluation_every_eval_freq_timesteps(team_run):
    rows = runs.read_csv(team_run / runs.EVAL)
    assert [r["timesteps"] for r in rows] == [256, 512, 768, 1024]
    for r in rows:
        # The team's coverage of the 12-tile room, and the fraction of the 2 episodes at 95 %.
        assert 0.0 < r["mean_coverage"] <= 1.0 and r["success_rate"] in (0.0, 0.5, 1.0)
        assert np.isfinite(r["mean_return"]) and r["std_return"] >= 0.0
    assert (team_run / "best_model.zip").is_file()
    assert (team_run / "best_vecnormalize.pkl").is_file()
    assert (team_run / "best_policy.json").is_file()  # and its code-free twin
    assert (team_run / "best_policy_normalize.npz").is_file()


def test_best_model_is_the_policy_of_the_best_evaluation(team_run):
    rows = runs.read_csv(team_run / runs.EVAL)
    best = next(r for r in rows if r["mean_return"] == max(x["mean_return"] for x in rows))
    # eval_same_episodes: every evaluation played seeds seed + 10000 and seed + 10001.
    seeds = [EVAL_SEED_OFFSET, EVAL_SEED_OFFSET + 1]
    replayed = _replay(team_run, "best", seeds)
    assert replayed["mean_return"] == pytest.approx(best["mean_return"], abs=1e-9)
    assert replayed["mean_coverage"] == pytest.approx(best["mean_coverage"], abs=1e-9)
    assert replayed["std_return"] == pytest.approx(best["std_return"], abs=1e-9)


def test_evaluation_seeds_follow_eval_same_episodes(tmp_path, monkeypatch):
    import robolab.training.team_runs as team_runs

    real, played = team_runs.evaluate_team, {}

    def record(env, policy, seeds):
        played.setdefault(key, []).append(list(seeds))
        return real(env, policy, seeds)

    monkeypatch.setattr(team_runs, "evaluate_team", record)
    for key, same in (("same", True), ("new", False)):
        config = _tiny(512, seed=3, eval_same_episodes=same)
        train_deep(config, runs_root=tmp_path / key, progress=False)
    base = 3 + EVAL_SEED_OFFSET
    assert played["same"] == [[base, base + 1], [base, base + 1]]
    assert played["new"] == [[base, base + 1], [base + 2, base + 3]]


def test_a_sampling_policy_evaluates_repeatably_and_leaves_training_alone(tmp_path):
    # deterministic: false samples from torch's generator; the evaluation seeds it and puts
    # it back, so the run trains as it would without evaluations.
    with_evals = train_deep(
        _tiny(512, deterministic=False, eval_same_episodes=True), tmp_path / "a", progress=False
    ).run
    without = train_deep(
        _tiny(512, deterministic=False, eval_freq=0), tmp_path / "b", progress=False
    ).run
    returns = [
        [r["return"] for r in runs.read_csv(run / runs.METRICS)] for run in (with_evals, without)
    ]
    assert returns[0] and returns[0] == returns[1]
    rows = runs.read_csv(with_evals / runs.EVAL)
    assert len(rows) == 2 and not (without / runs.EVAL).exists()


def test_target_return_stops_a_team_run_at_its_first_evaluation(tmp_path):
    result = train_deep(_tiny(1024, target_return=-1e9), tmp_path, progress=False)
    assert result.reached_target_at == 256 and result.timesteps == 256
    assert [r["timesteps"] for r in runs.read_csv(result.run / runs.EVAL)] == [256]


@pytest.mark.slow  # trains twice: several seconds
def test_ctrl_c_then_resume_keeps_one_evaluation_per_eval_freq(
    tmp_path, monkeypatch, ctrl_c_after_first_checkpoint
):
    import robolab.training.deep.run as deep

    saved = ctrl_c_after_first_checkpoint
    result = train_deep(_tiny(1024, checkpoint_freq=384), tmp_path, progress=False)
    # The checkpoint at 384 (3 rollouts of 128), stopped at the next step: the evaluation at
    # 256 is kept, nothing later was evaluated.
    assert result.interrupted and saved[0] == 384 and result.timesteps < 512
    assert [r["timesteps"] for r in runs.read_csv(result.run / runs.EVAL)] == [256]
    monkeypatch.undo()
    resumed = deep.resume_deep(result.run, progress=False)
    assert not resumed.interrupted and resumed.timesteps >= 1024
    rows = runs.read_csv(result.run / runs.EVAL)
    assert [r["timesteps"] for r in rows] == [256, 512, 768, 1024]
    assert (result.run / "best_model.zip").is_file()


def test_metrics_have_a_row_per_team_episode(team_run):
    rows = runs.read_csv(team_run / runs.METRICS)
    # 1024 timesteps are 512 team steps (2 robots' slots): 17 whole team episodes of 30 steps
    # (one row each, not one per robot), logged at every 60 timesteps.
    assert len(rows) == 17 and all(r["length"] == 30 for r in rows)
    assert [r["timesteps"] for r in rows] == [60 * (i + 1) for i in range(17)]
    # The eval rows count the team episodes finished before them.
    assert [r["episode"] for r in runs.read_csv(team_run / runs.EVAL)] == [4, 8, 12, 17]


def test_evaluate_plays_best_model_and_final_plays_model(team_run, tmp_path, capsys):
    import shutil

    from robolab.cli import main, run_json

    rows = runs.read_csv(team_run / runs.EVAL)
    best = next(r for r in rows if r["mean_return"] == max(x["mean_return"] for x in rows))
    # robolab evaluate RUN on the run's own evaluation seeds: the best evaluation again.
    args = ["evaluate", str(team_run), "--episodes", "2", "--seed", str(EVAL_SEED_OFFSET)]
    out = run_json(*args)
    assert out["which"] == "best" and out["policy_file"] == str(team_run / "best_policy.json")
    assert out["mean_team_return"] == pytest.approx(best["mean_return"], abs=1e-9)
    assert out["mean_coverage"] == pytest.approx(best["mean_coverage"], abs=1e-9)
    final = run_json(*args, "--final")
    assert final["which"] == "final" and final["policy_file"] == str(team_run / "policy.json")
    replayed = _replay(team_run, "final", [EVAL_SEED_OFFSET, EVAL_SEED_OFFSET + 1])
    assert final["mean_team_return"] == pytest.approx(replayed["mean_return"], abs=1e-9)
    # Which file each reads: damaged final weights stop --final only, damaged best weights
    # the default only.
    for damaged, fails, works in (
        ("policy.safetensors", ["--final"], []),
        ("best_policy.safetensors", [], ["--final"]),
    ):
        copy = tmp_path / damaged
        shutil.copytree(team_run, copy, ignore=shutil.ignore_patterns(".lock"))
        (copy / damaged).write_bytes(b"not a zip")
        copied = ["evaluate", str(copy), "--episodes", "1"]
        assert main([*copied, *fails]) == 2
        assert damaged in capsys.readouterr().err
        assert main([*copied, *works, "--json"]) == 0
        capsys.readouterr()


def test_report_of_a_team_run_shows_its_evaluations(team_run, tmp_path):
    from robolab.training.experiments.report import write_report

    page = write_report(team_run, tmp_path / "report.html", video=False, progress=lambda m: None)
    text = page.read_text()
    assert "Evaluations (4)" in text and "mean_coverage" in text
    assert text.count('alt="learning curve"') == 1
    data = json.loads(text.split('id="report-data">')[1].split("</script>")[0])
    assert [r["timesteps"] for r in data["evaluations"]] == [256, 512, 768, 1024]
    best = max(r["mean_return"] for r in runs.read_csv(team_run / runs.EVAL))
    assert f"<td>best evaluation return</td><td>{best:.4g}</td>" in text


@pytest.mark.slow  # two tiny team trainings in a sweep: several seconds
def test_a_sweep_of_team_runs_fills_its_evaluations_and_compare_scores_them(tmp_path, capsys):
    from robolab.cli import main
    from robolab.training.experiments.sweep import parse_spec, read_trials, run_sweep

    room = tmp_path / "small.txt"
    room.write_text(SMALL)
    overrides = {k: v for k, v in TINY.items() if k != "env_kwargs"}
    overrides |= {"env_kwargs": {**TINY["env_kwargs"], "layout": str(room)}, "timesteps": 512}
    spec = parse_spec(
        {"env": "robolab/TeamCleaner-v0", "algo": "ppo", "seeds": 2, "overrides": overrides}
    )
    sweep = tmp_path / "sweep"
    assert run_sweep(spec, sweep, workers=1, log=lambda m: None).done == 2
    trials = read_trials(sweep)
    for row in trials:
        evals = runs.read_csv(sweep / row["trial"] / runs.EVAL)
        assert row["status"] == "done" and int(row["evaluations"]) == 2 == len(evals)
        assert float(row["final_return"]) == pytest.approx(evals[-1]["mean_return"])
        assert float(row["final_coverage"]) == pytest.approx(evals[-1]["mean_coverage"])
        assert float(row["final_success_rate"]) == evals[-1]["success_rate"]
        assert float(row["best_return"]) == pytest.approx(max(r["mean_return"] for r in evals))
        assert int(row["best_timesteps"]) in (256, 512)
    # robolab compare SWEEP --score coverage: one group of the two seeds; IQM of two is their mean.
    argv = ["compare", str(sweep), "--score", "coverage", "--reps", "100", "--plots", "none"]
    assert main([*argv, "--json"]) == 0
    groups = json.loads(capsys.readouterr().out)["groups"]
    (group,) = groups.values()
    mean = np.mean([float(r["final_coverage"]) for r in trials])
    assert group["runs"] == 2 and group["iqm"] == pytest.approx(mean)
    assert main(argv) == 0
    table = capsys.readouterr().out
    assert "final evaluation coverage" in table
    (row,) = [line for line in table.splitlines() if line.startswith("TeamCleaner-v0 ppo")]
    assert row.split()[2:4] == ["2", f"{group['iqm']:.3g}"]


def test_evaluate_keeps_a_team_runs_max_episode_steps(team_run, tmp_path):
    # a team run whose time limit is max_episode_steps (not env_kwargs.max_steps) is evaluated
    # with that limit, not the env's default 3000 steps
    import shutil

    import yaml

    from robolab.cli import run_json

    copy = tmp_path / "limited"
    shutil.copytree(team_run, copy, ignore=shutil.ignore_patterns(".lock"))
    config = yaml.safe_load((copy / "config.yaml").read_text())
    del config["env_kwargs"]["max_steps"]
    config["max_episode_steps"] = 12
    (copy / "config.yaml").write_text(yaml.safe_dump(config))
    out = run_json("evaluate", str(copy), "--episodes", "1")
    assert out["mean_seconds"] == pytest.approx(12 * 0.05)
