"""scikit-fuzzy reference of the FAVIC fuzzy system (paper eq. 6–7), built from fuzzy_rules.

This is the yardstick the fast loop evaluator (``fuzzy_fast``) is tested and benchmarked against;
it is far too slow for the 200 Hz loop (one ``compute()`` of the 49 rules takes tens of ms).

Inference is plain Mamdani, scikit-fuzzy's defaults spelled out: Gaussian memberships
(``gaussmf``), AND = min, each rule's output set clipped at its firing strength, aggregation =
max, and centroid defuzzification. The paper calls its defuzzification a "weighted average":
the centroid *is* the membership-weighted average of the output universe,
Δ = ∫ y·μ(y) dy / ∫ μ(y) dy, which is how we read it.

Two scikit-fuzzy pitfalls are handled here:

* With the default ``cache=True, lenient=True`` an input that fires no rule yields ``{}`` once and
  then the *previous* input's output is returned from the cache, silently. The simulation is
  built with ``cache=False`` and a missing output raises instead of being papered over.
* Outside its universe an antecedent's membership is 0 (no rule fires), so inputs are clipped to
  the universes before they are fed in, as the fast evaluator does.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import skfuzzy as fuzz
from skfuzzy import control as ctrl

from backend.control.fuzzy_rules import GRADES, FuzzySpec, rules

DF_LABEL = "delta_f"
DFC_LABEL = "delta_fc"
DB_LABEL = "delta_b"
DK_LABEL = "delta_k"


def _variable_terms(
    var: ctrl.Antecedent | ctrl.Consequent, spec: FuzzySpec, half_range: float
) -> None:
    sigma = spec.sigma(half_range)
    for name, centre in zip(GRADES, spec.centres(half_range), strict=True):
        var[name] = fuzz.gaussmf(var.universe, centre, sigma)


def build_control_system(spec: FuzzySpec | None = None) -> ctrl.ControlSystem:
    """The scikit-fuzzy Mamdani ``ControlSystem`` of the 49 rules (paper eq. 6–7)."""
    s = spec if spec is not None else FuzzySpec()
    df = ctrl.Antecedent(np.linspace(-s.df_max_n, s.df_max_n, s.input_points), DF_LABEL)
    dfc = ctrl.Antecedent(np.linspace(-s.dfc_max_n_s, s.dfc_max_n_s, s.input_points), DFC_LABEL)
    db = ctrl.Consequent(
        np.linspace(-s.b_limit, s.b_limit, s.output_points), DB_LABEL, defuzzify_method="centroid"
    )
    dk = ctrl.Consequent(
        np.linspace(-s.k_limit, s.k_limit, s.output_points), DK_LABEL, defuzzify_method="centroid"
    )
    for var, half in ((df, s.df_max_n), (dfc, s.dfc_max_n_s), (db, s.b_limit), (dk, s.k_limit)):
        _variable_terms(var, s, half)
    for out in (db, dk):
        out.accumulation_method = np.fmax  # max aggregation (scikit-fuzzy's default, explicit)
    rule_list = [
        ctrl.Rule(df[g_f] & dfc[g_fc], (db[g_b], dk[g_k]), label=f"{g_f}_{g_fc}", and_func=np.fmin)
        for g_f, g_fc, g_b, g_k in rules()
    ]
    return ctrl.ControlSystem(rule_list)


def build_simulation(spec: FuzzySpec | None = None) -> ctrl.ControlSystemSimulation:
    """A ``ControlSystemSimulation`` with the cache off (see the module docstring)."""
    return ctrl.ControlSystemSimulation(build_control_system(spec), cache=False)


def reference_eval(
    sim: ctrl.ControlSystemSimulation,
    df: float,
    dfc: float,
    spec: FuzzySpec | None = None,
) -> tuple[float, float]:
    """(Δb_f, Δk_f) from scikit-fuzzy for force error ``df`` (N) and its rate ``dfc`` (N/s).

    Inputs are clipped to the universes of ``spec`` (default: ``FuzzySpec()``; pass the spec the
    simulation was built from). A NaN input returns the neutral (0.0, 0.0), like the fast
    evaluator. Raises ``RuntimeError`` if scikit-fuzzy produces no output.
    """
    s = spec if spec is not None else FuzzySpec()
    if math.isnan(df) or math.isnan(dfc):
        return (0.0, 0.0)
    sim.input[DF_LABEL] = min(max(float(df), -s.df_max_n), s.df_max_n)
    sim.input[DFC_LABEL] = min(max(float(dfc), -s.dfc_max_n_s), s.dfc_max_n_s)
    with warnings.catch_warnings():
        # scikit-fuzzy 0.5 calls np.maximum(a, b, out) positionally: deprecated by numpy, harmless
        warnings.filterwarnings("ignore", "Passing more than 2 positional", DeprecationWarning)
        sim.compute()
    out = sim.output
    if DB_LABEL not in out or DK_LABEL not in out:
        raise RuntimeError(f"scikit-fuzzy fired no rule for δ_f={df!r}, δ_fc={dfc!r}: {out!r}")
    return (float(out[DB_LABEL]), float(out[DK_LABEL]))
