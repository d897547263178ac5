"""Planners and the one call that runs a mission's planner: solve_mission."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ras_mav.planning import registry
from ras_mav.planning.base import PlannerParams, PlanResult, PlanStatus, StopCondition

if TYPE_CHECKING:
    from ras_mav.mission import Mission
    from ras_mav.model import Problem

__all__ = ["PlanResult", "PlanStatus", "StopCondition", "registry", "solve_mission"]


def start_margin(problem: Problem, margin: float) -> float:
    """The robust margin for a plan from problem.x0: `margin`, or 0.9 of the start's own
    clearance where the start is nearer a box than that (a plan cannot keep more clearance
    than it starts with; the in-flight replanner shrinks it the same way), never below the
    mission's own `[avoid] margin`."""
    x0 = problem.x0
    clear = min((float(b.distances(np.array([[x0[0], x0[2]]]))[0]) for b in problem.unsafe),
                default=np.inf)
    return max(problem.margin, min(margin, 0.9 * clear)) if clear > 0 else margin


def solve_mission(mission: Mission, planner: str | None = None,
                  params: PlannerParams | None = None, seed: int | None = None,
                  x0: np.ndarray | None = None, settle: bool = True) -> PlanResult:
    """Run the mission's planner (or another) with its seed; the plan is tagged with both.

    `params` is the planner's params dataclass (defaults to the mission's when the planner is
    the mission's, else the planner's defaults); `x0` (4,) overrides the mission's start.
    With `[flight] robust` (the default) the planner keeps the declared air's clearance
    margin and ends at rest mission.settle_margin inside the target (planning/settle.py);
    settle=False plans to the target's edge (the comparison `ras-mav plan` reports). The
    settle point is a preference, like the margin: when the planner finds no plan to it
    (the paper's RRT, whose goal-biased search finds a 0.5 x 0.5 rest box in 95 % of the
    seeds), the plan to the target's edge is searched and used, and its message says so.
    """
    cfg = mission.planner
    name = planner or cfg.name
    spec = registry.get(name)
    if params is None:
        params = cfg.params_for(name)
    seed = cfg.seed if seed is None else seed
    problem = mission.problem if x0 is None else mission.problem.with_start(x0)
    real = problem
    if mission.flight.robust:
        from ras_mav.planning.robust import budget_for
        from ras_mav.planning.settle import settle_problem

        problem = problem.with_margin(start_margin(problem, budget_for(mission).margin_field))
        if settle:
            problem = settle_problem(problem, mission.settle_margin)
    stop = StopCondition(max_iterations=params.iteration_limit,
                         time_limit_s=cfg.time_limit_s)
    t0 = time.perf_counter()
    result = spec.solve(problem, params, np.random.default_rng(seed), stop)
    why = _settle_refused(result, problem, real)
    if why is not None:
        problem = replace(problem, target=real.target)  # the margin kept
        result = spec.solve(problem, params, np.random.default_rng(seed), stop)
        result.stats["settle_skipped"] = why
        if result.plan is not None:
            result.message += (f"; settle point skipped ({why}): plans to the target's "
                               "edge")
    result.stats.setdefault("planning_time_s", time.perf_counter() - t0)
    if result.plan is not None:
        if problem.target is not real.target:
            from ras_mav.planning.settle import retag_reach

            retag_reach(result.plan, real)
        result.plan.seed = seed
        result.plan.mission = mission.name
        result.plan.planner = name
    return result


def _settle_refused(result: PlanResult, problem: Problem, real: Problem) -> str | None:
    """Why the plan to the settle point is not used (None: it is, or there was none to try):
    none was found, or its path passes through the target set Xt on its way in and leaves it
    by speed (a start a few millimetres outside the target, at rest: its first step is in
    Xt, slower than v_tol, and the verifier's stay starts there)."""
    if problem.target is real.target:
        return None
    if result.plan is None:
        return result.message if result.status in (PlanStatus.TIMEOUT,
                                                    PlanStatus.FAILURE) else None
    from ras_mav.planning.settle import leaves_after_entry

    k = leaves_after_entry(real.target, result.plan.states)
    if k is None:
        return None
    return (f"its path is in the target set at step {k} and leaves it, faster than "
            f"v_tol = {real.target.v_tol:g}, on its way in")
