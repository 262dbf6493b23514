"""Fast FAVIC fuzzy evaluator for the 200 Hz loop (paper eq. 6–7): precomputed table, bilinear.

``FastFuzzy`` evaluates the same Mamdani system as the scikit-fuzzy reference
(``fuzzy_reference``) — Gaussian memberships, AND = min, each rule's output set clipped at its
firing strength, max aggregation, centroid (= the paper's weighted average) over the output
universe — but in two stages:

* at construction, ``mamdani_exact`` (vectorised numpy, no scikit-fuzzy) evaluates the system on
  a ``grid`` × ``grid`` lattice spanning both input universes, edges included;
* ``evaluate`` interpolates that table bilinearly in pure Python floats: a few µs per call, no
  allocation, no numpy, no state — so it can never return an empty, stale or NaN output.

Input handling in ``evaluate``:

* inputs beyond the universes, ±inf included, are clipped to the edge (the limit of the output
  as the input grows: the edge grades saturate);
* a NaN in either input returns the neutral (0.0, 0.0). NaN has no direction, so no correction
  can be justified; zero corrections leave b and k at their Table 1 base values b0 = 80 and
  k0 = 50, a known stable impedance, whereas any other value would push the joint stiffer or
  softer on the strength of a broken measurement. NaN is not a force reading: the safety
  supervisor faults on it separately (DESIGN.md §5); this only keeps the controller well-defined
  for the cycle in which that happens.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from backend.control.fuzzy_rules import N_GRADES, FuzzySpec, rule_index_arrays

FloatArray = npt.NDArray[np.float64]

_CHUNK = 1024  # input points per vectorised block: bounds memory to ~CHUNK × 7 × points floats


def _gauss(x: FloatArray, centres: FloatArray, sigma: float) -> FloatArray:
    """Memberships of x (shape (n,)) in Gaussian grades with these centres: shape (n, 7)."""
    z = (x[:, None] - centres[None, :]) / sigma
    out: FloatArray = np.exp(-0.5 * z * z)
    return out


def _centroid_weights(universe: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weights (w, v) with ∫μ dy = w·μ and ∫y·μ dy = v·μ for μ linear between samples.

    This is the exact centroid of the piecewise-linear membership, as scikit-fuzzy computes it.
    """
    h = np.diff(universe)
    w = np.zeros_like(universe)
    v = np.zeros_like(universe)
    w[:-1] += h / 2.0
    w[1:] += h / 2.0
    v[:-1] += h * (2.0 * universe[:-1] + universe[1:]) / 6.0
    v[1:] += h * (universe[:-1] + 2.0 * universe[1:]) / 6.0
    return w, v


class _Mamdani:
    """Vectorised numpy Mamdani inference of one ``FuzzySpec`` and the rule table."""

    def __init__(self, spec: FuzzySpec) -> None:
        self.spec = spec
        s = spec
        self._c_f = np.array(s.centres(s.df_max_n))
        self._c_fc = np.array(s.centres(s.dfc_max_n_s))
        self._sig_f = s.sigma(s.df_max_n)
        self._sig_fc = s.sigma(s.dfc_max_n_s)
        b_idx, k_idx = rule_index_arrays()
        # one-hot (49, 7): which output grade each rule (7·r + c) points at
        self._onehot_b = np.eye(N_GRADES, dtype=bool)[list(b_idx)]
        self._onehot_k = np.eye(N_GRADES, dtype=bool)[list(k_idx)]
        self._outputs = []
        for half in (s.b_limit, s.k_limit):
            y = np.linspace(-half, half, s.output_points)
            mf = _gauss(y, np.array(s.centres(half)), s.sigma(half)).T  # (7, points)
            w, v = _centroid_weights(y)
            self._outputs.append((mf, w, v))

    def _defuzz(self, fire: FloatArray, onehot: npt.NDArray[np.bool_], out: int) -> FloatArray:
        """Centroid of max_g min(strength_g, μ_g(y)); fire is (n, 49)."""
        mf, w, v = self._outputs[out]
        # strength of each output grade = max firing over the rules that point at it
        strength = np.max(np.where(onehot[None, :, :], fire[:, :, None], 0.0), axis=1)  # (n, 7)
        agg = np.max(np.minimum(strength[:, :, None], mf[None, :, :]), axis=1)  # (n, points)
        den = agg @ w
        num = agg @ v
        res: FloatArray = np.divide(num, den, out=np.zeros_like(num), where=den > 0.0)
        return res

    def __call__(self, df: FloatArray, dfc: FloatArray) -> tuple[FloatArray, FloatArray]:
        s = self.spec
        x = np.clip(np.asarray(df, dtype=np.float64).ravel(), -s.df_max_n, s.df_max_n)
        y = np.clip(np.asarray(dfc, dtype=np.float64).ravel(), -s.dfc_max_n_s, s.dfc_max_n_s)
        db = np.empty_like(x)
        dk = np.empty_like(x)
        for lo in range(0, x.size, _CHUNK):
            sl = slice(lo, lo + _CHUNK)
            mu_f = _gauss(x[sl], self._c_f, self._sig_f)
            mu_fc = _gauss(y[sl], self._c_fc, self._sig_fc)
            fire = np.minimum(mu_f[:, :, None], mu_fc[:, None, :]).reshape(-1, N_GRADES**2)
            db[sl] = self._defuzz(fire, self._onehot_b, 0)
            dk[sl] = self._defuzz(fire, self._onehot_k, 1)
        return db, dk


def mamdani_exact(
    df: npt.ArrayLike, dfc: npt.ArrayLike, spec: FuzzySpec | None = None
) -> tuple[FloatArray, FloatArray]:
    """(Δb_f, Δk_f) arrays by direct vectorised Mamdani inference (paper eq. 6–7), no table.

    ``df`` (N) and ``dfc`` (N/s) broadcast together; inputs are clipped to the universes (NaN is
    not handled here: it propagates). Gaussian memberships are exact; the output sets are sampled
    at ``spec.output_points`` and defuzzified by the exact centroid of their piecewise-linear
    interpolation, as scikit-fuzzy does. Results have the broadcast shape of the inputs.
    """
    a, b = np.broadcast_arrays(np.asarray(df, dtype=np.float64), np.asarray(dfc, dtype=np.float64))
    db, dk = _Mamdani(spec if spec is not None else FuzzySpec())(a, b)
    return db.reshape(a.shape), dk.reshape(a.shape)


class FastFuzzy:
    """The loop's FAVIC fuzzy evaluator: table of the exact Mamdani, bilinear interpolation.

    ``grid`` points per input axis (edges included); 121 gives ≈0.1 N and ≈1 N/s cells.
    """

    def __init__(self, spec: FuzzySpec | None = None, grid: int = 121) -> None:
        if grid < 2:
            raise ValueError(f"grid must be ≥ 2, got {grid}")
        self.spec = spec if spec is not None else FuzzySpec()
        self.grid = grid
        s = self.spec
        xs = np.linspace(-s.df_max_n, s.df_max_n, grid)
        ys = np.linspace(-s.dfc_max_n_s, s.dfc_max_n_s, grid)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        db, dk = mamdani_exact(gx, gy, s)
        # Pure-Python flat row-major tables (row = δ_f index) for float-only lookups.
        self._tb: list[float] = [float(v) for v in db.ravel()]
        self._tk: list[float] = [float(v) for v in dk.ravel()]
        self._n = grid
        self._last = float(grid - 1)
        self._x0 = -s.df_max_n
        self._y0 = -s.dfc_max_n_s
        self._sx = (grid - 1) / (2.0 * s.df_max_n)
        self._sy = (grid - 1) / (2.0 * s.dfc_max_n_s)

    def evaluate(self, df_n: float, dfc_n_s: float) -> tuple[float, float]:
        """(Δb_f, Δk_f) for force error δ_f = f_e − f_d (N) and its rate δ_fc (N/s), eq. 6–7.

        Out-of-universe inputs (±inf too) are clipped to the edge; NaN gives (0.0, 0.0).
        """
        x = float(df_n)
        y = float(dfc_n_s)
        if x != x or y != y:  # NaN: neutral output (module docstring)
            return (0.0, 0.0)
        last = self._last
        u = (x - self._x0) * self._sx
        u = 0.0 if u <= 0.0 else (last if u >= last else u)
        w = (y - self._y0) * self._sy
        w = 0.0 if w <= 0.0 else (last if w >= last else w)
        i = int(u)
        j = int(w)
        n = self._n
        if i >= n - 1:
            i = n - 2
        if j >= n - 1:
            j = n - 2
        fu = u - i
        fw = w - j
        k00 = i * n + j
        k10 = k00 + n
        tb = self._tb
        tk = self._tk
        a0 = tb[k00] + (tb[k00 + 1] - tb[k00]) * fw
        a1 = tb[k10] + (tb[k10 + 1] - tb[k10]) * fw
        c0 = tk[k00] + (tk[k00 + 1] - tk[k00]) * fw
        c1 = tk[k10] + (tk[k10 + 1] - tk[k10]) * fw
        return (a0 + (a1 - a0) * fu, c0 + (c1 - c0) * fu)

    def __repr__(self) -> str:
        return f"FastFuzzy(spec={self.spec!r}, grid={self.grid})"
