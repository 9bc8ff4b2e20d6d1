"""The shipped learned cleaner (models/pretrained/cleaner) works without training."""

from __future__ import annotations

import pytest

from robolab.assets import models_dir
from robolab.cli import run_json
from robolab.training import runs

PRETRAINED = models_dir() / "pretrained" / "cleaner"


def test_the_shipped_cleaner_is_a_small_run_directory() -> None:
    config = runs.load_config(PRETRAINED)
    assert config["env"] == "robolab/CleanerTiles-v0" and config["algo"] == "ppo"
    # Trained only on generated rooms: no built-in layout in its settings.
    assert config["env_kwargs"]["layout"] == "random"
    assert (PRETRAINED / "best_policy.json").is_file() and (PRETRAINED / "README.md").is_file()
    # Code-free only: no pickle ships (training/deep/safe_policy.py's format).
    assert not list(PRETRAINED.glob("*.zip")) and not list(PRETRAINED.glob("*.pkl"))
    size = sum(p.stat().st_size for p in PRETRAINED.iterdir())
    assert size < 4_000_000


def test_the_shipped_cleaner_cleans_a_room_it_never_saw() -> None:
    # One seeded episode in MuJoCo on the held-out seed-room-a (measured: 0.976 at 61.2 s,
    # 0.74x the boustrophedon follower's 82.9 s).
    out = run_json("evaluate", str(PRETRAINED), "--layout", "seed-room-a", "--episodes", "1")
    assert out["layout"] == "seed-room-a" and out["episodes"] == 1
    assert out["mean_coverage"] >= 0.95
    assert out["reached_fraction"] == 1.0
    assert out["time_over_boustrophedon"] < 1.0
    assert out["followers"]["boustrophedon"]["mean_time_to_goal"] == pytest.approx(82.9, abs=1.0)


def test_the_exploring_cleaner_cleans_a_room_it_does_not_know() -> None:
    # Its maps show only the walls its rays have hit; one seeded episode in MuJoCo on the
    # held-out seed-room-a (measured: 0.954 at 62.3 s, 0.75x the boustrophedon follower's).
    explorer = runs.policy_path("pretrained:cleaner-explorer")
    config = runs.load_config(explorer)
    assert config["env_kwargs"] == {"layout": "random", "obstacles": "seen"}
    assert not list(explorer.glob("*.zip")) and not list(explorer.glob("*.pkl"))
    out = run_json(
        "evaluate", "pretrained:cleaner-explorer", "--layout", "seed-room-a", "--episodes", "1"
    )
    assert out["mean_coverage"] >= 0.95 and out["reached_fraction"] == 1.0
    assert out["time_over_boustrophedon"] < 1.0


def test_shipped_policies_are_listed_and_reached_by_name(tmp_path, monkeypatch, capsys) -> None:
    from robolab.cli import main

    listed = run_json("pretrained")["pretrained"]
    assert [p["name"] for p in listed] == [f"pretrained:{n}" for n in runs.shipped_policies()]
    assert {"name": "pretrained:cleaner", "env": "robolab/CleanerTiles-v0"}.items() <= listed[
        0
    ].items()
    # by name from any directory, and the checkout's path from elsewhere
    monkeypatch.chdir(tmp_path)
    assert runs.policy_path("pretrained:cleaner") == PRETRAINED
    assert runs.policy_path("models/pretrained/cleaner") == PRETRAINED
    out = run_json("evaluate", "pretrained:cleaner", "--layout", "empty-6x6", "--episodes", "1")
    assert out["policy"] == "pretrained:cleaner" and out["task"] == "cleaning"
    assert out["policy_file"] == str(PRETRAINED / "best_policy.json")
    assert main(["evaluate", "pretrained:cleanr", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "unknown shipped policy 'pretrained:cleanr' (did you mean 'cleaner'?)" in err
    assert "robolab ships pretrained:cleaner" in err


def test_a_report_of_a_shipped_policy_is_written_here(tmp_path, monkeypatch) -> None:
    from robolab.training.experiments.report import write_report

    monkeypatch.chdir(tmp_path)
    page = write_report("pretrained:cleaner", video=False)
    assert page.resolve() == (tmp_path / "cleaner-report.html").resolve()
    text = page.read_text()
    assert text.startswith("<!DOCTYPE html>") and "robolab/CleanerTiles-v0" in text
    assert not (PRETRAINED / "report.html").exists()


def test_the_shipped_cleaner_takes_its_mode_or_a_sample_when_asked(tmp_path) -> None:
    # The episode above in the policy's mode (measured: 0.974 at 61.8 s); a sample is the
    # run's own setting (deterministic: false), the default.
    argv = ["evaluate", "pretrained:cleaner", "--layout", "seed-room-a", "--episodes", "1"]
    mode = run_json(*argv, "--deterministic")
    assert mode["deterministic"] is True
    assert mode["mean_coverage"] >= 0.95
    assert mode["mean_time_to_goal"] == pytest.approx(61.8, abs=1.0)
    sample = run_json(*argv)
    assert sample["deterministic"] is False and run_json(*argv, "--sample") == sample
    # render plays the same resolution: the same episode in the same mode
    out = tmp_path / "mode.gif"
    video = ["render", "pretrained:cleaner", "--layout", "seed-room-a", "--out", str(out)]
    video += ["--width", "64", "--height", "48", "--max-steps", "5", "--deterministic"]
    assert run_json(*video)["deterministic"] is True and out.is_file()


def test_deterministic_and_sample_are_for_deep_runs_only(tmp_path, capsys) -> None:
    from robolab.cli import main

    argv = ["train", "--env", "robolab/CartPole-v0", "--algo", "q-learning", "--episodes", "2"]
    tabular = run_json(*argv, "--runs", str(tmp_path))["run"]
    exact = ["exact", "--layout", "seed-room-a"]
    for policy, what in ((exact, "is built in"), ([tabular], "is a q-learning run")):
        for flag in ("--deterministic", "--sample"):
            assert main(["evaluate", *policy, "--episodes", "1", flag]) == 2
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and f"{flag} chooses how a deep run acts" in err
            assert f"{what}: drop it" in err
    with pytest.raises(SystemExit):  # argparse: one or the other
        main(["evaluate", "pretrained:cleaner", "--deterministic", "--sample"])
    assert "not allowed with argument" in capsys.readouterr().err
