"""benchmarks/learn_cleaner.py's summary: the table the guide shows is what the committed JSON
lines give, and it takes each seed's newest record and holds the median to the targets."""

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


def test_the_committed_table_is_what_the_committed_records_give() -> None:
    records = learn_cleaner._records(learn_cleaner.RESULTS / "learn_cleaner.jsonl")
    text = learn_cleaner.table(learn_cleaner.summarize(records))
    assert learn_cleaner.TABLE.read_text() == text, (
        "run `python benchmarks/learn_cleaner.py --only summary` and commit what it writes"
    )


def test_the_summary_takes_each_seeds_newest_record_and_holds_the_median_to_the_targets() -> None:
    records = [
        _learned(0, 0.50, 2.0),  # replaced by seed 0's newer record
        _learned(0, 0.96, 0.90),
        _learned(1, 0.94, 1.10),
        _learned(2, 0.97, 0.80),
        _learned(0, 0.20, None, mode="deterministic"),
    ]
    summary = learn_cleaner.summarize(records)
    by_mode = {s["mode"]: s for s in summary.policies}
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
    text = learn_cleaner.table(summary)
    assert "| seed-room-a | unknown | sample | 0, 1, 2 | 20 | 0.960 (0.940 to 0.970) |" in text
    assert "time_over_boustrophedon <= 1: met (-0.100)" in text
