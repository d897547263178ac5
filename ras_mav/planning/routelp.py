"""The default planner: route-guided linear programs first, the multi-rate MILP when they fail.

1. The start is classified (`feasibility.classify`): infeasible starts are reported with
   their reason, in bounded time, before any search.
2. A cheap geometric route (`route`: an L-infinity shortest path in the visibility graph of
   the inflated box corners, cached per geometry) is timed over a horizon of N steps and
   gives every step one side of every box. With the binaries of the big-M model fixed that
   way (Richards & How, ACC 2002), the model is two small LPs, one per axis (`axis_lp`).
3. N starts at the route's trapezoidal time estimate (never below the obstacle-free bound,
   exact per axis); a feasible N is then lowered and an infeasible one raised, one LP pair a
   step, so that most plans need a handful of LPs. This is the LP-first idea of solving the
   mixed-integer model with an integer assignment guessed by a cheaper method and falling
   back to the full model only when the guess fails (as in the "fix-and-relax" heuristics
   of Pochet & Wolsey, "Production Planning by Mixed Integer Programming", 2006, §4.2).
4. The plan is re-simulated and checked with the exact parabola test
   (`Problem.step_valid`); when the LPs fail (a start whose velocity fights the route, a
   route through a gap the timing cannot thread), the start's escape stop is tried with
   the LPs, and then `multirate`'s MILP search, which solves every feasible start. The LPs
   go down the whole margin ladder before any MILP: a MILP at a large margin on a big field
   takes minutes where the next rung's LPs take milliseconds.

The clearance margin comes from the mission (`problem.margin`, its `[avoid] margin`) unless
`margin` is set here; where it cannot be kept, the largest of a ladder of smaller margins
that works is used and reported (`margin_used`). `contingency` adds per-axis bounds on
every sample's failsafe stop to the same LPs (`route.stop_bounds`, `axis_lp.stop_cuts`:
exact for the fixed sides, so every state after the start has a clear stop by
construction), and the MILP fallback carries the same rows (`milp.add_stop_rows`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from ras_mav.model import Problem
from ras_mav.model.profile import interval_time, min_time_to_rest
from ras_mav.plan import Plan
from ras_mav.planning import contingency, multirate
from ras_mav.planning.axis_lp import AxisLpSolver, solve_axis
from ras_mav.planning.base import (
    PlannerParams,
    PlannerSpec,
    PlanResult,
    PlanStatus,
    StopCondition,
    margin_ladder,
    margin_note,
    start_problem,
)
from ras_mav.planning.feasibility import classify
from ras_mav.planning.milp import finish_plan, plan_valid
from ras_mav.planning.route import (
    axis_bounds,
    geometry,
    route,
    route_clearance,
    stop_bounds,
    timed_points,
)

NAME = "route-lp"
_CONTINGENCY_UP = 6  # extra upward horizons with contingency (strides reach ~ +60 steps)


@dataclass(frozen=True)
class RouteLpParams(PlannerParams):
    """Defaults suit the paper's field (tau = 0.1 s, 5×5 field)."""

    margin: float | None = None  # preferred clearance (field units, >= 0); None: the
    #                               mission's [avoid] margin (problem.margin)
    max_up: int = 10  # LP horizons tried above the first estimate N0 (growing strides of
    #                   max(1, N0 // 50) steps: up to 46 strides, about 1.9 N0, above it,
    #                   then bisected back), >= 0; a route whose timing fails near its
    #                   estimate (a forest's slalom) often fits at 1.4-1.5 N0
    max_down: int = 6  # LP horizons tried below a feasible one, >= 0
    estimate_scale: float = 1.0  # first horizon = scale * route time estimate, > 0
    use_cache: bool = True  # reuse the route geometry of a geometry seen before
    fallback: bool = True  # the multirate MILP when the LPs fail (needed for "every start")
    contingency: bool = False  # every state has a clear failsafe stop (delegated to multirate)
    coast_s: float = 1.0  # the failsafe's coast before braking (s, >= 0)
    milp_time_limit_s: float = 2.0  # per MILP solve, classifier and fallback (s, > 0)

    def __post_init__(self) -> None:
        if self.margin is not None and self.margin < 0:
            raise ValueError("margin must be >= 0")
        if self.max_up < 0 or self.max_down < 0 or not self.estimate_scale > 0:
            raise ValueError("max_up >= 0, max_down >= 0, estimate_scale > 0")
        if self.coast_s < 0 or not self.milp_time_limit_s > 0:
            raise ValueError("coast_s >= 0, milp_time_limit_s > 0")


def solve(
    problem: Problem, params: RouteLpParams, rng: np.random.Generator, stop: StopCondition
) -> PlanResult:
    """Plan; `rng` is unused (the method is deterministic) but kept for the contract."""
    t0 = time.perf_counter()
    reason = start_problem(problem)
    if reason:
        return PlanResult(PlanStatus.INVALID_START, None, message=reason)
    preferred = problem.margin if params.margin is None else params.margin
    feas = classify(problem, params.milp_time_limit_s)
    stats: dict = {"feasibility": feas.test, "feasibility_reason": feas.reason}
    if feas.status == "infeasible":
        stats["planning_time_s"] = time.perf_counter() - t0
        return PlanResult(PlanStatus.INFEASIBLE, None, None, stats, feas.reason)
    mr = multirate.MultirateParams(milp_time_limit_s=params.milp_time_limit_s,
                                   contingency=params.contingency, coast_s=params.coast_s)
    coast = params.coast_s if params.contingency else None
    plan, used, how, lps = None, 0.0, "", 0
    solver = AxisLpSolver()  # one HiGHS instance for every LP of this plan
    skipped: dict[float, str] = {}
    extra = route_clearance(problem.dynamics)
    ladder = list(margin_ladder(problem, preferred, skipped, extra))
    for m, pm in ladder:  # the LPs down the whole ladder first: milliseconds a rung
        if stop.expired(0):
            break
        plan, how, n_lp = lp_plan(pm, params, feas.escape, coast, solver)
        lps += n_lp
        if plan is not None:
            used = m
            break
    for m, pm in ladder if plan is None and params.fallback else ():
        if stop.expired(0):  # then the MILP (seconds a rung on big fields), largest first
            break
        plan = multirate.plan_at_margin(pm, mr, 1.0, feas.escape, stop, params.contingency)
        if plan is not None:
            used, how = m, "milp"
            break
    fracs: tuple[float, float, bool] | None = None
    if params.contingency and plan is not None:
        fracs = contingency.rest_fraction(problem, plan, params.coast_s)
    if params.contingency and (plan is None or fracs is None or fracs[1] < 1.0):
        # the stop bounds found nothing complete (a moving start, through its escape):
        # multirate's cruise-speed ladder, and the plan with more clear stops is kept
        res = _delegate(problem, params, preferred, rng, stop)
        frac_mr = res.stats.get("contingency_fraction_after_start")
        if res.plan is not None and (plan is None or fracs is None
                                     or (frac_mr or 0.0) > fracs[1]):
            res.stats["planning_time_s"] = time.perf_counter() - t0
            res.stats["lp_solves"] = lps
            return res
    stats.update(planning_time_s=time.perf_counter() - t0, lp_solves=lps)
    if plan is None:
        return PlanResult(PlanStatus.TIMEOUT, None, None, stats,
                          "no plan found within the step and time limits")
    stats.update(margin_used=used, margin_preferred=preferred, method=how,
                 margins_skipped={f"{m:g}": why for m, why in skipped.items()},
                 n_steps=plan.n_steps, contingency_fraction=fracs[0] if fracs else None,
                 contingency_fraction_after_start=fracs[1] if fracs else None)
    plan.planner, plan.params = NAME, asdict(params)
    plan.stats = {**plan.stats, **stats}
    note = margin_note(used, preferred, skipped)
    if fracs is not None:
        note += ", " + contingency.note(fracs)
    return PlanResult(PlanStatus.EXACT_SOLUTION, plan, None, plan.stats,
                      f"reached and holding ({how}); {note}")


def _delegate(problem, params, preferred, rng, stop) -> PlanResult:
    """multirate with contingency (its stop rows, then its cruise-speed ladder)."""
    mr = multirate.MultirateParams(margin=preferred, contingency=True, coast_s=params.coast_s,
                                   milp_time_limit_s=params.milp_time_limit_s)
    res = multirate.solve(problem, mr, rng, stop)
    if res.plan is not None:
        res.plan.planner = NAME
        res.plan.params = asdict(params)
        res.plan.stats["method"] = "milp (contingency)"
    return res


def lp_plan(
    problem: Problem, params: RouteLpParams, escape: np.ndarray | None = None,
    coast_s: float | None = None, solver: AxisLpSolver | None = None,
) -> tuple[Plan | None, str, int]:
    """(plan, "lp" or "lp+escape", LP solves): the LP path alone, no MILP.

    coast_s: also give every sample after the first a clear failsafe stop (that coast, then
    full braking); the escape stop of a moving start, if used, is not constrained.
    solver: the LP solver to use (a new one if None)."""
    solver = solver or AxisLpSolver()
    inputs, n_lp = lp_inputs(problem, problem.x0, params, coast_s, solver)
    plan = _checked(problem, inputs)
    if plan is not None:
        return plan, "lp", n_lp
    if escape is not None and len(escape):  # the LPs failed, or their plan left the target
        rest = problem.dynamics.rollout(problem.x0, escape)[-1]
        rest[[1, 3]] = 0.0
        tail, more = lp_inputs(problem, rest, params, coast_s, solver)
        n_lp += more
        plan = _checked(problem, None if tail is None else np.vstack([escape, tail]))
        if plan is not None:
            return plan, "lp+escape", n_lp
    return None, "", n_lp


def _checked(problem: Problem, inputs: np.ndarray | None) -> Plan | None:
    """The finished plan of these inputs if it passes the exact check, else None."""
    if inputs is None:
        return None
    plan = finish_plan(problem, inputs, NAME, {}, {})
    return plan if plan_valid(problem, plan) else None


def lp_inputs(
    problem: Problem, x0: np.ndarray, params: RouteLpParams, coast_s: float | None = None,
    solver: AxisLpSolver | None = None,
) -> tuple[np.ndarray | None, int]:
    """(inputs (N+1, 2) reaching the target at N and braking to rest, or None; LP count).

    coast_s: the failsafe coast when every sample after x0 must keep a clear stop
    (`route.stop_bounds`, `axis_lp.stop_cuts`); the search then climbs further, since
    the route's full-speed timing underestimates the slower plan.
    """
    dyn, tb = problem.dynamics, problem.target.box
    lp = solver or AxisLpSolver()
    geo = geometry(problem, params.use_cache)
    path = route(geo, x0[[0, 2]])
    if path is None:
        return None, 0
    seg = path[1] - path[0] if len(path) > 1 else np.zeros(2)
    scale = float(np.max(np.abs(seg)))
    s0 = float(np.dot(x0[[1, 3]], seg / scale) / max(np.dot(seg / scale, seg / scale), 1e-12)) \
        if scale > 0 else 0.0
    length = float(np.sum(np.max(np.abs(np.diff(path, axis=0)), axis=1)))
    s0 = min(max(s0, 0.0), dyn.v_max)  # the route is timed from rest or moving along it
    t_route = min_time_to_rest(length, s0, dyn.u_max, dyn.v_max)
    t_axes = (interval_time(float(x0[0]), float(x0[1]), tb.x_lo, tb.x_hi, dyn.u_max, dyn.v_max),
              interval_time(float(x0[2]), float(x0[3]), tb.y_lo, tb.y_hi, dyn.u_max, dyn.v_max))
    t_free = max(t_axes)
    order = (0, 1) if t_axes[0] >= t_axes[1] else (1, 0)  # the critical axis fails first
    n_free = max(1, int(math.floor(t_free / dyn.tau_s)) - 1)
    n0 = max(n_free, int(round(params.estimate_scale * t_route / dyn.tau_s)))
    count = 0

    def attempt(n: int) -> np.ndarray | None:
        nonlocal count
        pts = timed_points(path, n, t_route, s0, dyn.u_max, dyn.v_max)
        bounds = axis_bounds(geo, pts, x0[[0, 2]], n)
        if bounds is None:
            return None
        lo, hi = bounds
        lo[n:, 0] = np.maximum(lo[n:, 0], tb.x_lo)
        hi[n:, 0] = np.minimum(hi[n:, 0], tb.x_hi)
        lo[n:, 1] = np.maximum(lo[n:, 1], tb.y_lo)
        hi[n:, 1] = np.minimum(hi[n:, 1], tb.y_hi)
        stops = None if coast_s is None else stop_bounds(geo, pts, x0[[0, 2]], n)
        out = np.empty((n + 1, 2))
        for axis in order:
            ip, iv = 2 * axis, 2 * axis + 1
            count += 1
            stop = (None if stops is None or coast_s is None
                    else (stops[0][:, axis], stops[1][:, axis], coast_s))
            u = solve_axis(float(x0[ip]), float(x0[iv]), lo[:, axis], hi[:, axis], n,
                           dyn.tau_s, dyn.u_max, dyn.v_max, problem.target.v_tol, stop, lp)
            if u is None:
                return None
            out[:, axis] = u
        return out

    best, n, bad = None, n0, n0 - 1
    max_up = params.max_up if coast_s is None else params.max_up + _CONTINGENCY_UP
    base = max(1, n0 // 50)  # long routes miss their estimate by a fraction, not a count
    for i in range(max_up + 1):  # upward, in growing strides: 1, 1, 2, 3, 4, ... (x base)
        best = attempt(n)
        if best is not None:
            break
        bad, n = n, n + base * max(1, i)
    if best is None:
        return None, count
    while n - bad > 1:  # bisect back between the last refuted horizon and the feasible one
        mid = (bad + n) // 2
        lower = attempt(mid)
        if lower is None:
            bad = mid
        else:
            best, n = lower, mid
    for _ in range(params.max_down if n == n0 else 0):  # below n0 only if n0 worked
        if n - 1 < n_free:
            break
        lower = attempt(n - 1)
        if lower is None:
            break
        best, n = lower, n - 1
    return best, count


SPEC = PlannerSpec(
    NAME, solve, RouteLpParams,
    "route-guided per-axis LPs (cached geometry), multirate MILP fallback; reasons, margins",
)
