"""The Experiments guide's screenshot of a ``robolab report`` page, in headless Debian chromium.

Usage (the guide's figure)::

    robolab report /work/runs/sweeps/learning-tabular --out /tmp/stats3/report.html
    python benchmarks/report_screenshot.py /tmp/stats3/report.html

It opens the page in headless chromium through selenium and chromium-driver (as
``tests/training/test_report.py`` does), with a browser window ``--width`` x ``--height`` CSS
pixels, keeps the top of the page (title, comparison table, the first plots), scales it to
``--scale-to`` pixels wide and stores it as a palette PNG (``--colours``), which keeps a page of
text and flat plots sharp at a small size. It refuses a blank page (no console errors, every
image decoded, some contrast) and a file over ``--max-kb``. One JSON object on stdout and in
``benchmarks/results/report_screenshot.jsonl``: the file, its size in pixels and bytes, with
when, on which commit and by which command it was taken. ``make bench`` skips this script: it
photographs a page named on its command line.

Needs: ``apt-get install chromium chromium-driver``, ``pip install selenium pillow``.
"""

from __future__ import annotations

import argparse
import io
import shutil
from pathlib import Path

from _record import add_arguments, record

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")
DRIVER = ("/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver")


def _browser(width: int, height: int):
    chromium = next((p for p in CHROMIUM if Path(p).is_file()), shutil.which("chromium"))
    driver = next((p for p in DRIVER if Path(p).is_file()), shutil.which("chromedriver"))
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError as err:
        raise RuntimeError("the screenshot needs selenium: pip install selenium") from err
    if chromium is None or driver is None:
        raise RuntimeError(
            "the screenshot needs chromium and its driver: apt-get install chromium chromium-driver"
        )
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    options.add_argument(f"--window-size={width},{height}")
    options.add_argument("--hide-scrollbars")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


def screenshot(page: Path, width: int = 1200, height: int = 1500) -> bytes:
    """The top ``width`` x ``height`` of ``page`` as PNG bytes, after its images decoded."""
    if not page.is_file():
        raise FileNotFoundError(f"{page} is not a file; write it with 'robolab report ... --out'")
    browser = _browser(width, height)
    try:
        browser.set_page_load_timeout(300)
        browser.get(page.resolve().as_uri())
        images = browser.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth])"
        )
        if not all(done and w > 0 for done, w in images):
            raise RuntimeError(f"{page}: an image did not decode ({images})")
        errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        if errors:
            raise RuntimeError(f"{page}: console errors {errors}")
        return browser.get_screenshot_as_png()
    finally:
        browser.quit()


def shrink(png: bytes, scale_to: int, colours: int) -> tuple[bytes, tuple[int, int]]:
    """Scaled to ``scale_to`` pixels wide and stored with a ``colours`` palette."""
    import numpy as np
    from PIL import Image

    image = Image.open(io.BytesIO(png)).convert("RGB")
    grey = np.asarray(image.convert("L"))
    if grey.std() < 10 or len(np.unique(grey)) < 50:
        raise RuntimeError("the screenshot is blank")
    if image.width > scale_to:
        height = round(image.height * scale_to / image.width)
        image = image.resize((scale_to, height), Image.Resampling.LANCZOS)
    small = image.quantize(colors=colours, method=Image.Quantize.MEDIANCUT)
    out = io.BytesIO()
    small.save(out, format="PNG", optimize=True)
    return out.getvalue(), small.size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("page", type=Path, help="the report's HTML file")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "figures" / "report_sweep.png"
    )
    parser.add_argument("--width", type=int, default=1200, help="browser window, CSS pixels")
    parser.add_argument("--height", type=int, default=1500, help="how much of the page")
    parser.add_argument("--scale-to", type=int, default=900, help="PNG width in pixels")
    parser.add_argument("--colours", type=int, default=128, help="PNG palette size")
    parser.add_argument("--max-kb", type=float, default=300.0)
    add_arguments(parser)
    args = parser.parse_args()
    data, size = shrink(screenshot(args.page, args.width, args.height), args.scale_to, args.colours)
    if len(data) > 1024 * args.max_kb:
        raise SystemExit(
            f"{len(data) // 1024} KB is over --max-kb {args.max_kb:g}: lower --height, "
            "--scale-to or --colours"
        )
    from robolab.fileio import atomic_write_bytes

    atomic_write_bytes(args.out, data)
    out = args.out.resolve()
    shown = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out
    record(
        "report_screenshot",
        measurement="figure",
        file=str(shown),
        page=str(args.page),
        pixels=list(size),
        bytes=len(data),
    )


if __name__ == "__main__":
    main()
