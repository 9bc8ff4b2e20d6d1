"""robolab compare's figures (training/experiments/compare_plots.py), drawn in a second process."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robolab.cli import main
from robolab.training.experiments import compare_plots
from robolab.training.experiments.compare_plots import Drawer, write
from robolab.training.experiments.stats import PLOTS, compare

pytest.importorskip("rliable", reason="pip install rliable")


def test_each_plot_is_handed_over_before_the_probability_of_improvement(sweep):
    # the figures' numbers come first, so the drawer works while P(X > Y) is computed
    root, _ = sweep
    seen = []

    def ready(name, comparison):
        seen.append((name, len(comparison.improvement)))
        if name == "aggregates":
            assert all("iqm_ci" in g for g in comparison.groups.values())
        if name == "profiles":
            assert set(comparison.profiles["groups"]) == set(comparison.scores)
        if name == "curves":
            assert all(c is not None for c in comparison.curves.values())

    result = compare([root], reps=100, ready=ready)
    assert seen == [("profiles", 0), ("curves", 0), ("aggregates", 0)]
    assert len(result.improvement) == 3


def test_profiles_are_numbers_of_the_comparison(sweep):
    root, finals = sweep
    result = compare([root], reps=100)
    taus = np.array(result.profiles["taus"])
    assert len(taus) == 61 and taus[0] == min(min(v) for v in finals.values())
    for name, p in result.profiles["groups"].items():
        fraction = np.array(p["fraction"])
        # the fraction of the group's runs scoring above each threshold
        runs = np.array(result.scores[name]).ravel()
        np.testing.assert_allclose(fraction, (runs[:, None] > taus).mean(axis=0))
        assert np.all(np.array(p["low"]) <= fraction + 1e-12)
        assert np.all(fraction <= np.array(p["high"]) + 1e-12)
    assert result.to_dict()["profiles"] == result.profiles
    # its own seeding: the same numbers whatever came before it
    assert compare([root], reps=100).profiles == result.profiles
    assert compare([root], reps=100, profiles=False).profiles is None


def test_the_drawer_writes_the_same_pngs_as_drawing_here(sweep, tmp_path, capsys):
    root, _ = sweep
    here = tmp_path / "here"
    write(compare([root], reps=100), here, PLOTS)
    out = tmp_path / "cli"
    assert main(["compare", str(root), "--reps", "100", "--out", str(out), "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert list(files) == ["json", "csv", "aggregates", "profiles", "curves"]
    for name in PLOTS:
        drawn = (out / f"compare_{name}.png").read_bytes()
        assert drawn[:8] == b"\x89PNG\r\n\x1a\n"
        assert drawn == (here / f"compare_{name}.png").read_bytes(), name


def test_a_spawned_drawer_draws_the_same(sweep, tmp_path):
    # macOS and Windows start it with spawn: a new interpreter that unpickles the comparison
    root, _ = sweep
    result = compare([root], reps=100)
    write(result, tmp_path / "here", PLOTS)
    with Drawer(tmp_path / "spawned", PLOTS, start_method="spawn") as drawer:
        for name in PLOTS:
            drawer.submit(name, result)
        files = drawer.finish()
    assert list(files) == list(PLOTS)
    for name, path in files.items():
        assert path.read_bytes() == (tmp_path / "here" / f"compare_{name}.png").read_bytes()


def test_a_failed_drawing_is_raised_with_its_error(sweep, tmp_path):
    root, _ = sweep
    result = compare([root], reps=100, profiles=False, curves=False)
    result.groups[next(iter(result.groups))]["iqm_ci"] = None  # not an interval
    with Drawer(tmp_path, ["aggregates"]) as drawer:
        drawer.submit("aggregates", result)
        drawer.submit("curves", result)  # not asked for: ignored
        with pytest.raises(RuntimeError, match="drawing the aggregates plot failed") as err:
            drawer.finish()
    assert "TypeError" in str(err.value)
    assert not (tmp_path / "compare_aggregates.png").exists()


def test_leaving_early_stops_the_drawing_process(tmp_path):
    with pytest.raises(KeyError), Drawer(tmp_path / "never") as drawer:
        process = drawer._process
        assert process.is_alive()
        raise KeyError("the statistics failed")
    assert not process.is_alive()
    assert not (tmp_path / "never").exists()  # nothing was drawn, nothing made


def test_a_comparison_that_fails_makes_no_directory(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "out"
    assert main(["compare", str(empty), "--out", str(out)]) == 2
    assert "found no evaluated runs" in capsys.readouterr().err
    assert not out.exists()


def test_plots_are_drawn_without_rliables_plot_utils(sweep, tmp_path):
    # plot_utils imports seaborn, pyplot, scipy.stats and pandas: seconds before a figure
    import subprocess
    import sys

    root, _ = sweep
    code = (
        "import sys; from robolab.training.experiments.stats import compare; "
        "from robolab.training.experiments.compare_plots import write; "
        f"write(compare([{str(root)!r}], reps=100), {str(tmp_path)!r}); "
        "print(sorted(m for m in ('rliable.plot_utils', 'seaborn', 'matplotlib.pyplot') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert {p.name for p in tmp_path.glob("*.png")} == {f"compare_{n}.png" for n in PLOTS}
    assert compare_plots.FIGURES == PLOTS


def _compare_drawing(sweep, tmp_path_factory):
    """``robolab compare`` in a new process, once its drawing process runs: (process, the
    drawing process's pids, the output directory)."""
    from tests.processes import descendants, start_robolab, wait_until

    root, _ = sweep
    out = tmp_path_factory.mktemp("compare")
    # Enough resamples that the statistics are still being computed when the signal comes.
    proc = start_robolab("compare", str(root), "--out", str(out), "--reps", "200000", cwd=out)
    wait_until(proc, lambda: bool(descendants(proc.pid)), "the drawing process")
    return proc, descendants(proc.pid), out


def test_sigterm_of_compare_ends_its_drawing_process(sweep, tmp_path_factory):
    import signal

    from tests.processes import alive

    proc, drawer, out = _compare_drawing(sweep, tmp_path_factory)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143, err
    assert "terminated; files written so far are kept" in err and "Traceback" not in err
    assert not any(alive(p) for p in drawer)
    assert not [p for p in out.rglob("*") if ".part" in p.name]  # nothing half-written


def test_the_drawing_process_ends_when_compare_is_killed(sweep, tmp_path_factory):
    from tests.processes import alive, eventually

    proc, drawer, _ = _compare_drawing(sweep, tmp_path_factory)
    proc.kill()  # kill -9: nothing of compare's own runs after this
    proc.wait()
    proc.stdout.close()
    proc.stderr.close()
    eventually(lambda: not any(alive(p) for p in drawer), "the drawing process's end")
