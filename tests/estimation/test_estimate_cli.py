"""`robolab estimate` on the cart-pole and the cleaner."""

from __future__ import annotations

import json

from robolab.cli import main
from tests.estimation.conftest import REPORT_FILES


def _estimate(capsys, *argv: str) -> str:
    """Stdout of a successful `robolab estimate ARGV`."""
    assert main(["estimate", *argv]) == 0
    return capsys.readouterr().out


def test_estimate_cartpole_json_and_files(tmp_path, capsys) -> None:
    out = tmp_path / "est"
    argv = ["--estimators", "kf,fd", "--runs", "4", "--steps", "120", "--out", str(out), "--json"]
    result = json.loads(_estimate(capsys, *argv))
    kf, fd = result["estimators"]["kf"], result["estimators"]["fd"]
    assert kf["rmse"]["x_dot"] < fd["rmse"]["x_dot"]
    for name in REPORT_FILES:
        assert (out / name).is_file(), name


def test_estimate_closed_loop_table(tmp_path, capsys) -> None:
    argv = ["--estimators", "kf,lmmse", "--runs", "3", "--steps", "120", "--mode", "closed-loop"]
    table = _estimate(capsys, *argv, "--lmmse-no-controls", "--out", str(tmp_path))
    assert "closed-loop" in table and "kf" in table and "lmmse" in table


def test_estimate_cleaner_localisation(tmp_path, capsys) -> None:
    argv = ["--env", "robolab/Cleaner-v0", "--runs", "1", "--steps", "80", "--out", str(tmp_path)]
    result = json.loads(_estimate(capsys, *argv, "--json"))
    rows = result["estimators"]
    assert set(rows) == {"dr", "ekf", "ukf"}
    assert rows["ekf"]["rmse"]["px"] < rows["dr"]["rmse"]["px"]
    for name in ("comparison.json", "comparison.csv", "timeseries.csv", "estimates.png"):
        assert (tmp_path / name).is_file(), name


def test_estimate_refuses_bad_input(tmp_path, capsys) -> None:
    assert main(["estimate", "--estimators", "kf,magic", "--out", str(tmp_path)]) == 2
    assert "magic" in capsys.readouterr().err
    assert (
        main(
            [
                "estimate",
                "--env",
                "robolab/Cleaner-v0",
                "--estimators",
                "kf",
                "--out",
                str(tmp_path),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "'kf'" in err and "dr" in err and "ukf" in err
    assert main(["estimate", "--runs", "0", "--out", str(tmp_path)]) == 2


def test_estimate_refuses_runs_that_cannot_fit_in_memory(tmp_path, capsys) -> None:
    # 1e8 runs x 500 steps of trajectories and estimates: terabytes. Refused before any
    # allocation, with the size and the limit named.
    assert main(["estimate", "--runs", "100000000", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "100000000 runs x 500 steps" in err and "TiB" in err and "memory" in err
    assert not any(tmp_path.iterdir())


def test_estimate_mode_has_choices(tmp_path, capsys) -> None:
    import pytest

    from robolab.cli import ESTIMATE_MODES
    from robolab.estimation.compare import MODES

    assert ESTIMATE_MODES == MODES
    with pytest.raises(SystemExit) as exit_:
        main(["estimate", "--mode", "closed", "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert "invalid choice: 'closed'" in capsys.readouterr().err
