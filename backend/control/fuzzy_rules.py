"""FAVIC fuzzy rule base (paper eq. 6–7), defined once as data: universes, grades, 49-rule table.

Every other fuzzy module (the scikit-fuzzy reference, the fast loop evaluator, the docs) reads its
numbers from here. The paper (eq. 6–7, Table 1) fixes only the structure — two inputs, two
outputs, seven Gaussian grades, weighted-average defuzzification, output limits b_l = 30 and
k_l = 50 — and the two principles of the rules. The choices it leaves open are made here:

* δ_f = f_e − f_d ∈ [−4, +4] N: the fuzzy loop matters in the last newtons before the target;
  the whole approach from 0 N reads as NB.
* δ_fc = dδ_f/dt ∈ [−120, +120] N/s: contact against stiff tissue raises the force at
  50–150 N/s; sensor noise (~10 N/s after the rate filter) stays inside Z.
* Δb_f ∈ [−b_l, +b_l] and Δk_f ∈ [−k_l, +k_l] with b_l = 30, k_l = 50 (Table 1).
* Seven Gaussian grades NB…PB evenly spaced over each universe (centres at the edges and every
  1/6 of the range), sigma = ``width_frac`` × spacing = 0.4 × spacing: neighbours cross at
  exp(−0.78) ≈ 0.46 of their peak, so inside the universes the nearest grade of each input fires
  at ≥ 0.46 and the rule base never goes silent. These defaults equal ImpedanceParams'.
* The rule table (i, j = grade indices −3…+3 of δ_f and δ_fc; ΔB, ΔK the output grades) is
  written out below and explained in docs/CONTROL.md. It keeps both of the paper's principles in
  every same-sign cell — too much force and rising (i, j > 0): larger b, smaller k; too little
  and falling (i, j < 0): smaller b, larger k — and fills the cells the paper leaves open so the
  joint is braked while the force rises toward the target (i < 0, j > 0: larger b and k) and is
  left at its base impedance near the target (i, j ≈ 0: Z, Z), where a changed k would shift the
  force the joint settles at. A first table of the form ΔB = sat(−i + 2j), ΔK = sat(−2i + j)
  (DESIGN.md §2) braked well but kept k raised below the target and left the final approach to
  the slow adaptation; see docs/CONTROL.md "Rule table".
"""

from __future__ import annotations

from dataclasses import dataclass

GRADES: tuple[str, ...] = ("NB", "NM", "NS", "Z", "PS", "PM", "PB")
"""The seven linguistic grades, most negative first."""

GRADE_INDEX: dict[str, int] = {name: k - 3 for k, name in enumerate(GRADES)}
"""Grade name → signed index −3…+3 (NB = −3, Z = 0, PB = +3)."""

N_GRADES = len(GRADES)


@dataclass(frozen=True)
class FuzzySpec:
    """Universes and membership shapes of the FAVIC fuzzy system (paper eq. 6–7, Table 1).

    Inputs: force error δ_f = f_e − f_d (N) and its rate δ_fc (N/s). Outputs: the damping and
    stiffness corrections Δb_f and Δk_f added to b and k in eq. 7. Each variable carries the seven
    ``GRADES`` as Gaussians evenly spaced over its universe with sigma = ``width_frac`` × spacing.
    """

    df_max_n: float = 4.0
    """Half-range of the δ_f universe [−df_max_n, +df_max_n] (N)."""
    dfc_max_n_s: float = 120.0
    """Half-range of the δ_fc universe (N/s)."""
    b_limit: float = 30.0
    """b_l of Table 1: Δb_f ∈ [−b_l, +b_l] (damping units, N·s/rad)."""
    k_limit: float = 50.0
    """k_l of Table 1: Δk_f ∈ [−k_l, +k_l] (stiffness units, N/rad)."""
    width_frac: float = 0.4
    """Gaussian sigma as a fraction of the spacing between neighbouring grade centres."""
    output_points: int = 201
    """Samples of each output universe (defuzzification resolution)."""
    input_points: int = 1201
    """Samples of each input universe for scikit-fuzzy, which interpolates memberships linearly
    between samples (the fast evaluator uses the exact Gaussian)."""

    def __post_init__(self) -> None:
        for name in ("df_max_n", "dfc_max_n_s", "b_limit", "k_limit", "width_frac"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"FuzzySpec.{name} must be > 0, got {getattr(self, name)!r}")
        if self.output_points < 3 or self.input_points < 3:
            raise ValueError("FuzzySpec universes need at least 3 samples")

    def half_ranges(self) -> tuple[float, float, float, float]:
        """Half-ranges of (δ_f, δ_fc, Δb_f, Δk_f)."""
        return (self.df_max_n, self.dfc_max_n_s, self.b_limit, self.k_limit)

    @staticmethod
    def centres(half_range: float) -> tuple[float, ...]:
        """Centres of the seven grades on the universe [−half_range, +half_range]."""
        step = half_range / 3.0
        return tuple(k * step for k in range(-3, 4))

    def sigma(self, half_range: float) -> float:
        """Gaussian sigma on a universe of the given half-range (width_frac × spacing)."""
        return self.width_frac * half_range / 3.0


# Rows: δ_f grade NB…PB; columns: δ_fc grade NB…PB. Checked against the paper's principles by
# tests/control/test_fuzzy.py.
DELTA_B_TABLE: tuple[tuple[str, ...], ...] = (
    ("NS", "NS", "NS", "Z", "PB", "PB", "PB"),  # δ_f NB
    ("NM", "NM", "NS", "NS", "PB", "PB", "PB"),  # δ_f NM
    ("NB", "NB", "NM", "NS", "PM", "PB", "PB"),  # δ_f NS
    ("NS", "NS", "NS", "Z", "PS", "PM", "PB"),  # δ_f Z
    ("Z", "Z", "Z", "Z", "PS", "PM", "PB"),  # δ_f PS
    ("Z", "Z", "Z", "PS", "PM", "PB", "PB"),  # δ_f PM
    ("Z", "Z", "Z", "PS", "PM", "PB", "PB"),  # δ_f PB
)
"""ΔB output grade for each (δ_f grade, δ_fc grade)."""

DELTA_K_TABLE: tuple[tuple[str, ...], ...] = (
    ("PS", "PS", "PS", "Z", "PB", "PB", "PB"),  # δ_f NB
    ("PS", "PS", "PS", "Z", "PB", "PB", "PB"),  # δ_f NM
    ("PS", "PS", "PS", "Z", "PM", "PB", "PB"),  # δ_f NS
    ("Z", "Z", "Z", "Z", "PS", "PM", "PB"),  # δ_f Z
    ("NS", "NS", "Z", "Z", "NS", "NS", "NS"),  # δ_f PS
    ("NS", "NS", "Z", "Z", "NS", "NM", "NM"),  # δ_f PM
    ("NS", "NS", "Z", "Z", "NM", "NB", "NB"),  # δ_f PB
)
"""ΔK output grade for each (δ_f grade, δ_fc grade)."""

def rules() -> list[tuple[str, str, str, str]]:
    """The 49 rules as (δ_f grade, δ_fc grade, ΔB grade, ΔK grade), row-major."""
    return [
        (GRADES[r], GRADES[c], DELTA_B_TABLE[r][c], DELTA_K_TABLE[r][c])
        for r in range(N_GRADES)
        for c in range(N_GRADES)
    ]


def rule_index_arrays() -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Output grade positions 0…6 of ΔB and ΔK for the 49 rules, row-major (rule = 7·r + c)."""
    b = tuple(GRADES.index(DELTA_B_TABLE[r][c]) for r in range(N_GRADES) for c in range(N_GRADES))
    k = tuple(GRADES.index(DELTA_K_TABLE[r][c]) for r in range(N_GRADES) for c in range(N_GRADES))
    return b, k


def _markdown_table(title: str, table: tuple[tuple[str, ...], ...]) -> str:
    head = f"| {title}: δ_f ↓ / δ_fc → | " + " | ".join(GRADES) + " |"
    rule = "|---|" + "---|" * N_GRADES
    rows = [f"| **{GRADES[r]}** | " + " | ".join(table[r]) + " |" for r in range(N_GRADES)]
    return "\n".join([head, rule, *rows])


def rules_markdown(spec: FuzzySpec | None = None) -> str:
    """Render the spec and the two 7×7 rule tables as Markdown (for docs/CONTROL.md)."""
    s = spec if spec is not None else FuzzySpec()
    lines = [
        "| variable | universe | grade centres | Gaussian sigma |",
        "|---|---|---|---|",
    ]
    names = ("δ_f = f_e − f_d (N)", "δ_fc = dδ_f/dt (N/s)", "Δb_f", "Δk_f")
    for name, half in zip(names, s.half_ranges(), strict=True):
        centres = ", ".join(f"{c:g}" for c in s.centres(half))
        lines.append(f"| {name} | [−{half:g}, +{half:g}] | {centres} | {s.sigma(half):g} |")
    return "\n".join(
        [
            *lines,
            "",
            "Rows: δ_f grade; columns: δ_fc grade; cells: the output grade of ΔB or ΔK.",
            "",
            _markdown_table("ΔB", DELTA_B_TABLE),
            "",
            _markdown_table("ΔK", DELTA_K_TABLE),
            "",
        ]
    )
