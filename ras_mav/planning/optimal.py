"""Minimum-time reach-avoid-stay by mixed-integer linear programming (the reference planner).

Richards & How, "Aircraft trajectory planning with collision avoidance using mixed integer
linear programming" (ACC 2002): the model of `milp.solve_horizon` (big-M half-plane choice
per box per step, chord-safe with u_max tau²/8 inflation), solved with SciPy's HiGHS for
N = N_free, N_free + 1, ... where N_free is the obstacle-free bound (exact per axis). The
first feasible N is the proven minimum N* (reach at sample N*, then one braking step to
rest). A start that cannot be saved is reported infeasible with the reason of
`feasibility.classify`. Slow by design (seconds): it is the yardstick for the others.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from ras_mav.model import Problem
from ras_mav.planning.base import (
    PlannerParams,
    PlannerSpec,
    PlanResult,
    PlanStatus,
    StopCondition,
    start_problem,
)
from ras_mav.planning.feasibility import classify
from ras_mav.planning.milp import axis_lower_bound, finish_plan, solve_horizon

NAME = "optimal"


@dataclass(frozen=True)
class OptimalParams(PlannerParams):
    max_steps: int = 300  # give up (TIMEOUT) beyond this horizon, >= 1
    time_limit_s: float = 120.0  # per MILP solve (s, > 0); a time-out is never "infeasible"


def minimum_steps(
    problem: Problem, max_steps: int = 300, time_limit_s: float = 120.0,
    stop: StopCondition | None = None,
) -> tuple[int | None, np.ndarray | None, list[tuple[int, str, float]]]:
    """(N*, inputs (N*+1, 2), log of (N, status, seconds)); N* None when not found."""
    log: list[tuple[int, str, float]] = []
    n = axis_lower_bound(problem)
    while n <= max_steps and (stop is None or not stop.expired(0)):
        out = solve_horizon(problem, n, time_limit_s=time_limit_s)
        log.append((n, out.status, out.solve_time_s))
        if out.status == "feasible":
            return n, out.inputs, log
        if out.status == "timeout":
            return None, None, log
        n += 1
    return None, None, log


def solve(
    problem: Problem, params: OptimalParams, rng: np.random.Generator, stop: StopCondition
) -> PlanResult:
    """`rng` is unused: the method is deterministic."""
    t0 = time.perf_counter()
    reason = start_problem(problem)
    if reason:
        return PlanResult(PlanStatus.INVALID_START, None, message=reason)
    feas = classify(problem)
    if feas.status == "infeasible":
        return PlanResult(PlanStatus.INFEASIBLE, None, None, {"feasibility": feas.test},
                          feas.reason)
    n_star, inputs, log = minimum_steps(problem, params.max_steps, params.time_limit_s, stop)
    stats = {"planning_time_s": time.perf_counter() - t0, "milp_solves": len(log),
             "n_star": n_star, "milp_log": [[n, s, round(t, 4)] for n, s, t in log]}
    if n_star is None or inputs is None:
        return PlanResult(PlanStatus.TIMEOUT, None, None, stats,
                          "no horizon proven feasible within the limits")
    plan = finish_plan(problem, inputs, NAME, asdict(params), stats)
    return PlanResult(PlanStatus.EXACT_SOLUTION, plan, None, stats,
                      f"minimum {n_star} steps to the target (proven), then braking to rest")


SPEC = PlannerSpec(NAME, solve, OptimalParams,
                   "minimum-time MILP (HiGHS), N searched upward from the free bound")
