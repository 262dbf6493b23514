"""PNG figures in the manner of the paper's Fig. 7 (force tracking, position) and Fig. 8 (bars)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on a bedside box or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from backend.experiments.run import FitRun  # noqa: E402

_COLOURS = {"cic": "tab:blue", "avic": "tab:orange", "favic": "tab:green", "avic_b110": "tab:gray"}


def plot_tracking(runs: Sequence[FitRun], path: Path, title: str = "") -> Path:
    """Fig. 7 style: per joint, contact force (true) vs target, and joint angle, per strategy."""
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.5), sharex=False)
    for r in runs:
        c = _COLOURS.get(r.strategy, None)
        for j in range(4):
            f = r.joint_true_force(j + 1)
            axes[0, j].plot(r.t_s, f, color=c, lw=1.0, label=r.strategy.upper())
            axes[1, j].plot(r.t_s, r.angle_deg[:, j], color=c, lw=1.0, label=r.strategy.upper())
    target = 6.0
    for j in range(4):
        axes[0, j].axhline(target, color="k", ls="--", lw=0.8, label="target")
        axes[0, j].set_title(f"joint {j + 1} force")
        axes[0, j].set_ylabel("N")
        axes[0, j].set_ylim(-0.2, 9.0)
        axes[1, j].set_title(f"joint {j + 1} angle")
        axes[1, j].set_ylabel("deg")
        axes[1, j].set_xlabel("s")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_bars(
    table: dict[str, dict[str, list[float]]], path: Path, paper: dict[str, dict[str, float]]
) -> Path:
    """Fig. 8 style: mean overshoot and RMSE per joint, per strategy, beside the paper's means."""
    strategies = list(table)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / max(len(strategies), 1)
    x = np.arange(4)
    for i, s in enumerate(strategies):
        for ax, key in zip(axes, ("overshoot_pct", "rmse_n"), strict=True):
            vals = table[s][key]
            ax.bar(x + i * width, vals, width, color=_COLOURS.get(s), label=s.upper())
    for ax, key, label in zip(
        axes, ("overshoot_pct", "rmse_n"), ("overshoot (%)", "steady RMSE (N)"), strict=True
    ):
        ax.set_xticks(x + width * (len(strategies) - 1) / 2, [f"joint {j}" for j in range(1, 5)])
        ax.set_ylabel(label)
        for s in strategies:
            ref = paper.get(s, {}).get(key)
            if ref is not None:
                ax.axhline(ref, color=_COLOURS.get(s), ls=":", lw=1.0)
        ax.legend(fontsize=8)
    axes[0].set_title("overshoot per joint (dotted: paper, simulation)")
    axes[1].set_title("RMSE per joint (dotted: paper, simulation)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
