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


def test_estimate_cleaner_global_localisation_and_kidnapping(tmp_path, capsys) -> None:
    # the robot put at a random pose, the estimators not told; then a known start and a
    # kidnapping
    argv = ["--env", "robolab/Cleaner-v0", "--estimators", "pf,ekf,dead-reckoning"]
    argv += ["--runs", "1", "--steps", "40", "--policy", "bounce", "--out", str(tmp_path / "a")]
    table = _estimate(capsys, *argv, "--start", "random")
    assert "robot put at a random pose, unknown to the estimators" in table
    assert "localised (error < 5 cm and 3 deg to the end), time from the start:" in table
    assert "pf     1/1 (100 %), within 30 s 1/1 (100 %)" in table
    assert "ekf    0/1" in table and "dr     0/1" in table
    assert (tmp_path / "a" / "localised_vs_time.png").is_file()
    argv[-1] = str(tmp_path / "b")
    result = json.loads(_estimate(capsys, *argv, "--kidnap-at", "1", "--json"))
    assert result["case"] == {"policy": "bounce", "start": "known", "kidnap_at": 1.0}
    loc = result["estimators"]["pf"]["localisation"]
    assert loc["from_seconds"] == 1.0 and loc["target_seconds"] == 60.0 and loc["runs"] == 1
    rows = (tmp_path / "b" / "comparison.csv").read_text()
    assert "pf,localisation_localised_fraction," in rows
    assert "localised" in (tmp_path / "b" / "timeseries.csv").read_text().splitlines()[0]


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
    # a kidnapping after the run's end is refused with the times
    cleaner = ["estimate", "--env", "robolab/Cleaner-v0", "--steps", "20", "--out", str(tmp_path)]
    assert main([*cleaner, "--kidnap-at", "5"]) == 2
    err = capsys.readouterr().err
    assert "robolab estimate: error: kidnap_at = 5.0 s is at step 100" in err and "1 s" in err
    assert main([*cleaner, "--kidnap-at", "-1"]) == 2
    assert "kidnap_at" in capsys.readouterr().err
    # the cleaner's options are refused on the cart-pole, not ignored
    assert main(["estimate", "--start", "random", "--kidnap-at", "3", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robolab estimate: error: --start, --kidnap-at only apply to --env ")
    assert "robolab/Cleaner-v0, not robolab/CartPoleContinuous-v0" in err


def test_estimate_refuses_runs_that_cannot_fit_in_memory(tmp_path, capsys) -> None:
    # 1e8 runs x 500 steps of trajectories and estimates: terabytes. Refused before any
    # allocation, with the size and the limit named.
    assert main(["estimate", "--runs", "100000000", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "100000000 runs x 500 steps" in err and "TiB" in err and "memory" in err
    assert not any(tmp_path.iterdir())


def test_estimate_mode_has_choices(tmp_path, capsys) -> None:
    import pytest

    from robolab.cli.estimate import ESTIMATE_MODES
    from robolab.estimation.compare import MODES

    assert ESTIMATE_MODES == MODES
    from robolab.cli.estimate import ESTIMATE_POLICIES, ESTIMATE_STARTS
    from robolab.estimation.compare import CLEANER_POLICIES
    from robolab.estimation.localization import STARTS

    assert ESTIMATE_POLICIES == CLEANER_POLICIES and ESTIMATE_STARTS == STARTS
    with pytest.raises(SystemExit) as exit_:
        main(["estimate", "--mode", "closed", "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert "invalid choice: 'closed'" in capsys.readouterr().err
