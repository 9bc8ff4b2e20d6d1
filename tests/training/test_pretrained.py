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
