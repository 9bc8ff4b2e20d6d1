"""A run's ``learning_curve.png``, drawn with Pillow: episode returns, their running mean and
the greedy evaluations against episodes or timesteps, on axes with ticks, grid, labels, a
title and a legend.

Pillow, not matplotlib: a training ends by drawing this figure, and matplotlib's import and
first draw cost as much CPU as many seconds of a small run's training (Pillow's: a few
hundredths of a second). Everything is drawn at twice the size and reduced, so lines and
text are anti-aliased.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["SIZE", "Series", "draw_curve", "nice_ticks", "running_mean"]

SIZE = (770, 440)  # pixels: 7 x 4 inches at 110 dpi
_SCALE = 2  # drawn at this multiple of SIZE, then reduced: anti-aliasing
_GRID, _FRAME, _TEXT = (230, 230, 230), (40, 40, 40), (20, 20, 20)


class Series:
    """One line of the figure: points ``(xs, ys)`` (a non-finite y breaks the line), its
    colour, width in pixels, label, and whether each point gets a round marker."""

    def __init__(
        self,
        xs: Sequence[float],
        ys: Sequence[float],
        color: str,
        width: float,
        label: str,
        markers: bool = False,
    ) -> None:
        self.xs = np.asarray(xs, dtype=float)
        self.ys = np.asarray(ys, dtype=float)
        self.color, self.width, self.label, self.markers = color, width, label, markers

    def finite(self) -> np.ndarray:
        return np.isfinite(self.xs) & np.isfinite(self.ys)


def running_mean(ys: Sequence[float]) -> tuple[np.ndarray, int]:
    """The mean of the last ``window`` values at each point from the ``window``-th on, and
    the window: a tenth of the points, at least 1 and at most 50."""
    ys = np.asarray(ys, dtype=float)
    window = max(1, min(50, len(ys) // 10 or 1))
    return np.convolve(ys, np.ones(window) / window, mode="valid"), window


def nice_ticks(low: float, high: float, most: int = 9) -> tuple[list[float], int]:
    """Tick values in ``[low, high]`` a round step apart (1, 2, 2.5 or 5 times a power of
    ten: the smallest such step that gives at most ``most`` ticks), and the decimals that
    write the step exactly."""
    power = 10.0 ** math.floor(math.log10((high - low) / most))
    for step in (m * power * 10**e for e in (0, 1, 2) for m in (1, 2, 2.5, 5)):
        first, last = math.ceil(low / step - 1e-9), math.floor(high / step + 1e-9)
        if last - first + 1 <= most:
            break
    exponent = math.floor(math.log10(step) + 1e-9)
    whole = math.isclose(step / 10**exponent, round(step / 10**exponent))  # not 2.5
    decimals = max(0, -exponent + (0 if whole else 1))
    return [k * step for k in range(first, last + 1)], decimals


def _tick_text(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    return "0" if text.strip("-0.") == "" else text


def _limits(values: list[np.ndarray]) -> tuple[float, float]:
    """The data's range widened by 5 % each side (matplotlib's margins); [0, 1] for none."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return 0.0, 1.0
    low = float(min(v.min() for v in finite))
    high = float(max(v.max() for v in finite))
    if high - low < 1e-12 * max(1.0, abs(low)):
        pad = max(abs(low) * 0.05, 0.5)
        return low - pad, high + pad
    pad = 0.05 * (high - low)
    return low - pad, high + pad


def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)  # Aileron with FreeType, else a bitmap font


def draw_curve(out: Path, series: list[Series], title: str, xlabel: str, ylabel: str) -> None:
    """Write the figure of ``series`` as a PNG to ``out`` (a path; the caller makes the write
    atomic)."""
    from PIL import Image, ImageDraw

    s = _SCALE
    width, height = SIZE[0] * s, SIZE[1] * s
    image = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(image)
    tick_font, label_font, title_font = _font(13 * s), _font(14 * s), _font(16 * s)
    legend_font = _font(12 * s)

    shown = [k for k in series if k.finite().any()]
    x_low, x_high = _limits([k.xs[k.finite()] for k in shown])
    y_low, y_high = _limits([k.ys[k.finite()] for k in shown])
    x_ticks, x_dec = nice_ticks(x_low, x_high, 9)
    y_ticks, y_dec = nice_ticks(y_low, y_high, 7)
    x_texts = [_tick_text(v, x_dec) for v in x_ticks]
    y_texts = [_tick_text(v, y_dec) for v in y_ticks]

    def text_size(text: str, font) -> tuple[int, int]:
        box = draw.textbbox((0, 0), text, font=font)
        return box[2] - box[0], box[3] - box[1]

    tick_len, pad = 4 * s, 5 * s
    tick_h, label_h, title_h = (sum(f.getmetrics()) for f in (tick_font, label_font, title_font))
    y_text_w = max((text_size(t, tick_font)[0] for t in y_texts), default=0)
    left = pad + label_h + pad + y_text_w + pad + tick_len
    bottom = height - (pad + label_h + pad + tick_h + tick_len)
    top = pad + title_h + 2 * pad
    right = width - max(pad * 3, text_size(x_texts[-1] if x_texts else "", tick_font)[0] // 2 + pad)

    def px(xs: np.ndarray) -> np.ndarray:
        return left + (xs - x_low) / (x_high - x_low) * (right - left)

    def py(ys: np.ndarray) -> np.ndarray:
        return bottom - (ys - y_low) / (y_high - y_low) * (bottom - top)

    # Grid and ticks.
    for value, text in zip(x_ticks, x_texts, strict=True):
        x = float(px(np.array(value)))
        draw.line([(x, top), (x, bottom)], fill=_GRID, width=s)
        draw.line([(x, bottom), (x, bottom + tick_len)], fill=_FRAME, width=s)
        draw.text((x, bottom + tick_len + pad), text, fill=_TEXT, font=tick_font, anchor="mt")
    for value, text in zip(y_ticks, y_texts, strict=True):
        y = float(py(np.array(value)))
        draw.line([(left, y), (right, y)], fill=_GRID, width=s)
        draw.line([(left - tick_len, y), (left, y)], fill=_FRAME, width=s)
        draw.text((left - tick_len - pad, y), text, fill=_TEXT, font=tick_font, anchor="rm")

    # The data, clipped to the axes: drawn on a layer of the axes' size.
    layer = Image.new("RGBA", (right - left, bottom - top), (255, 255, 255, 0))
    pen = ImageDraw.Draw(layer)
    for k in shown:
        xs, ys = px(k.xs) - left, py(k.ys) - top
        ok = k.finite()
        line_width = max(1, round(k.width * s))
        # Runs of finite points: a non-finite value breaks the line there.
        edges = np.flatnonzero(np.diff(np.concatenate(([0], ok.astype(np.int8), [0]))))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            points = list(zip(xs[start:stop].tolist(), ys[start:stop].tolist(), strict=True))
            if len(points) > 1:
                # Round joints where corners show; more points than pixels show none, and
                # Pillow draws a joint as a pie slice per point.
                joint = "curve" if len(points) <= layer.width else None
                pen.line(points, fill=k.color, width=line_width, joint=joint)
        if k.markers:
            r = 2.4 * s
            for x, y in zip(xs[ok].tolist(), ys[ok].tolist(), strict=True):
                pen.ellipse([x - r, y - r, x + r, y + r], fill=k.color)
        elif ok.sum() == 1:  # a single point draws no line: mark it
            x, y = float(xs[ok][0]), float(ys[ok][0])
            r = line_width
            pen.ellipse([x - r, y - r, x + r, y + r], fill=k.color)
    image.paste(layer, (left, top), layer)
    draw.rectangle([left, top, right, bottom], outline=_FRAME, width=s)

    # Labels and title.
    draw.text(((left + right) / 2, height - pad), xlabel, fill=_TEXT, font=label_font, anchor="md")
    turned = Image.new(
        "RGBA", (text_size(ylabel, label_font)[0] + 2 * s, label_h), (255,) * 3 + (0,)
    )
    ImageDraw.Draw(turned).text((s, 0), ylabel, fill=_TEXT, font=label_font, anchor="la")
    turned = turned.rotate(90, expand=True)
    image.paste(turned, (pad, int((top + bottom) / 2 - turned.height / 2)), turned)
    draw.text(((left + right) / 2, pad), title, fill=_TEXT, font=title_font, anchor="mt")

    if shown:
        _legend(draw, shown, legend_font, (left, top, right, bottom), px, py, s)
    image.reduce(s).save(out, format="PNG")


def _legend(draw, shown: list[Series], font, axes, px, py, s: int) -> None:
    """A boxed legend in the corner of the axes that covers the fewest points."""
    left, top, right, bottom = axes
    pad, swatch = 6 * s, 24 * s
    sizes = [draw.textbbox((0, 0), k.label, font=font) for k in shown]
    row = max(b[3] - b[1] for b in sizes) + 4 * s
    w = pad + swatch + pad + max(b[2] - b[0] for b in sizes) + pad
    h = pad + row * len(shown) + pad - 4 * s
    corners = {  # matplotlib's order of preference
        "upper right": (right - pad - w, top + pad),
        "upper left": (left + pad, top + pad),
        "lower left": (left + pad, bottom - pad - h),
        "lower right": (right - pad - w, bottom - pad - h),
    }
    xs = np.concatenate([px(k.xs[k.finite()]) for k in shown])
    ys = np.concatenate([py(k.ys[k.finite()]) for k in shown])

    def covered(corner: tuple[float, float]) -> int:
        x0, y0 = corner
        return int(np.count_nonzero((xs >= x0) & (xs <= x0 + w) & (ys >= y0) & (ys <= y0 + h)))

    x0, y0 = min(corners.values(), key=covered)  # the first of the least covered
    draw.rounded_rectangle(
        [x0, y0, x0 + w, y0 + h], radius=3 * s, fill="white", outline=(204, 204, 204), width=s
    )
    for i, k in enumerate(shown):
        y = y0 + pad + row * i + (row - 4 * s) / 2
        x = x0 + pad
        draw.line([(x, y), (x + swatch, y)], fill=k.color, width=max(1, round(k.width * s)))
        if k.markers:
            r = 2.4 * s
            draw.ellipse([x + swatch / 2 - r, y - r, x + swatch / 2 + r, y + r], fill=k.color)
        draw.text((x + swatch + pad, y), k.label, fill=_TEXT, font=font, anchor="lm")
