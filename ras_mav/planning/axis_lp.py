"""One axis of the fixed-assignment model: a small linear program in the inputs only.

With every box-side binary of the big-M model fixed (Richards & How, ACC 2002; see
`milp.py`), each avoid constraint bounds one coordinate of one sample, so the model splits
into two independent problems, one per axis: find u_0..u_N in [-u_max, u_max] with

    lo_k <= p_k <= hi_k,   |v_k| <= v_max   (k = 1..N+1),
    |v_N| <= v_tol,  v_{N+1} = 0,

where p_k = p_0 + k tau v_0 + tau² sum_{j<k} (k - j - 1/2) u_j and v_k = v_0 + tau sum_{j<k} u_j
are the exact zero-order-hold states (the dynamics eliminated: a dense (2N+2) × (N+1)
matrix that depends only on N and tau, built once and cached). The LP is solved with the
HiGHS dual simplex bundled in SciPy (Huangfu & Hall, "Parallelizing the dual revised simplex
method", Math. Prog. Comp. 2018), called through SciPy's compiled HiGHS module so that the
model is passed without `linprog`'s input checking, or through `scipy.optimize.milp` when
that module is not there. SciPy is imported only when an LP is solved.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_SLACK = 1e-6  # as milp.py: kept inside every bound so that re-simulation never crosses one


@lru_cache(maxsize=512)
def _matrix(n: int, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (2n+2, n+1), the offsets' k tau factors (n+1,), CSC arrays) for horizon n."""
    k = np.arange(1, n + 2)[:, None]
    j = np.arange(n + 1)[None, :]
    p = np.where(j < k, tau * tau * (k - j - 0.5), 0.0)
    v = np.where(j < k, tau, 0.0)
    a = np.vstack([p, v])
    a.setflags(write=False)
    return a, (np.arange(1, n + 2) * tau), _csc(a)


def _csc(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nz = a != 0
    index = np.nonzero(nz.T)  # column-major order: (col, row)
    start = np.concatenate([[0], np.cumsum(nz.sum(axis=0))]).astype(np.int32)
    return start, index[1].astype(np.int32), a.T[nz.T].astype(float)


def solve_axis(
    p0: float, v0: float, lo: np.ndarray, hi: np.ndarray, n: int, tau: float, u_max: float,
    v_max: float, v_tol: float,
) -> np.ndarray | None:
    """Inputs (n+1,) for one axis, or None when infeasible.

    lo, hi (n+2,): bounds on samples 0..n+1 (row 0, the start, is ignored); samples n and
    n+1 must already carry the target's bounds.
    """
    a, ktau, csc = _matrix(n, tau)
    m = n + 1
    row_lo = np.empty(2 * m)
    row_hi = np.empty(2 * m)
    row_lo[:m] = lo[1:] - p0 - ktau * v0 + _SLACK
    row_hi[:m] = hi[1:] - p0 - ktau * v0 - _SLACK
    row_lo[m:] = -v_max - v0
    row_hi[m:] = v_max - v0
    row_lo[m + n - 1] = -v_tol + _SLACK - v0
    row_hi[m + n - 1] = v_tol - _SLACK - v0
    row_lo[-1] = row_hi[-1] = -v0
    if np.any(row_lo > row_hi):
        return None
    u = _highs(csc, m, row_lo, row_hi, u_max)
    return None if u is None else np.clip(u, -u_max, u_max)


def _highs(csc, n_col: int, row_lo: np.ndarray, row_hi: np.ndarray, u_max: float):
    try:
        from scipy.optimize._highspy import _core  # SciPy's compiled HiGHS
    except ImportError:
        return _milp(csc, n_col, row_lo, row_hi, u_max)
    lp = _lp_skeleton(_core, csc, n_col, len(row_lo), u_max)
    lp.row_lower_, lp.row_upper_ = row_lo, row_hi
    h = _solver(_core)
    h.passModel(lp)
    h.run()
    if h.getModelStatus() != _core.HighsModelStatus.kOptimal:
        return None
    return np.asarray(h.getSolution().col_value, float)


_SOLVERS: dict[int, object] = {}
_SKELETONS: dict[tuple[int, int, float], object] = {}


def _solver(core):
    """One HiGHS instance per module (its options set once); passModel replaces the model."""
    if 0 not in _SOLVERS:
        h = core._Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")
        h.setOptionValue("threads", 1)
        _SOLVERS[0] = h
    return _SOLVERS[0]


def _lp_skeleton(core, csc, n_col: int, n_row: int, u_max: float):
    """The LP of one horizon without its row bounds, built once per (id of matrix, u_max)."""
    key = (id(csc), n_row, u_max)
    lp = _SKELETONS.get(key)
    if lp is None:
        lp = core.HighsLp()
        lp.num_col_, lp.num_row_ = n_col, n_row
        lp.col_cost_ = np.zeros(n_col)
        lp.col_lower_ = np.full(n_col, -u_max)
        lp.col_upper_ = np.full(n_col, u_max)
        mat = lp.a_matrix_
        mat.format_ = core.MatrixFormat.kColwise
        mat.start_, mat.index_, mat.value_ = csc
        mat.num_col_, mat.num_row_ = n_col, n_row
        lp.a_matrix_ = mat
        if len(_SKELETONS) > 512:
            _SKELETONS.clear()
        _SKELETONS[key] = lp
    return lp


def _milp(csc, n_col: int, row_lo: np.ndarray, row_hi: np.ndarray, u_max: float):
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import csc_matrix

    start, index, value = csc
    a = csc_matrix((value, index, start), shape=(len(row_lo), n_col))
    res = milp(np.zeros(n_col), constraints=LinearConstraint(a, row_lo, row_hi),
               bounds=Bounds(-u_max, u_max))
    return np.asarray(res.x, float) if res.status == 0 and res.x is not None else None
