"""The one planner contract: solve(problem, params, rng, stop) -> PlanResult (OMPL's Planner)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from ras_mav.model import Problem
from ras_mav.plan import Plan
from ras_mav.planning.tree import PlannerTree


class PlanStatus(StrEnum):
    """An honest outcome: a time-out is not an infeasibility proof."""

    EXACT_SOLUTION = "exact_solution"
    TIMEOUT = "timeout"  # stopped by the termination condition, no solution yet
    INFEASIBLE = "infeasible"  # proven: no plan exists (at zero margin)
    INVALID_START = "invalid_start"  # x0 outside the domain or inside a box
    FAILURE = "failure"  # gave up without a proof either way (a local minimum, no lattice
    #                      or roadmap path at this resolution); the message says which

    @property
    def solved(self) -> bool:
        return self is PlanStatus.EXACT_SOLUTION


@dataclass
class StopCondition:
    """Stop after max_iterations or at a wall-clock deadline, whichever comes first."""

    max_iterations: int | None = None
    time_limit_s: float | None = None
    _t0: float = field(default_factory=time.perf_counter, repr=False)

    def expired(self, iteration: int) -> bool:
        if self.max_iterations is not None and iteration >= self.max_iterations:
            return True
        return self.time_limit_s is not None and time.perf_counter() - self._t0 > self.time_limit_s


@dataclass
class PlanResult:
    status: PlanStatus
    plan: Plan | None
    tree: PlannerTree | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    message: str = ""  # why, in one line (e.g. the infeasibility reason)


class Planner(Protocol):
    """A planner module's solve function. It never reads files, prints or plots."""

    def __call__(
        self, problem: Problem, params: Any, rng: np.random.Generator, stop: StopCondition
    ) -> PlanResult: ...


def start_problem(problem: Problem) -> str | None:
    """Why the start is invalid, or None."""
    x0 = problem.x0
    if not problem.in_domain(x0):
        return f"start {x0.tolist()} is outside the domain"
    for i, box in enumerate(problem.unsafe):
        if box.contains(float(x0[0]), float(x0[2])):
            return f"start ({x0[0]:g}, {x0[2]:g}) is inside unsafe box {i}"
    return None
