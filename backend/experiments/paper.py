"""The paper's published figures, in one place (DESIGN.md §2; paper §5, Fig. 8 and Table 3).

``compare`` prints its results beside these and ``--json`` carries them under ``"paper"``.
Every figure is the mean over the four keel sections (and, for the experiment, the subjects).
The RMSE unit is N (eq. 8 on the contact force); the paper does not state its window.
"""

from __future__ import annotations

from typing import Final

#: source → strategy → figure. Strategy keys are :class:`backend.control.params.Strategy` values.
PAPER_FIGURES: Final[dict[str, dict[str, dict[str, float]]]] = {
    "simulation": {
        "cic": {"overshoot_pct": 28.468, "rmse_n": 0.548},
        "avic": {"overshoot_pct": 19.463, "rmse_n": 0.137},
        "favic": {"overshoot_pct": 2.122, "rmse_n": 0.6903},
    },
    "experiment": {
        "cic": {"overshoot_pct": 15.307, "rmse_n": 0.147},
        "avic": {"overshoot_pct": 8.984, "rmse_n": 0.102},
        "favic": {"overshoot_pct": 1.74, "rmse_n": 0.024},
    },
}

#: caveats that travel with the figures (printed under the comparison, and in the JSON)
PAPER_NOTES: Final[dict[str, str]] = {
    "simulation.favic.rmse_n": (
        "0.6903 as printed; likely a typo (the text calls it precise tracking, and it is "
        "larger than CIC's 0.548)"
    ),
    "rmse_window": "the paper does not say over which window its RMSE is taken",
    "avic_b110": "not in the paper: AVIC with the fuzzy loop's maximum damping b0 + b_l",
}

#: the paper's design requirement on overshoot (§5: "keeping the overshoot below 30 %")
PAPER_OVERSHOOT_REQUIREMENT_PCT: Final[float] = 30.0


def paper_figure(source: str, strategy: str, figure: str) -> float | None:
    """One published figure, or None where the paper has none (e.g. ``avic_b110``)."""
    return PAPER_FIGURES.get(source, {}).get(strategy, {}).get(figure)


def paper_document() -> dict[str, object]:
    """The figures and notes as one JSON-ready document."""
    return {
        "figures": {src: {s: dict(v) for s, v in d.items()} for src, d in PAPER_FIGURES.items()},
        "notes": dict(PAPER_NOTES),
        "overshoot_requirement_pct": PAPER_OVERSHOOT_REQUIREMENT_PCT,
    }
