"""Mixed-integer model of reach-avoid-stay over a fixed horizon, shared by the MILP planners.

Richards & How, "Aircraft trajectory planning with collision avoidance using mixed integer
linear programming" (ACC 2002): per unsafe box and per step, a binary choice of one of the
box's four half-planes (big-M). Continuous-time safety comes from a sufficient linear
condition: both ends of a step lie on the same side of the box inflated by
u_max tau²/8, the largest gap between a step's parabola and its chord.
The condition keeps the samples u_max tau²/8 (plus the 1e-6 solver slack) from a box, not the
path: a step whose ends sit on the inflated face and whose input points away from the box
(e.g. vx -0.05 -> +0.05 under ux = +1 beside a box's right face) bulges by exactly
u_max tau²/8 toward it, so the path may come within the slack of the box. That is the
sufficient condition working as designed (never touching), not a bug; a clearance between
samples is what the mission's margin is for (the boxes are inflated by it first).

The model at horizon N: samples x_0..x_{N+1}, inputs u_0..u_N; x_N in the target set with
p_N + v_N tau/2 inside the target box (the holdable part: one full-braking step stops it
inside), and x_{N+1} at rest. Solved with SciPy's HiGHS (`scipy.optimize.milp`), imported
only when a model is solved so that importing the planners stays cheap.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ras_mav.model import Box, Problem
from ras_mav.model.profile import interval_time
from ras_mav.plan import Plan

_SIDES = 4  # left of x_lo, right of x_hi, below y_lo, above y_hi
_SOLVER_SLACK = 1e-6  # field units kept inside every bound, above HiGHS's 1e-7 tolerance
_MILP_CUTS = 3  # tangent cuts of a failsafe stop's reach per big-M row (fewer than the LPs')


@dataclass
class MilpOutcome:
    """status: "feasible", "infeasible" or "timeout"; inputs (N+1, 2) when feasible."""

    status: str
    inputs: np.ndarray | None
    solve_time_s: float
    n_binaries: int


def chord_gap(problem: Problem) -> float:
    """Largest distance between a step's parabola and its chord: u_max tau² / 8."""
    d = problem.dynamics
    return d.u_max * d.tau_s**2 / 8.0


def solve_horizon(
    problem: Problem,
    n_steps: int,
    boxes: Sequence[Box] | None = None,
    allowed: np.ndarray | None = None,
    time_limit_s: float | None = None,
    x0: np.ndarray | None = None,
    stop_anywhere: bool = False,
    step_s: np.ndarray | None = None,
    field_gap: bool = True,
    stop_coast_s: float | None = None,
) -> MilpOutcome:
    """Is there a chord-safe plan that reaches Xt (holdably) at sample `n_steps`?

    boxes: the boxes to avoid (default: the problem's margin-inflated boxes), each inflated
    again by the chord gap. allowed, bool (n_boxes, 4) or (n_steps, n_boxes, 4), masks the
    half-planes a step may use (a route restriction); None allows all. stop_anywhere:
    instead of the target, require rest at sample n_steps + 1 anywhere in the field (the
    "can it stop" question).
    step_s (n_steps,): the duration of each step (a multi-rate model; default all tau); the
    last, braking step always lasts tau. field_gap: keep samples after the first that far
    (the chord gap) inside the field, so that no parabola bulges out of it.
    stop_coast_s: also keep every sample's failsafe stop (that coast, then full braking)
    clear, with the same binaries (`add_stop_rows`); the start's own stop is not constrained.
    """
    from scipy.optimize import Bounds, LinearConstraint, milp  # lazy: keeps imports cheap
    from scipy.sparse import coo_matrix

    t0 = time.perf_counter()
    dyn, f = problem.dynamics, problem.field
    n = n_steps
    durations = np.full(n + 1, dyn.tau_s)
    if step_s is not None:
        durations[:n] = step_s
    boxes = list(problem.planning_boxes if boxes is None else boxes)
    ns = n + 2  # samples
    nu = n + 1  # inputs
    # variable layout: states (ns, 4), inputs (nu, 2), binaries (n, nb, 4)
    n_state, n_in = 4 * ns, 2 * nu
    nb = len(boxes)
    if allowed is None:
        mask = np.ones((n, nb, _SIDES), bool)
    else:
        mask = np.broadcast_to(np.asarray(allowed, bool), (n, nb, _SIDES)).copy()
    bin_index = -np.ones((n, nb, _SIDES), dtype=np.int64)
    n_bin = int(mask.sum())
    bin_index[mask] = n_state + n_in + np.arange(n_bin)
    n_var = n_state + n_in + n_bin

    def sv(k: int, i: int) -> int:
        return 4 * k + i

    def uv(k: int, i: int) -> int:
        return n_state + 2 * k + i

    lo = np.full(n_var, -np.inf)
    hi = np.full(n_var, np.inf)
    e = _SOLVER_SLACK  # so that re-simulated round-off never crosses a bound
    step_gap = dyn.u_max * durations**2 / 8.0 if field_gap else np.zeros(n + 1)
    for k in range(ns):  # a sample's gap: the larger of its two steps' chord gaps
        fg = e + float(max(step_gap[max(k - 1, 0)], step_gap[min(k, n)]))
        lo[sv(k, 0)], hi[sv(k, 0)] = f.x_lo + fg, f.x_hi - fg
        lo[sv(k, 2)], hi[sv(k, 2)] = f.y_lo + fg, f.y_hi - fg
        for i in (1, 3):
            lo[sv(k, i)], hi[sv(k, i)] = -dyn.v_max, dyn.v_max
    start = problem.x0 if x0 is None else x0
    for i in range(4):
        lo[sv(0, i)] = hi[sv(0, i)] = float(start[i])
    lo[n_state:n_state + n_in] = -dyn.u_max
    hi[n_state:n_state + n_in] = dyn.u_max
    lo[n_state + n_in:] = 0.0
    hi[n_state + n_in:] = 1.0
    for i in (1, 3):
        lo[sv(n + 1, i)] = hi[sv(n + 1, i)] = 0.0
    if not stop_anywhere:
        tb, vt = problem.target.box, problem.target.v_tol
        for k in (n, n + 1):
            lo[sv(k, 0)] = max(lo[sv(k, 0)], tb.x_lo + e)
            hi[sv(k, 0)] = min(hi[sv(k, 0)], tb.x_hi - e)
            lo[sv(k, 2)] = max(lo[sv(k, 2)], tb.y_lo + e)
            hi[sv(k, 2)] = min(hi[sv(k, 2)], tb.y_hi - e)
        for i in (1, 3):
            lo[sv(n, i)], hi[sv(n, i)] = max(lo[sv(n, i)], -vt + e), min(hi[sv(n, i)], vt - e)
        if np.any(lo > hi):
            return MilpOutcome("infeasible", None, time.perf_counter() - t0, n_bin)

    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    c_lo: list[float] = []
    c_hi: list[float] = []

    def add(entries: list[tuple[int, float]], lo_: float, hi_: float) -> None:
        r = len(c_lo)
        for col, val in entries:
            rows.append(r)
            cols.append(col)
            vals.append(val)
        c_lo.append(lo_)
        c_hi.append(hi_)

    for k in range(nu):  # dynamics, per axis: p' = p + v tau + u h, v' = v + u tau
        tau, h = float(durations[k]), 0.5 * float(durations[k]) ** 2
        for axis, (ip, iv) in enumerate(((0, 1), (2, 3))):
            add([(sv(k + 1, ip), 1.0), (sv(k, ip), -1.0), (sv(k, iv), -tau), (uv(k, axis), -h)],
                0.0, 0.0)
            add([(sv(k + 1, iv), 1.0), (sv(k, iv), -1.0), (uv(k, axis), -tau)], 0.0, 0.0)
    big_m = 2.0 * max(f.x_hi - f.x_lo, f.y_hi - f.y_lo) + 2.0
    gaps = dyn.u_max * durations**2 / 8.0
    for j, box in enumerate(boxes):
        for k in range(n):
            b = box.inflated(float(gaps[k]))
            # side s: sign * p[axis] <= sign * level  (left: px <= x_lo; right: -px <= -x_hi)
            sides = ((0, 1.0, b.x_lo), (0, -1.0, -b.x_hi), (2, 1.0, b.y_lo), (2, -1.0, -b.y_hi))
            used = [int(bin_index[k, j, s]) for s in range(_SIDES) if mask[k, j, s]]
            if not used:
                return MilpOutcome("infeasible", None, time.perf_counter() - t0, n_bin)
            add([(c, 1.0) for c in used], 1.0, np.inf)
            for s, (ip, sign, level) in enumerate(sides):
                bi = int(bin_index[k, j, s])
                if bi < 0:
                    continue
                for kk in (k, k + 1):  # sign*p + M b <= level + M
                    add([(sv(kk, ip), sign), (bi, big_m)], -np.inf, level - e + big_m)
    if stop_coast_s is not None:
        add_stop_rows(add, problem, boxes, durations, mask, bin_index, step_gap, big_m,
                      stop_coast_s, sv)
    a = coo_matrix((vals, (rows, cols)), shape=(len(c_lo), n_var)).tocsr()
    integrality = np.zeros(n_var)
    integrality[n_state + n_in:] = 1
    options: dict[str, bool | float] = {"disp": False, "presolve": True}
    if time_limit_s is not None:
        options["time_limit"] = max(time_limit_s, 1e-3)
    res = milp(
        c=np.zeros(n_var), constraints=LinearConstraint(a, c_lo, c_hi),
        integrality=integrality, bounds=Bounds(lo, hi), options=options,
    )
    elapsed = time.perf_counter() - t0
    if res.status == 0 and res.x is not None:
        u = res.x[n_state:n_state + n_in].reshape(nu, 2)
        return MilpOutcome("feasible", np.clip(u, -dyn.u_max, dyn.u_max), elapsed, n_bin)
    if res.status == 2:
        return MilpOutcome("infeasible", None, elapsed, n_bin)
    if res.status == 1 and res.x is not None:  # time limit with an incumbent
        u = res.x[n_state:n_state + n_in].reshape(nu, 2)
        return MilpOutcome("feasible", np.clip(u, -dyn.u_max, dyn.u_max), elapsed, n_bin)
    return MilpOutcome("timeout", None, elapsed, n_bin)


def add_stop_rows(add, problem: Problem, boxes, durations, mask, bin_index, step_gap, big_m,
                  coast_s: float, sv) -> None:
    """Rows keeping each sample's failsafe stop clear, with the samples' own binaries.

    The stop's far end per axis is bounded by `axis_lp.stop_cuts` (tangents of the convex
    reach v T_c + v|v|/(2a)); the stop is monotone per axis, so it is clear iff that end
    keeps the half-plane step k chose for both of its samples. Between samples of a long
    step, each cut's p + c v is a parabola in t bulging by at most u_max T²/8, the step's
    box inflation, so the fine states inside a coarse step are covered too; the last
    (partial) braking step's overshoot, at most u_max tau²/8, is an extra allowance.
    Sample 0 (the start, fixed) is left free: a moving start may have no clear stop.
    """
    from ras_mav.planning.axis_lp import stop_cuts  # the same cuts as the LPs

    dyn, f = problem.dynamics, problem.field
    cuts = stop_cuts(coast_s, dyn.u_max, dyn.v_max, _MILP_CUTS)
    eps = cuts[-1][1] + dyn.u_max * dyn.tau_s**2 / 8.0 + _SOLVER_SLACK
    ns, n = len(durations) + 1, len(durations) - 1
    for k in range(1, ns):  # the field, with each sample's field gap (as its position's)
        fg = float(max(step_gap[max(k - 1, 0)], step_gap[min(k, n)]))
        for ip, (f_lo, f_hi) in ((0, (f.x_lo, f.x_hi)), (2, (f.y_lo, f.y_hi))):
            for c, off in cuts[:-1]:
                add([(sv(k, ip), 1.0), (sv(k, ip + 1), c)], f_lo + fg - off + eps,
                    f_hi - fg + off - eps)
    gaps = dyn.u_max * durations**2 / 8.0
    for j, box in enumerate(boxes):
        for k in range(n):
            b = box.inflated(float(gaps[k]))
            sides = ((0, 1.0, b.x_lo), (0, -1.0, -b.x_hi), (2, 1.0, b.y_lo), (2, -1.0, -b.y_hi))
            for s, (ip, sign, level) in enumerate(sides):
                bi = int(bin_index[k, j, s])
                if bi < 0 or not mask[k, j, s]:
                    continue
                for kk in (k, k + 1):
                    if kk == 0:
                        continue
                    for c, off in cuts[:-1]:  # sign (p + c v) <= level + off - eps
                        add([(sv(kk, ip), sign), (sv(kk, ip + 1), sign * c), (bi, big_m)],
                            -np.inf, level + off - eps + big_m)


def axis_lower_bound(problem: Problem, x0: np.ndarray | None = None) -> int:
    """The obstacle-free minimum N (exact per axis: the boxes removed, everything else kept).

    Searched with the same model without boxes (an LP, the axes independent), upward from
    the continuous-time bound.
    """
    start = problem.x0 if x0 is None else x0
    dyn, tb = problem.dynamics, problem.target.box
    t_x = interval_time(float(start[0]), float(start[1]), tb.x_lo, tb.x_hi, dyn.u_max, dyn.v_max)
    t_y = interval_time(float(start[2]), float(start[3]), tb.y_lo, tb.y_hi, dyn.u_max, dyn.v_max)
    n = max(0, int(np.floor(max(t_x, t_y) / dyn.tau_s)) - 1)
    while solve_horizon(problem, n, boxes=[], x0=start).status != "feasible":
        n += 1
    return n


def expand_inputs(inputs: np.ndarray, step_s: np.ndarray, tau_s: float) -> np.ndarray:
    """Multi-rate inputs (M, 2) held for step_s (M,) as inputs held for tau each (exact ZOH)."""
    reps = np.rint(np.asarray(step_s, float) / tau_s).astype(int)
    return np.repeat(np.asarray(inputs, float).reshape(-1, 2), reps, axis=0)


def finish_plan(
    problem: Problem, inputs: np.ndarray, planner: str, params: dict, stats: dict,
    seed: int | None = None,
) -> Plan:
    """Re-simulate fine inputs (N, 2), make the final braking exact, find reach_index.

    Trailing rest steps are dropped; the last input is recomputed as -v/tau from the
    re-simulated state so that the plan ends at rest to round-off.
    """
    dyn = problem.dynamics
    inputs = np.asarray(inputs, float).reshape(-1, 2).copy()
    states = dyn.rollout(problem.x0, inputs)
    if len(inputs):
        v = states[-2, [1, 3]]
        inputs[-1] = np.clip(-v / dyn.tau_s, -dyn.u_max, dyn.u_max)
    while len(inputs) > 1 and np.all(inputs[-1] == 0) and problem.in_target(states[-2]):
        inputs = inputs[:-1]
        states = states[:-1]
    states = dyn.rollout(problem.x0, inputs)
    in_xt = [k for k in range(len(states)) if problem.in_target(states[k])]
    reach = in_xt[0] if in_xt else len(states) - 1
    return Plan(
        tau_s=dyn.tau_s, x0=np.asarray(problem.x0, float).copy(), inputs=inputs,
        states=states, reach_index=int(reach), planner=planner, params=params, seed=seed,
        stats=stats,
    )


def plan_valid(problem: Problem, plan: Plan) -> bool:
    """The planners' own exact check (the verifier is the independent one), vectorised.

    Each step's exact per-axis position range (ends and the vertex of its parabola) is
    compared with the field and the margin-inflated boxes; only the steps whose range meets
    a box go through the exact parabola test `Box.step_touches`.
    """
    dyn, x, u = problem.dynamics, plan.states, plan.inputs
    if len(u) == 0 or not all(problem.in_domain(s) for s in (x[0], x[-1])):
        return False
    tol = 1e-9
    if np.any(np.abs(x[:, [1, 3]]) > dyn.v_max + tol) or np.any(np.abs(u) > dyn.u_max + tol):
        return False
    lo, hi = _step_ranges(x, u, dyn.tau_s)
    f = problem.field
    if (np.any(lo[:, 0] < f.x_lo - tol) or np.any(hi[:, 0] > f.x_hi + tol)
            or np.any(lo[:, 1] < f.y_lo - tol) or np.any(hi[:, 1] > f.y_hi + tol)):
        return False
    for b in problem.planning_boxes:
        near = ((hi[:, 0] >= b.x_lo - 1e-12) & (lo[:, 0] <= b.x_hi + 1e-12)
                & (hi[:, 1] >= b.y_lo - 1e-12) & (lo[:, 1] <= b.y_hi + 1e-12))
        for k in np.nonzero(near)[0]:
            px, vx, py, vy = (float(c) for c in x[k])
            if b.step_touches(px, vx, py, vy, float(u[k, 0]), float(u[k, 1]), dyn.tau_s):
                return False
    tail = x[plan.reach_index:]
    tb = problem.target.box  # the stay holds between samples too, as the verifier reads it
    slo, shi = lo[plan.reach_index:], hi[plan.reach_index:]
    if (np.any(slo[:, 0] < tb.x_lo - tol) or np.any(shi[:, 0] > tb.x_hi + tol)
            or np.any(slo[:, 1] < tb.y_lo - tol) or np.any(shi[:, 1] > tb.y_hi + tol)):
        return False
    return bool(all(problem.in_target(s) for s in tail)
                and np.max(np.abs(x[-1, [1, 3]])) <= 1e-6)


def _step_ranges(x: np.ndarray, u: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Per step (N,) and axis: the smallest and largest position over t in [0, tau]."""
    p0, v0 = x[:-1][:, [0, 2]], x[:-1][:, [1, 3]]
    p1 = x[1:][:, [0, 2]]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(u != 0, -v0 / np.where(u != 0, u, 1.0), -1.0)
    inner = (t_star > 0) & (t_star < tau)
    peak = p0 + v0 * t_star + 0.5 * u * t_star**2
    lo = np.where(inner, np.minimum(np.minimum(p0, p1), peak), np.minimum(p0, p1))
    hi = np.where(inner, np.maximum(np.maximum(p0, p1), peak), np.maximum(p0, p1))
    return lo, hi
