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
dual revised simplex method", Math. Prog. Comp. 2018), bundled in SciPy, solves it in well
under a millisecond. The matrix depends only on N and tau and is built once; SciPy's
compiled HiGHS module takes the model directly (no `linprog` input checking), with
`scipy.optimize.milp` as the fallback where that module is absent. SciPy is imported only
when an LP is solved.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_SLACK = 1e-6  # as milp.py: kept inside every bound so that re-simulation never crosses one


@lru_cache(maxsize=512)
def _matrix(n: int, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSC arrays (start, index, value) of the 2(n+1) rows over 2(n+1) columns."""
    m = n + 1
    rows, cols, vals = [], [], []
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
    r, c, v = np.array(rows)[order], np.array(cols)[order], np.array(vals, float)[order]
    start = np.searchsorted(c, np.arange(2 * m + 1)).astype(np.int32)
    return start, r.astype(np.int32), v


def solve_axis(
    p0: float, v0: float, lo: np.ndarray, hi: np.ndarray, n: int, tau: float, u_max: float,
    v_max: float, v_tol: float,
) -> np.ndarray | None:
    """Inputs (n+1,) for one axis, or None when infeasible.

    lo, hi (n+2,): bounds on samples 0..n+1 (row 0, the start, is ignored); samples n and
    n+1 must already carry the target's bounds.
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
    x = _highs(_matrix(n, tau), 2 * m, row_lo, row_hi, col_lo, col_hi)
    if x is None:
        return None
    v = np.concatenate([[v0], x[m:]])
    return np.clip(np.diff(v) / tau, -u_max, u_max)


def _highs(csc, n_col: int, row_lo, row_hi, col_lo, col_hi) -> np.ndarray | None:
    try:
        from scipy.optimize._highspy import _core  # SciPy's compiled HiGHS
    except ImportError:
        return _milp(csc, n_col, row_lo, row_hi, col_lo, col_hi)
    lp = _lp_skeleton(_core, csc, n_col, len(row_lo))
    lp.row_lower_, lp.row_upper_ = row_lo, row_hi
    lp.col_lower_, lp.col_upper_ = col_lo, col_hi
    h = _solver(_core)
    h.passModel(lp)
    h.run()
    if h.getModelStatus() != _core.HighsModelStatus.kOptimal:
        return None
    return np.asarray(h.getSolution().col_value, float)


_SOLVERS: dict[int, object] = {}
_SKELETONS: dict[tuple[int, int], object] = {}


def _solver(core):
    """One HiGHS instance per module (its options set once); passModel replaces the model."""
    if 0 not in _SOLVERS:
        h = core._Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")
        h.setOptionValue("threads", 1)
        _SOLVERS[0] = h
    return _SOLVERS[0]


def _lp_skeleton(core, csc, n_col: int, n_row: int):
    """The LP of one horizon without its bounds, built once per matrix."""
    key = (id(csc), n_row)
    lp = _SKELETONS.get(key)
    if lp is None:
        lp = core.HighsLp()
        lp.num_col_, lp.num_row_ = n_col, n_row
        lp.col_cost_ = np.zeros(n_col)
        mat = lp.a_matrix_
        mat.format_ = core.MatrixFormat.kColwise
        mat.start_, mat.index_, mat.value_ = csc
        mat.num_col_, mat.num_row_ = n_col, n_row
        lp.a_matrix_ = mat
        if len(_SKELETONS) > 512:
            _SKELETONS.clear()
        _SKELETONS[key] = lp
    return lp


def _milp(csc, n_col: int, row_lo, row_hi, col_lo, col_hi) -> np.ndarray | None:
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import csc_matrix

    start, index, value = csc
    a = csc_matrix((value, index, start), shape=(len(row_lo), n_col))
    res = milp(np.zeros(n_col), constraints=LinearConstraint(a, row_lo, row_hi),
               bounds=Bounds(col_lo, col_hi))
    return np.asarray(res.x, float) if res.status == 0 and res.x is not None else None
