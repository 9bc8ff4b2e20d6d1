"""compare_cleaner: the cleaner's localisation comparison through ComparisonResult."""

from __future__ import annotations

import json

import pytest

from robolab.estimation.compare import compare_cleaner
from robolab.estimation.report import ComparisonResult
from tests.estimation.conftest import REPORT_FILES


@pytest.fixture(scope="module")
def result() -> ComparisonResult:
    return compare_cleaner(runs=2, steps=120, seed=0)


def test_writes_all_files(result, tmp_path) -> None:
    paths = result.write(tmp_path)
    names = {p.name for p in paths.values()}
    assert names == set(REPORT_FILES)
    for p in paths.values():
        assert p.stat().st_size > 0
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert data["state_names"] == ["px", "py", "heading"]
    assert data["state_units"] == ["m", "m", "rad"]
    assert data["mode"] == "open-loop"
    assert any("correlated" in n for n in data["notes"])
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0]
    assert "rmse_heading" in header


def test_ekf_beats_dead_reckoning(result) -> None:
    ekf, dr = result.estimators["ekf"].rmse, result.estimators["dr"].rmse
    assert ekf[0] ** 2 + ekf[1] ** 2 < dr[0] ** 2 + dr[1] ** 2


def test_table_names_estimators(result) -> None:
    table = result.table()
    for name in ("dr", "ekf", "ukf"):
        assert any(line.startswith(name) for line in table.splitlines())
    assert "heading [rad]" in table


@pytest.mark.parametrize(
    "kwargs",
    [{"estimators": ("ekf", "kf")}, {"estimators": ()}, {"runs": 0}, {"steps": 0}],
)
def test_bad_arguments(kwargs) -> None:
    with pytest.raises(ValueError) as err:
        compare_cleaner(**kwargs)
    if "kf" in kwargs.get("estimators", ()):
        assert "dr, ekf, ukf" in str(err.value)
