"""robolab report (training/experiments/report.py): one self-contained HTML page, checked in a browser."""

from __future__ import annotations

import base64
import html
import io
import json
import re
import shutil
from pathlib import Path

import pytest

from robolab.cli import main
from robolab.training import runs
from robolab.training.config import resolve
from robolab.training.experiments import report
from robolab.training.tabular.loop import train_tabular

pytest.importorskip("rliable", reason="pip install rliable")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Two small tabular runs (q-learning on CartPole-v0, 30 episodes, seeds 0 and 1)."""
    root = tmp_path_factory.mktemp("sweep")
    for seed in (0, 1):
        config = resolve(
            "robolab/CartPole-v0",
            "q-learning",
            episodes=30,
            seed=seed,
            overrides={"eval_every": 10, "eval_episodes": 2},
        )
        train_tabular(config, runs_root=root, progress=False)
    return root


def runs_of(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if (p / runs.CONFIG).is_file())


def page_data(page: Path) -> dict:
    text = page.read_text()
    blob = re.search(r'<script type="application/json" id="report-data">(.*?)</script>', text, re.S)
    assert blob is not None
    return json.loads(blob.group(1))


def assert_self_contained(text: str) -> None:
    # nothing to fetch: every src is a data URI or a file beside the page, no links out
    assert not re.search(r"(src|href)=\"(https?:)?//", text)
    assert "<link" not in text and "<script src" not in text
    for src in re.findall(r'<img src="([^"]+)"', text):
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_report_has_config_curve_evaluations_and_an_embedded_video(sweep, tmp_path):
    run = runs_of(sweep)[0]
    work = tmp_path / run.name
    shutil.copytree(run, work)
    page = report.write_report(work)
    assert page == work / "report.html"
    text = page.read_text()
    assert_self_contained(text)
    data = page_data(page)
    evals = runs.read_csv(work / runs.EVAL)
    assert data["kind"] == "run" and len(data["evaluations"]) == len(evals) == 3
    assert data["config"] == runs.load_config(work)
    # the evaluation table: a row per evaluation
    table = text.split("<h2>Evaluations (3)</h2>")[1].split("</table>")[0]
    assert table.count("<tr>") == 1 + 3
    assert "learning curve" in text and html.escape("alpha: ") in text
    # the report recorded the best policy's episode and embedded it
    assert (work / "video.mp4").is_file()
    assert 'src="data:video/mp4;base64,' in text
    video = data["video"]
    import gymnasium as gym

    fps = gym.make("robolab/CartPole-v0").metadata["render_fps"]
    assert video["frames"] >= 2
    assert video["seconds"] == pytest.approx(video["frames"] / fps, abs=1.5 / fps)


def test_a_large_video_sits_next_to_the_page(sweep, tmp_path, monkeypatch):
    run = runs_of(sweep)[1]
    work = tmp_path / "run"
    shutil.copytree(run, work)
    monkeypatch.setattr(report, "EMBED_VIDEO_BYTES", 0)
    page = report.write_report(work, tmp_path / "pages" / "run.html")
    text = page.read_text()
    assert '<video id="episode" controls muted preload="auto" src="video.mp4">' in text
    assert (page.parent / "video.mp4").read_bytes() == (work / "video.mp4").read_bytes()


def test_sweep_report_has_the_compare_table_and_plots(sweep, tmp_path):
    page = report.write_report(sweep, tmp_path / "sweep.html", video=False)
    text = page.read_text()
    assert_self_contained(text)
    for title in ("Comparison", "Aggregate metrics", "Performance profiles", "Learning curves"):
        assert f"<h2>{title}</h2>" in text
    assert "<td>CartPole-v0 q-learning</td><td>2</td>" in text
    # robolab compare's own resample counts (the page used 2000 while compare used 1000)
    from robolab.training.experiments.stats import POI_REPS, REPS

    assert f"(rliable, {REPS} resamples; P(X &gt; Y) {POI_REPS})" in text
    data = page_data(page)
    assert data["kind"] == "sweep" and data["video"] is None
    assert data["compare"]["groups"]["CartPole-v0 q-learning"]["runs"] == 2
    assert text.count("<img ") == 3


def test_estimator_comparison_report(tmp_path):
    from robolab.estimation.compare import compare

    folder = tmp_path / "estimate"
    compare("robolab/CartPoleContinuous-v0", "kf,fd", runs=3, steps=40, seed=0).write(folder)
    page = report.write_report(folder)
    text = page.read_text()
    assert_self_contained(text)
    assert text.count("<img ") == 3  # estimates, RMSE and ANEES against time
    assert "<td>kf</td>" in text and "<td>fd</td>" in text
    data = page_data(page)
    assert set(data["comparison"]["estimators"]) == {"kf", "fd"}


def test_localisation_comparison_report(tmp_path):
    # robolab estimate on the cleaner from an unknown start: the page shows how many runs
    # each estimator localised and the plot of runs localised against time
    from robolab.estimation.compare import compare_cleaner

    folder = tmp_path / "estimate"
    result = compare_cleaner(
        "seed-room-a", "pf,dead-reckoning", runs=1, steps=30, start="random", policy="bounce"
    )
    result.write(folder)
    page = report.write_report(folder)
    text = page.read_text()
    assert_self_contained(text)
    assert text.count("<img ") == 4  # estimates, RMSE, ANEES and runs localised against time
    assert "median s to localise" in text and "Runs localised against time" in text
    data = page_data(page)
    pf = data["comparison"]["estimators"]["pf"]["localisation"]
    assert pf["runs"] == 1 and pf["localised"] == 1
    assert data["comparison"]["estimators"]["dr"]["localisation"]["localised"] == 0


def test_cli_report_and_train_report(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "page.txt")]) == 2
    assert "page.txt: the file name must end in .html" in capsys.readouterr().err
    argv = ["train", "--env", "robolab/CartPole-v0", "--algo", "q-learning", "--episodes", "20"]
    argv += ["--runs", str(tmp_path / "runs"), "--json", "--report", "eval_every=10"]
    argv += ["eval_episodes=1"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)  # --json still prints one object
    page = Path(out["run"]) / "report.html"
    assert page.is_file() and page_data(page)["video"]["frames"] >= 2


# -- in a real browser -------------------------------------------------------------------------
CHROMIUM = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")
DRIVER = ("/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver")


def _browser():
    chromium = next((p for p in CHROMIUM if Path(p).is_file()), shutil.which("chromium"))
    driver = next((p for p in DRIVER if Path(p).is_file()), shutil.which("chromedriver"))
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        webdriver = None
    if chromium is None or driver is None or webdriver is None:
        pytest.skip(
            "the browser test needs chromium, its driver and selenium: "
            "apt-get install chromium chromium-driver; pip install selenium "
            "(or pip install -e '.[test]')"
        )
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    options.add_argument("--window-size=1200,900")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


@pytest.mark.slow
def test_report_in_headless_chromium(sweep, tmp_path):
    import numpy as np
    from PIL import Image

    run = tmp_path / "run"
    shutil.copytree(runs_of(sweep)[0], run)
    pages = [report.write_report(run), report.write_report(sweep, tmp_path / "sweep.html")]
    browser = _browser()
    try:
        browser.set_script_timeout(60)
        for page in pages:
            browser.get(page.resolve().as_uri())
            images = browser.execute_script(
                "return Array.from(document.images).map(i => [i.complete, i.naturalWidth])"
            )
            assert images and all(done and width > 0 for done, width in images), images
            duration = browser.execute_async_script(
                """const done = arguments[arguments.length - 1];
                const v = document.getElementById('episode');
                if (v.readyState >= 1) { done(v.duration); return; }
                v.addEventListener('loadedmetadata', () => done(v.duration));
                v.addEventListener('error', () => done('error ' + (v.error && v.error.code)));"""
            )
            expected = page_data(page)["video"]["seconds"]
            assert duration == pytest.approx(expected, abs=0.05)
            errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
            assert errors == []
            shot = np.asarray(Image.open(io.BytesIO(browser.get_screenshot_as_png())).convert("L"))
            assert shot.std() > 10 and len(np.unique(shot)) > 50  # not a blank page
    finally:
        browser.quit()
