"""The settle point: plans end at rest deep inside the target, not on its edge.

A transformation of the Problem, applied in one place (solve_mission), so that no planner
changes: the planner is given a "settle box" (the target shrunk by the settle margin) as its
terminal-rest set, and the plan it returns is re-tagged against the real target, so that
`reach_index` stays the first sample in the mission's target set Xt. A plan that rests at
the settle box's edge rests `settle_margin` inside the target: the stay survives drift and
noise of that size (docs/robust-flight.md §5).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ras_mav.model import Problem, Target
from ras_mav.plan import Plan
from ras_mav.robust import settle_margin_default


def settle_problem(problem: Problem, settle_margin: float) -> Problem:
    """The problem with its target shrunk by settle_margin (field units) on every side; a
    target too small for that margin (e.g. the transit's dock) settles at its own default
    (half its smaller half-width); a start already in the target set is left as it is."""
    t = problem.target
    if t.contains(problem.x0):  # already in the target set: moving on to the settle point
        return problem  # faster than v_tol would leave it (the verifier's stay)
    b = t.box
    if settle_margin >= 0.5 * min(b.x_hi - b.x_lo, b.y_hi - b.y_lo):
        settle_margin = settle_margin_default(t)
    if settle_margin <= 0.0:
        return problem
    return replace(problem, target=Target(t.box.inflated(-settle_margin), t.v_tol))


def first_in_target(target: Target, states: np.ndarray) -> int | None:
    """Index of the first state (N+1, 4) in Xt, or None."""
    for k, x in enumerate(states):
        if target.contains(x):
            return k
    return None


def leaves_after_entry(target: Target, states: np.ndarray) -> int | None:
    """The first sample of `states` (N+1, 4) in Xt when a later one is not in it, else None
    (the verifier's stay, on the samples)."""
    inside = [target.contains(x) for x in states]
    if True not in inside:
        return None
    k = inside.index(True)
    return k if not all(inside[k:]) else None


def retag_reach(plan: Plan, problem: Problem) -> Plan:
    """`plan` with reach_index the first sample in the real target from which the plan stays
    in it (never later than the settle box's reach, since the settle box lies inside the
    target; a start inside the target that moves on to the settle point faster than v_tol
    leaves the target set, so its reach is where it stays)."""
    k = None  # the first index of the plan's last run of samples in the target
    for i in range(len(plan.states) - 1, -1, -1):
        if not problem.target.contains(plan.states[i]):
            break
        k = i
    if k is not None and k < plan.reach_index:
        plan.reach_index = k
    return plan


def settle_depth(problem: Problem, plan: Plan) -> float:
    """How far (field units) the plan's last position lies inside the target's box."""
    b, x = problem.target.box, plan.states[-1]
    return float(min(x[0] - b.x_lo, b.x_hi - x[0], x[2] - b.y_lo, b.y_hi - x[2]))
