"""PNG figures in the manner of the paper's Fig. 7 (force tracking, position) and Fig. 8 (bars).

Both take plain data (:class:`~backend.experiments.traces.Trace`, per-joint means), so a worker
process can draw them. matplotlib runs on its Agg backend: files only, no display.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on a bedside box or in CI
import matplotlib.pyplot as plt
import numpy as np

from backend.experiments.traces import Trace

_COLOURS = {"cic": "tab:blue", "avic": "tab:orange", "favic": "tab:green", "avic_b110": "tab:gray"}
_LABELS = {"cic": "CIC", "avic": "AVIC", "favic": "FAVIC", "avic_b110": "AVIC b0+b_l"}
#: the zoom row shows this window around each joint's first contact (s)
ZOOM_BEFORE_S = 0.2
ZOOM_AFTER_S = 2.5
OFF_SCALE_FACTOR = 4.0  #: paper lines above this × our largest bar are noted, not drawn
FORCE_LIMIT_N = 8.0  #: the supervisor's hard limit (DESIGN.md §5), drawn for reference


def label(strategy: str) -> str:
    """The legend name of a strategy."""
    return _LABELS.get(strategy, strategy.upper())


def plot_tracking(traces: Sequence[Trace], path: Path, title: str = "") -> Path:
    """Fig. 7 style, strategies overlaid: per joint, (a) true contact force against the target
    over the whole run, (a') the same around first contact (time since contact), (b) joint angle.
    """
    fig, axes = plt.subplots(3, 4, figsize=(17, 9.5))
    target = traces[0].target_n if traces else 6.0
    peaks = [float(np.nanmax(tr.force_n)) for tr in traces if tr.t_s.size]
    f_top = max([target * 1.4] + [f * 1.05 for f in peaks if np.isfinite(f)])
    for tr in traces:
        c = _COLOURS.get(tr.strategy)
        name = label(tr.strategy) + ("" if tr.outcome == "fitted" else f" ({tr.outcome})")
        for j in range(4):
            f = tr.force_n[:, j]
            axes[0, j].plot(tr.t_s, f, color=c, lw=1.0, label=name)
            if tr.t_fitted_s is not None:
                axes[0, j].axvline(tr.t_fitted_s, color=c, ls=":", lw=0.7)
            t_c = tr.contact_s[j]
            if t_c is not None:
                sel = (tr.t_s >= t_c - ZOOM_BEFORE_S) & (tr.t_s <= t_c + ZOOM_AFTER_S)
                axes[1, j].plot(tr.t_s[sel] - t_c, f[sel], color=c, lw=1.0, label=name)
            axes[2, j].plot(tr.t_s, tr.angle_deg[:, j], color=c, lw=1.0, label=name)
    for j in range(4):
        for row in (0, 1):
            ax = axes[row, j]
            ax.axhline(target, color="k", ls="--", lw=0.8, label="target")
            ax.axhline(FORCE_LIMIT_N, color="tab:red", ls="-.", lw=0.6, label="8 N limit")
            ax.set_ylim(-0.2, max(f_top, FORCE_LIMIT_N + 0.3))
            ax.set_ylabel("N")
        axes[0, j].set_title(f"joint {j + 1}: contact force")
        axes[0, j].set_xlabel("s (dotted: hold starts)")
        axes[1, j].set_title(f"joint {j + 1}: force after first contact")
        axes[1, j].set_xlabel("s since contact")
        axes[1, j].set_xlim(-ZOOM_BEFORE_S, ZOOM_AFTER_S)
        axes[2, j].set_title(f"joint {j + 1}: angle")
        axes[2, j].set_ylabel("deg")
        axes[2, j].set_xlabel("s")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=8, ncol=len(labels))
    fig.suptitle(title, x=0.02, ha="left")
    # fixed margins: tight_layout costs ~1 s a figure on these 12 panels
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.06, top=0.90, wspace=0.22, hspace=0.5)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


_BAR_PANELS = (
    ("overshoot_pct", "overshoot (%)", "(a) overshoot per joint"),
    ("rmse_n", "steady RMSE (N)", "(b) RMSE per joint, steady window"),
    ("rmse_contact_n", "RMSE from contact (N)", "(b') RMSE per joint, contact to end of hold"),
)


def plot_bars(
    table: Mapping[str, Mapping[str, Sequence[float | None]]],
    path: Path,
    paper: Mapping[str, Mapping[str, Mapping[str, float]]],
    title: str = "",
) -> Path:
    """Fig. 8 style: per joint and strategy, the mean of each figure over the patients.

    ``table[strategy][figure]`` holds 4 per-joint means (None: no value). ``paper[source]
    [strategy][figure]`` draws the paper's mean as a line: dotted for ``"simulation"``,
    dash-dot for ``"experiment"``; the paper's RMSE is drawn on the steady-RMSE panel.
    """
    strategies = list(table)
    fig, axes = plt.subplots(1, len(_BAR_PANELS), figsize=(17, 4.6))
    width = 0.8 / max(len(strategies), 1)
    x = np.arange(4)
    styles = {"simulation": ":", "experiment": "-."}
    for ax, (key, ylabel, panel_title) in zip(axes, _BAR_PANELS, strict=True):
        bar_max = 0.0
        notes: list[str] = []
        for i, s in enumerate(strategies):
            vals = [math.nan if v is None else float(v) for v in table[s].get(key, [None] * 4)]
            ax.bar(x + i * width, vals, width, color=_COLOURS.get(s), label=label(s))
            bar_max = max([bar_max] + [v for v in vals if math.isfinite(v)])
            missing = [str(j) for j, v in enumerate(vals, start=1) if not math.isfinite(v)]
            if missing:
                notes.append(f"no value: {label(s)} joint {','.join(missing)}")
        # a paper line far above our bars would flatten them: note it in text instead
        scale_max = bar_max if bar_max > 0 else 1.0
        off_scale: list[str] = []
        for source, ls in styles.items():
            for s in strategies:
                ref = paper.get(source, {}).get(s, {}).get(key)
                if ref is None:
                    continue
                if ref <= OFF_SCALE_FACTOR * scale_max:
                    ax.axhline(ref, color=_COLOURS.get(s), ls=ls, lw=1.0)
                    bar_max = max(bar_max, ref)
                else:
                    off_scale.append(f"{label(s)} {source[:3]}. {ref:g}")
        ax.set_ylim(0, 1.15 * bar_max if bar_max > 0 else 1.0)
        if off_scale:
            notes.append("paper, off scale: " + ", ".join(off_scale))
        if notes:
            ax.text(0.02, 0.97, "\n".join(notes), transform=ax.transAxes, fontsize=7, va="top")
        ax.set_xticks(x + width * (len(strategies) - 1) / 2, [f"joint {j}" for j in range(1, 5)])
        ax.set_ylabel(ylabel)
        ax.set_title(panel_title, fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle(
        (title + "  " if title else "") + "lines: paper means (dotted simulation, dash-dot "
        "experiment)",
        fontsize=10,
    )
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.1, top=0.86, wspace=0.2)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
