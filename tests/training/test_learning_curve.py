"""A run's learning_curve.png: round ticks, every series in its colour, gaps at missing
values, and no matplotlib."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from robolab.training import runs
from robolab.training.learning_curve import SIZE, Series, draw_curve, nice_ticks, running_mean

RETURN, MEAN, EVAL = (158, 202, 225), (8, 81, 156), (230, 85, 13)  # the curve's three colours


def _count(image: Image.Image, colour: tuple[int, int, int], tolerance: int = 12) -> int:
    pixels = np.asarray(image.convert("RGB")).astype(int)
    return int(np.count_nonzero(np.abs(pixels - colour).max(axis=2) <= tolerance))


def _run(folder: Path, episodes: int, evaluations: list[float]) -> Path:
    folder.mkdir()
    if episodes:
        log = runs.CsvLog(folder / runs.METRICS, runs.METRIC_COLUMNS)
        for i in range(episodes):
            row = {"episode": i + 1, "return": 10 + i % 7 + i, "length": 9, "epsilon": 0.1}
            log.write(row | {"wall_time": i * 0.1, "timesteps": 9 * (i + 1)})
        log.close()
    if evaluations:
        log = runs.CsvLog(folder / runs.EVAL, runs.EVAL_COLUMNS)
        for i, mean in enumerate(evaluations):
            row = {"episode": 10 * (i + 1), "timesteps": 90 * (i + 1), "mean_return": mean}
            log.write(row | {"std_return": 1.0, "wall_time": i})
        log.close()
    return folder


@pytest.mark.parametrize(
    "low, high, most",
    [
        (0, 1, 9),
        (-1000, 21000, 9),
        (-3800, 7700, 7),
        (2.5, 3.5, 9),
        (0.1, 0.12, 7),
        (-1e6, 3.5e6, 9),
    ],
)
def test_ticks_are_the_smallest_round_step_that_fits(low, high, most) -> None:
    ticks, decimals = nice_ticks(low, high, most)
    assert 2 <= len(ticks) <= most
    assert low - 1e-9 <= ticks[0] and ticks[-1] <= high + 1e-9
    step = ticks[1] - ticks[0]
    assert np.allclose(np.diff(ticks), step)
    mantissa = step / 10 ** math.floor(math.log10(step) + 1e-9)
    assert any(math.isclose(mantissa, m) for m in (1, 2, 2.5, 5))
    assert float(f"{step:.{decimals}f}") == pytest.approx(step)  # the labels write the step
    finer = {1: 0.5, 2: 1, 2.5: 2, 5: 2.5}[min((1, 2, 2.5, 5), key=lambda m: abs(m - mantissa))]
    finer *= 10 ** math.floor(math.log10(step) + 1e-9)
    assert math.floor(high / finer + 1e-9) - math.ceil(low / finer - 1e-9) + 1 > most


def test_the_running_mean_is_over_a_tenth_of_the_points() -> None:
    mean, window = running_mean(np.arange(100.0))
    assert window == 10 and len(mean) == 91 and mean[0] == pytest.approx(4.5)
    assert running_mean([3.0, 5.0])[1] == 1
    assert running_mean(np.ones(5000))[1] == 50


def test_the_curve_shows_each_series_in_its_colour(tmp_path) -> None:
    run = _run(tmp_path / "both", 120, [15.0, 60.0, 110.0])
    runs.plot_learning_curve(run, "q-learning on robolab/CartPole-v0 (seed 0)")
    image = Image.open(run / runs.CURVE)
    assert image.format == "PNG" and image.size == SIZE
    for colour in (RETURN, MEAN, EVAL):
        assert _count(image, colour) > 100, colour

    run = _run(tmp_path / "episodes only", 120, [])
    runs.plot_learning_curve(run, "no evaluations")
    image = Image.open(run / runs.CURVE)
    assert _count(image, MEAN) > 100 and _count(image, EVAL) == 0

    run = _run(tmp_path / "nothing yet", 0, [])
    runs.plot_learning_curve(run, "empty")
    image = Image.open(run / runs.CURVE)
    assert image.size == SIZE and all(_count(image, c) == 0 for c in (RETURN, MEAN, EVAL))


def test_a_missing_value_breaks_the_line(tmp_path) -> None:
    out = tmp_path / "gap.png"
    xs = np.arange(9.0)
    ys = np.where(np.abs(xs - 4) <= 1, np.nan, 1.0)  # values at 0-2 and 6-8, none at 3-5
    draw_curve(out, [Series(xs, ys, "#e6550d", 2.0, "with a gap")], "gap", "x", "y")
    pixels = np.abs(np.asarray(Image.open(out).convert("RGB")).astype(int) - EVAL).max(axis=2) <= 12
    row = int(np.argmax(pixels.sum(axis=1)))  # the line's row
    columns = np.flatnonzero(pixels[row])
    first, last = columns.min(), columns.max()  # x = 0 and x = 8
    unit = (last - first) / 8
    gap = pixels[row, int(first + 2 * unit) + 3 : int(first + 6 * unit) - 3]
    assert gap.size > 20 and not gap.any()  # no line from x = 2 to x = 6
    assert pixels[row, first : int(first + 2 * unit) - 3].all()
    assert pixels[row, int(first + 6 * unit) + 3 : last].all()


def test_drawing_the_curve_imports_no_matplotlib(tmp_path) -> None:
    run = _run(tmp_path / "run", 30, [12.0])
    code = (
        "import sys\nfrom pathlib import Path\nfrom robolab.training import runs\n"
        f"runs.plot_learning_curve(Path({str(run)!r}), 'title')\n"
        "print('matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False"]
    assert (run / runs.CURVE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
