"""One axis of the fixed-assignment model: a small, sparse linear program.

With every box-side binary of the big-M model fixed (Richards & How, ACC 2002; see
`milp.py`), each avoid constraint bounds one coordinate of one sample, so the model splits
into two independent problems, one per axis. In the samples' positions p_1..p_{N+1} and
velocities v_1..v_{N+1} as the variables (the inputs eliminated: u_k = (v_{k+1} - v_k) / tau,
which makes the exact zero-order-hold step p_{k+1} = p_k + tau (v_k + v_{k+1}) / 2):

    p_{k+1} - p_k - tau (v_k + v_{k+1}) / 2 = 0,   |v_{k+1} - v_k| <= u_max tau   (rows)
    lo_k <= p_k <= hi_k,  |v_k| <= v_max,  |v_N| <= v_tol,  v_{N+1} = 0         (bounds)

Every avoid, field and target constraint is a variable bound, and each row has two or
three entries, so the bounded dual simplex of HiGHS (Huangfu & Hall, "Parallelizing the
dual revised simplex method", Math. Prog. Comp. 2018) solves it in well
under a millisecond. The matrix depends only on N and tau and is built once; HiGHS's own
Python package (`highspy`) takes the model directly (no `linprog` input checking), through
a solver object the caller passes in (`AxisLpSolver`). highspy is imported only when an LP
is solved.

Failsafe stops (`contingency`): the stop of sample k after a coast T_c and full braking
reaches p + v T_c + v|v|/(2 u_max) (plus at most u_max tau²/8 for the last, partial
braking step, which the chord-gap inflation of the bounds absorbs), monotonically, so it is
clear iff that extreme point satisfies the sample's stop bounds. The reach is convex in v,
so it is bounded from inside by tangent cuts: for s_i in [0, v_max],

    stop_lo + eps - s_i²/(2a) <= p_k + (T_c + s_i/a) v_k <= stop_hi - eps + s_i²/(2a)

with eps = h²/(8a) for a cut spacing h, the largest gap between the parabola and its
tangents. One row per cut and sample, two entries each: still a tiny LP, but the speed
limit near a face is the true stopping distance, not the chord v (T_c + v_max/(2a)).
"""

from __future__ import annotations

from functools import cache, lru_cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import highspy

_SLACK = 1e-6  # as milp.py: kept inside every bound so that re-simulation never crosses one
_CUTS = 9  # tangent cuts of the stopping reach per sample (spacing v_max / 8)


def stop_cuts(
    coast_s: float, u_max: float, v_max: float, n_cuts: int = _CUTS,
) -> tuple[tuple[float, ...], ...]:
    """(v coefficient, offset) per tangent cut, and eps as the last row's offset.

    Row i reads  lo - off_i + eps <= p + c_i v <= hi + off_i - eps  with c_i = T_c + s_i/a
    and off_i = s_i²/(2a); a single cut at s = 0 when v_max is 0.
    """
    s = np.linspace(0.0, v_max, max(n_cuts, 2)) if v_max > 0 else np.zeros(1)
    h = float(s[1] - s[0]) if len(s) > 1 else 0.0
    eps = h * h / (8.0 * u_max)
    rows = tuple((float(coast_s + si / u_max), float(si * si / (2.0 * u_max))) for si in s)
    return (*rows, (0.0, eps))


@lru_cache(maxsize=512)
def _matrix(n: int, tau: float, coefs: tuple[float, ...] = ()) -> tuple[np.ndarray, ...]:
    """CSC arrays (start, index, value) of the 2(n+1) rows (and the stop cuts) over 2(n+1)
    columns; coefs: the v coefficients of the stop cuts, one block of n+1 rows each."""
    m = n + 1
    rows, cols, vals = [], [], []
    for i, c in enumerate(coefs):  # rows 2m + i m + k: p_k + c v_k (samples 1..n+1)
        for k in range(m):
            rows += [2 * m + i * m + k, 2 * m + i * m + k]
            cols += [k, m + k]
            vals += [1.0, c]
    for k in range(m):  # row k: step k's position; row m + k: step k's velocity change
        rows += [k, k]
        cols += [k, m + k]
        vals += [1.0, -0.5 * tau]
        rows.append(m + k)
        cols.append(m + k)
        vals.append(1.0)
        if k > 0:
            rows += [k, k, m + k]
            cols += [k - 1, m + k - 1, m + k - 1]
            vals += [-1.0, -0.5 * tau, -1.0]
    order = np.lexsort((rows, cols))
    r_idx, c_idx = np.array(rows)[order], np.array(cols)[order]
    start = np.searchsorted(c_idx, np.arange(2 * m + 1)).astype(np.int32)
    return start, r_idx.astype(np.int32), np.array(vals, float)[order]


def solve_axis(
    p0: float, v0: float, lo: np.ndarray, hi: np.ndarray, n: int, tau: float, u_max: float,
    v_max: float, v_tol: float, stop: tuple[np.ndarray, np.ndarray, float] | None = None,
    solver: AxisLpSolver | None = None,
) -> np.ndarray | None:
    """Inputs (n+1,) for one axis, or None when infeasible.

    lo, hi (n+2,): bounds on samples 0..n+1 (row 0, the start, is ignored); samples n and
    n+1 must already carry the target's bounds. stop: (stop_lo, stop_hi, coast_s), the
    bounds (n+2,) each sample's failsafe stop must keep (row 0 ignored; an infinite one
    leaves that sample's stop free). solver: the HiGHS instance to use (a new one if None).
    """
    m = n + 1
    col_lo = np.empty(2 * m)
    col_hi = np.empty(2 * m)
    col_lo[:m] = lo[1:] + _SLACK
    col_hi[:m] = hi[1:] - _SLACK
    col_lo[m:], col_hi[m:] = -v_max, v_max
    col_lo[m + n - 1], col_hi[m + n - 1] = -v_tol + _SLACK, v_tol - _SLACK
    col_lo[-1] = col_hi[-1] = 0.0
    if np.any(col_lo > col_hi):
        return None
    du = u_max * tau
    row_lo = np.full(2 * m, -du)
    row_hi = np.full(2 * m, du)
    row_lo[:m] = row_hi[:m] = 0.0
    row_lo[0] = row_hi[0] = p0 + 0.5 * tau * v0
    row_lo[m], row_hi[m] = v0 - du, v0 + du
    coefs: tuple[float, ...] = ()
    if stop is not None:
        cuts = stop_cuts(stop[2], u_max, v_max)
        eps = cuts[-1][1] + _SLACK
        coefs = tuple(c for c, _ in cuts[:-1])
        s_lo, s_hi = np.asarray(stop[0], float)[1:], np.asarray(stop[1], float)[1:]
        row_lo = np.concatenate([row_lo, *[s_lo - off + eps for _, off in cuts[:-1]]])
        row_hi = np.concatenate([row_hi, *[s_hi + off - eps for _, off in cuts[:-1]]])
    x = (solver or AxisLpSolver()).solve(n, tau, coefs, row_lo, row_hi, col_lo, col_hi)
    if x is None:
        return None
    v = np.concatenate([[v0], x[m:]])
    return np.clip(np.diff(v) / tau, -u_max, u_max)


@cache
def _quiet_highs_type() -> type[highspy.Highs]:
    """highspy.Highs, silenced before its constructor enables the callbacks (which otherwise
    prints HiGHS's banner on stdout, into `ras-mav plan --json`). Made once: a type."""
    import highspy

    class QuietHighs(highspy.Highs):
        def enableCallbacks(self) -> None:  # noqa: N802 - highspy's name
            self.setOptionValue("output_flag", False)
            super().enableCallbacks()

    return QuietHighs


class AxisLpSolver:
    """One HiGHS instance (its options set once) and the LPs of the horizons it has solved.

    Made by the caller and passed in (`solve_axis(..., solver=)`), so that nothing is held at
    module level: route-lp makes one per plan. Each LP is kept per (n, tau, cuts) with its
    matrix, and only its bounds change between solves; `passModel` replaces the model.
    HiGHS is reached through its own Python package, `highspy` (`highspy.Highs`).
    """

    def __init__(self) -> None:
        import highspy  # lazy: importing the planners stays cheap

        self._hs = highspy
        self._h = _quiet_highs_type()()
        self._h.disableCallbacks()  # none are used: no Python call per simplex iteration
        for name, value in (("presolve", "off"), ("threads", 1)):
            self._h.setOptionValue(name, value)
        self._lps: dict[tuple[int, float, tuple[float, ...]], highspy.HighsLp] = {}
        self._loaded: tuple[int, float, tuple[float, ...]] | None = None  # the model in HiGHS

    @staticmethod
    @cache
    def _cols(k: int) -> np.ndarray:
        return np.arange(k, dtype=np.int32)

    def _lp(self, n: int, tau: float, coefs: tuple[float, ...]) -> highspy.HighsLp:
        key = (n, tau, coefs)
        lp = self._lps.get(key)
        if lp is None:
            hs = self._hs
            start, index, value = _matrix(n, tau, coefs)
            n_col, n_row = 2 * (n + 1), (2 + len(coefs)) * (n + 1)
            lp = hs.HighsLp()
            lp.num_col_, lp.num_row_ = n_col, n_row
            lp.col_cost_ = np.zeros(n_col)
            mat = lp.a_matrix_
            mat.format_ = hs.MatrixFormat.kColwise
            mat.start_, mat.index_, mat.value_ = start, index, value
            mat.num_col_, mat.num_row_ = n_col, n_row
            lp.a_matrix_ = mat
            self._lps[key] = lp
        return lp

    def solve(self, n: int, tau: float, coefs: tuple[float, ...], row_lo: np.ndarray,
              row_hi: np.ndarray, col_lo: np.ndarray, col_hi: np.ndarray) -> np.ndarray | None:
        """A feasible point of the horizon-n LP with these bounds, or None (infeasible)."""
        key = (n, tau, coefs)
        if key == self._loaded:  # same matrix: new bounds, and the simplex starts from the
            h = self._h           # last basis (a warm start)
            h.changeColsBounds(len(col_lo), self._cols(len(col_lo)), col_lo, col_hi)
            h.changeRowsBounds(  # type: ignore[attr-defined]  # highspy has it; its stub not
                len(row_lo), self._cols(len(row_lo)), row_lo, row_hi)
        else:
            lp = self._lp(n, tau, coefs)
            lp.row_lower_, lp.row_upper_ = row_lo, row_hi
            lp.col_lower_, lp.col_upper_ = col_lo, col_hi
            self._h.passModel(lp)
            self._loaded = key
        self._h.run()
        if self._h.getModelStatus() != self._hs.HighsModelStatus.kOptimal:
            return None
        return np.asarray(self._h.getSolution().col_value, float)
