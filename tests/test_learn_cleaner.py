"""benchmarks/learn_cleaner.py's summary: each seed's newest record, the median over seeds held
to the policy's targets (the ``learned_summary`` lines that ``make results`` shows)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import learn_cleaner  # noqa: E402


def _learned(seed: int, coverage: float | None, ratio: float | None, **more) -> dict:
    return {
        "measurement": "learned",
        "policy": "unknown",
        "layout": "seed-room-a",
        "mode": "sample",
        "seed": seed,
        "run": f"runs/r{seed}",
        "episodes": 20,
        "mean_coverage": coverage,
        "time_over_boustrophedon": ratio,
        **more,
    }


def test_the_summary_takes_each_seeds_newest_record_and_holds_the_median_to_the_targets() -> None:
    records = [
        _learned(0, 0.50, 2.0),  # replaced by seed 0's newer record
        _learned(0, 0.96, 0.90),
        _learned(1, 0.94, 1.10),
        _learned(2, 0.97, 0.80),
        _learned(0, 0.20, None, mode="deterministic"),
    ]
    by_mode = {s["mode"]: s for s in learn_cleaner.summarize(records)}
    sample = by_mode["sample"]
    assert sample["seeds"] == [0, 1, 2]
    assert sample["mean_coverage"] == {"median": 0.96, "min": 0.94, "max": 0.97, "missing": 0}
    coverage, ratio = sample["targets"]
    assert coverage["met"] and coverage["by"] == pytest.approx(0.01)
    assert ratio["met"] and ratio["by"] == pytest.approx(-0.1)
    assert sample["met"] is True
    # a figure that was never measured misses its target, by no amount
    mode = by_mode["deterministic"]
    assert mode["met"] is False and mode["targets"][1]["value"] is None
    assert mode["targets"][1]["by"] is None and not mode["targets"][1]["met"]


def test_the_targets_of_the_known_map_policy_need_every_episode_to_the_goal() -> None:
    # a time over the episodes that reached the goal says nothing of the others
    (office,) = learn_cleaner.summarize(
        [
            _learned(0, 0.9, None, policy="known", layout="seed-office", reached_fraction=0.8)
            | {"time_over_exact": 1.2}
        ]
    )
    reached, time = office["targets"]
    assert (reached["figure"], reached["met"]) == ("reached_fraction", False)
    assert reached["by"] == pytest.approx(-0.2)
    assert (time["figure"], time["met"]) == ("time_over_exact", True)
    assert office["met"] is False
