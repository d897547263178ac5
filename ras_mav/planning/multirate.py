"""Coarse-to-fine minimum-time planner: a multi-rate MILP, then LP time compression.

1. A few fine steps (tau) and then coarse ones (coarse_factor·tau, inputs held): the same
   big-M MILP as `optimal` (Richards & How, ACC 2002) but with about 1/coarse_factor of
   the binaries, searched upward in the number of coarse steps. Held inputs are exact fine
   inputs, and the chord inflation u_max T²/8 of the longer steps keeps them
   continuous-time safe, so the first coarse solution is already a valid fine plan.
2. Compression (in the spirit of the time-scaling step of Schouwenaars et al., "Mixed
   integer programming for multi-vehicle path planning", ECC 2001): the half-plane used
   by every step of the best plan so far is mapped onto a shorter horizon, each step
   allowed the sides of its neighbours in time, so that only the switching steps keep a
   binary; the horizon is bisected between the obstacle-free bound and the best.

Around them: the start is classified first (`feasibility.classify`, infeasible with its
reason), the clearance margin is a preference (the largest of a ladder of margins that
works is used and reported), a moving start that the direct search cannot solve is saved
by its escape stop and planned from rest, and `contingency` adds rows that keep every
sample's failsafe stop clear (`milp.add_stop_rows`, exact linear bounds on the stop's
reach with the samples' own binaries); only where that finds no plan (a moving start that
no later state can stop from in time) is the cruise speed lowered, keeping the plan with
the most clear stops (`contingency.rest_fraction`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from ras_mav.model import DoubleIntegrator, Problem
from ras_mav.plan import Plan
from ras_mav.planning import contingency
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
from ras_mav.planning.milp import (
    axis_lower_bound,
    chord_gap,
    expand_inputs,
    finish_plan,
    plan_valid,
    solve_horizon,
)

NAME = "multirate"
_CONTINGENCY_SPEEDS = (1.0, 0.7, 0.5, 0.35, 0.25)  # fractions of v_max tried in turn


@dataclass(frozen=True)
class MultirateParams(PlannerParams):
    """Defaults suit the paper's field (tau = 0.1 s, 5×5 field)."""

    margin: float | None = None  # preferred clearance (field units, >= 0); None: the
    #                               mission's [avoid] margin (problem.margin). Falls back to 0
    coarse_factor: int = 5  # coarse step = coarse_factor * tau, integer >= 1
    head_steps: int = 5  # fine steps before the coarse ones, >= 0
    slack: float = 1.0  # first coarse horizon = slack * obstacle-free bound, >= 1
    window: int = 2  # compression: a step may use its neighbours' sides within +-window
    contingency: bool = False  # require a clear failsafe stop (1 s coast, brake) everywhere
    coast_s: float = 1.0  # the failsafe's coast before braking (s, >= 0)
    milp_time_limit_s: float = 2.0  # per MILP solve (s, > 0)
    compress_time_limit_s: float = 0.3  # per compression solve; a time-out ends it (s, > 0)
    max_steps: int = 400  # give up (TIMEOUT) beyond this many fine steps, >= 1

    def __post_init__(self) -> None:
        if self.margin is not None and self.margin < 0:
            raise ValueError("margin must be >= 0")
        if self.coarse_factor < 1 or self.head_steps < 0 or self.window < 0:
            raise ValueError("coarse_factor >= 1, head_steps >= 0, window >= 0")
        if self.coast_s < 0 or not self.milp_time_limit_s > 0 or self.max_steps < 1:
            raise ValueError("coast_s >= 0, milp_time_limit_s > 0, max_steps >= 1")


def solve(
    problem: Problem, params: MultirateParams, rng: np.random.Generator, stop: StopCondition
) -> PlanResult:
    """Plan; `rng` is unused (the method is deterministic) but kept for the contract."""
    t0 = time.perf_counter()
    reason = start_problem(problem)
    if reason:
        return PlanResult(PlanStatus.INVALID_START, None, message=reason)
    feas = classify(problem, params.milp_time_limit_s)
    stats: dict = {"feasibility": feas.test, "feasibility_reason": feas.reason}
    if feas.status == "infeasible":
        stats["planning_time_s"] = time.perf_counter() - t0
        return PlanResult(PlanStatus.INFEASIBLE, None, None, stats, feas.reason)
    preferred = problem.margin if params.margin is None else params.margin
    best: _Found | None = None
    if params.contingency:  # the stop rows first: clear stops by construction, full speed
        best = _over_margins(problem, params, 1.0, feas.escape, stop, preferred, True)
    if best is None or (params.contingency and _after_start(best) < 1.0):
        # no contingency, or the stop rows found nothing complete (a moving start that
        # cannot be given clear stops at once): the cruise-speed ladder, best fraction kept
        speeds = _CONTINGENCY_SPEEDS if params.contingency else (1.0,)
        for fraction_v in speeds:
            cand = _over_margins(problem, params, fraction_v, feas.escape, stop, preferred,
                                 False)
            if cand is not None and (best is None or not params.contingency
                                     or _after_start(cand) > _after_start(best)):
                best = cand
            if best is not None and (not params.contingency or _after_start(best) >= 1.0):
                break
    elapsed = time.perf_counter() - t0
    stats["planning_time_s"] = elapsed
    if best is None:
        return PlanResult(PlanStatus.TIMEOUT, None, None, stats,
                          "no plan found within the step and time limits")
    plan, m, fraction_v, fracs = best
    stats.update(margin_used=m, margin_preferred=preferred,
                 contingency_fraction=fracs[0] if fracs else None,
                 contingency_fraction_after_start=fracs[1] if fracs else None,
                 cruise_speed=fraction_v * problem.dynamics.v_max, n_steps=plan.n_steps)
    plan.stats = {**plan.stats, **stats}
    plan.params = asdict(params)
    notes = [margin_note(m, preferred)]
    if fracs is not None:
        notes.append(f"{contingency.note(fracs)} at cruise "
                     f"{fraction_v * problem.dynamics.v_max:g}")
    return PlanResult(PlanStatus.EXACT_SOLUTION, plan, None, plan.stats,
                      "reached and holding; " + ", ".join(notes))


_Found = tuple[Plan, float, float, "tuple[float, float, bool] | None"]  # plan, margin, speed,
#                                                             contingency fractions


def _after_start(found: _Found) -> float:
    """The fraction of clear failsafe stops after the start (1.0 without contingency)."""
    return found[3][1] if found[3] is not None else 1.0


def _over_margins(
    problem: Problem, params: MultirateParams, fraction_v: float, escape: np.ndarray | None,
    stop: StopCondition, preferred: float, stop_rows: bool,
) -> _Found | None:
    """(plan, margin, speed, contingency fractions) at the largest margin that works."""
    for m, pm in margin_ladder(problem, preferred):
        if stop.expired(0):
            break
        plan = plan_at_margin(pm, params, fraction_v, escape, stop, stop_rows)
        if plan is not None:
            fracs = (contingency.rest_fraction(problem, plan, params.coast_s)
                     if params.contingency else None)
            return plan, m, fraction_v, fracs
    return None


def plan_at_margin(
    problem: Problem, params: MultirateParams, fraction_v: float, escape: np.ndarray | None,
    stop: StopCondition, stop_rows: bool = False,
) -> Plan | None:
    """A self-checked plan at the problem's own margin and cruise fraction_v, or None (the
    step route-lp falls back to when its LPs fail); stop_rows: every sample after
    the start (of the direct search, or of the tail after an escape) keeps a clear
    failsafe stop by construction (`milp.add_stop_rows`)."""
    dyn = problem.dynamics
    if fraction_v < 1.0:
        slow = DoubleIntegrator(dyn.tau_s, dyn.u_max, dyn.v_max * fraction_v)
        if np.max(np.abs(problem.x0[[1, 3]])) > slow.v_max:
            return None
        problem_v = replace(problem, dynamics=slow)
    else:
        problem_v = problem
    coast = params.coast_s if stop_rows else None
    inputs = _direct(problem_v, params, stop, coast)
    if inputs is None and escape is not None and len(escape):
        rest = dyn.rollout(problem.x0, escape)[-1]
        rest[[1, 3]] = 0.0
        tail = _direct(problem_v.with_start(rest), params, stop, coast)
        if tail is not None:
            inputs = np.vstack([escape, tail])
    if inputs is None:
        return None
    plan = finish_plan(problem, inputs, NAME, {}, {})
    return plan if plan_valid(problem, plan) else None


def _direct(
    problem: Problem, params: MultirateParams, stop: StopCondition, coast: float | None = None,
) -> np.ndarray | None:
    """Fine inputs (N+1, 2) reaching Xt at sample N and braking, or None."""
    dyn = problem.dynamics
    tau, c = dyn.tau_s, params.coarse_factor
    lb = axis_lower_bound(problem)
    coarse_gap = dyn.u_max * (c * tau) ** 2 / 8.0
    near = any(max(b.x_lo - problem.x0[0], problem.x0[0] - b.x_hi, b.y_lo - problem.x0[2],
                   problem.x0[2] - b.y_hi) <= coarse_gap for b in problem.planning_boxes)
    # fine head steps for a moving start, and for one too close to a box for a coarse step
    head = params.head_steps if near or np.any(problem.x0[[1, 3]] != 0) else 0
    n_c = max(1, -(-int(np.ceil(params.slack * lb) - head) // c))
    found = None
    while head + c * n_c <= params.max_steps and not stop.expired(0):
        durations = np.array([tau] * head + [c * tau] * n_c)
        out = solve_horizon(problem, head + n_c, step_s=durations,
                            time_limit_s=params.milp_time_limit_s, stop_coast_s=coast)
        if out.status == "feasible" and out.inputs is not None:
            found = np.vstack([expand_inputs(out.inputs[:-1], durations, tau), out.inputs[-1:]])
            break
        n_c += 1
    if found is None:
        return None
    return _compress(problem, found, lb, params, coast)


def _compress(problem: Problem, inputs: np.ndarray, lb: int, params: MultirateParams,
              coast: float | None = None):
    """Bisect the horizon between lb and the best plan's, reusing its half-plane choices."""
    dyn = problem.dynamics
    best = inputs
    lo, hi = lb - 1, len(inputs) - 1  # hi: reach sample of best (last input brakes)
    while hi - lo > 1:
        mid = (lo + hi + 1) // 2 if hi - lo > 2 else hi - 1
        mask = _sides_mask(problem, dyn.rollout(problem.x0, best), hi, mid, params.window)
        out = solve_horizon(problem, mid, allowed=mask, time_limit_s=params.compress_time_limit_s,
                            stop_coast_s=coast)
        if out.status == "feasible" and out.inputs is not None:
            best, hi = out.inputs, mid
        else:
            lo = mid
    return best


def _sides_mask(problem: Problem, states: np.ndarray, n_old: int, n_new: int, window: int):
    """(n_new, boxes, 4): the sides the old plan's steps use, time-scaled and widened."""
    gap = chord_gap(problem)
    boxes = [b.inflated(gap) for b in problem.planning_boxes]
    old = np.zeros((n_old, len(boxes), 4), bool)
    for j, b in enumerate(boxes):
        a, z = states[:n_old], states[1:n_old + 1]
        clear = np.stack([
            b.x_lo - np.maximum(a[:, 0], z[:, 0]), np.minimum(a[:, 0], z[:, 0]) - b.x_hi,
            b.y_lo - np.maximum(a[:, 2], z[:, 2]), np.minimum(a[:, 2], z[:, 2]) - b.y_hi,
        ], axis=1)
        old[np.arange(n_old), j, np.argmax(clear, axis=1)] = True
    new = np.zeros((n_new, len(boxes), 4), bool)
    scale = n_old / max(n_new, 1)
    for k in range(n_new):
        c = int(round(k * scale))
        new[k] = old[max(0, c - window):min(n_old, c + window + 1)].any(axis=0)
    return new


SPEC = PlannerSpec(
    NAME, solve, MultirateParams,
    "coarse-to-fine MILP with LP time compression; infeasibility reasons, margin fallback",
)
