"""Small line charts as inline SVG text, made on the server (no JavaScript, no internet).

Fast on long records: :func:`envelope` reduces a series to the min and max of each of a few
hundred buckets before plotting, so a 30-minute session (360 000 samples) becomes ~1 600 points
per line and keeps its peaks (an overshoot stays visible, as a stride would not keep it).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from html import escape

import numpy as np
import numpy.typing as npt

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")
BUCKETS = 800  #: buckets of :func:`envelope` per chart width
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Series:
    """One line: its legend, points (NaN breaks the line), colour and dash pattern."""

    label: str
    x: FloatArray
    y: FloatArray
    color: str = PALETTE[0]
    dash: str | None = None


def envelope(x: FloatArray, y: FloatArray, buckets: int = BUCKETS) -> tuple[FloatArray, FloatArray]:
    """(x, y) reduced to the min then the max of y in each of ``buckets`` equal runs of samples
    (unchanged when shorter than 2 × buckets). An all-NaN run stays NaN (a gap)."""
    n = x.shape[0]
    if n <= 2 * buckets:
        return x, y
    k = -(-n // buckets)
    pad = k * buckets - n
    xs = np.concatenate((x, np.full(pad, np.nan))).reshape(buckets, k)
    ys = np.concatenate((y, np.full(pad, np.nan))).reshape(buckets, k)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN buckets
        lo = np.nanmin(ys, axis=1)
        hi = np.nanmax(ys, axis=1)
        xm = np.nanmean(xs, axis=1)
    return np.repeat(xm, 2), np.column_stack((lo, hi)).ravel()


def nice_ticks(lo: float, hi: float, count: int = 5) -> list[float]:
    """About ``count`` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else [0.0]
    raw = (hi - lo) / max(count, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + step * 1e-9:
        ticks.append(round(v, 10))
        v += step
    return ticks


def _fmt(v: float) -> str:
    return f"{v:g}" if abs(v) >= 0.01 or v == 0 else f"{v:.2g}"


def _path(xp: FloatArray, yp: FloatArray) -> str:
    """An SVG path: M/L commands, a new M after each gap (NaN)."""
    ok = np.isfinite(xp) & np.isfinite(yp)
    parts: list[str] = []
    pen = False
    for xv, yv, good in zip(xp.tolist(), yp.tolist(), ok.tolist(), strict=True):
        if not good:
            pen = False
            continue
        parts.append(f"{'L' if pen else 'M'}{xv:.1f} {yv:.1f}")
        pen = True
    return "".join(parts)


def line_chart(
    series: list[Series],
    *,
    title: str,
    y_label: str,
    x_label: str = "time since the start (s)",
    width: int = 720,
    height: int = 200,
    y_min: float | None = None,
    y_max: float | None = None,
) -> str:
    """An ``<svg>`` element with axes, ticks, the lines and a legend."""
    left, right, top, bottom = 52, 12, 24, 34
    pw, ph = width - left - right, height - top - bottom
    reduced = [(s, *envelope(s.x, s.y)) for s in series]
    xs = [x[np.isfinite(x)] for _, x, _ in reduced]
    ys = [y[np.isfinite(y)] for _, _, y in reduced]
    x_lo = min((float(x.min()) for x in xs if x.size), default=0.0)
    x_hi = max((float(x.max()) for x in xs if x.size), default=1.0)
    y_lo = min((float(y.min()) for y in ys if y.size), default=0.0) if y_min is None else y_min
    y_hi = max((float(y.max()) for y in ys if y.size), default=1.0) if y_max is None else y_max
    if x_hi <= x_lo:
        x_hi = x_lo + 1.0
    if y_hi <= y_lo:
        y_hi = y_lo + 1.0
    pad = (y_hi - y_lo) * 0.05
    y_lo, y_hi = y_lo - (pad if y_min is None else 0.0), y_hi + (pad if y_max is None else 0.0)

    def px(v: FloatArray) -> FloatArray:
        return left + (v - x_lo) / (x_hi - x_lo) * pw

    def py(v: FloatArray) -> FloatArray:
        return top + ph - (v - y_lo) / (y_hi - y_lo) * ph

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" '
           f'width="{width}" height="{height}" class="chart" role="img" '
           f'aria-label="{escape(title)}">',
           f'<text x="{left}" y="15" class="t">{escape(title)}</text>',
           f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" class="frame"/>']
    for v in nice_ticks(y_lo, y_hi):
        yv = float(py(np.array(v)))
        out.append(f'<line x1="{left}" x2="{left + pw}" y1="{yv:.1f}" y2="{yv:.1f}" '
                   f'class="grid"/><text x="{left - 4}" y="{yv + 3:.1f}" class="yt">'
                   f'{_fmt(v)}</text>')
    for v in nice_ticks(x_lo, x_hi, 8):
        xv = float(px(np.array(v)))
        out.append(f'<line x1="{xv:.1f}" x2="{xv:.1f}" y1="{top}" y2="{top + ph}" '
                   f'class="grid"/><text x="{xv:.1f}" y="{top + ph + 13}" class="xt">'
                   f'{_fmt(v)}</text>')
    out.append(f'<text x="{left + pw / 2:.0f}" y="{height - 4}" class="xl">{escape(x_label)}'
               f'</text><text x="12" y="{top + ph / 2:.0f}" class="yl" transform="rotate(-90 12 '
               f'{top + ph / 2:.0f})">{escape(y_label)}</text>')
    lx = left + pw
    for s, x, y in reduced:
        dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
        out.append(f'<path d="{_path(px(x), py(y))}" stroke="{s.color}"{dash} class="ln"/>')
    for s, _, _ in reversed(reduced):  # legend, right-aligned along the top
        text = escape(s.label)
        lx -= 8 + 6 * len(s.label) + 18
        dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
        out.append(f'<line x1="{lx}" x2="{lx + 14}" y1="{top - 8}" y2="{top - 8}" '
                   f'stroke="{s.color}"{dash} class="ln"/><text x="{lx + 17}" y="{top - 4}" '
                   f'class="lg">{text}</text>')
    out.append("</svg>")
    return "".join(out)
