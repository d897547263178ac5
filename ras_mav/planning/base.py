"""The one planner contract: solve(problem, params, rng, stop) -> PlanResult (OMPL's Planner).

Also the pieces every planner shares: the params base class, the spec a registry entry is
made of, the start check, and the clearance-margin fall-back ladder.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Generic, TypeVar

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


@dataclass(frozen=True)
class PlannerParams:
    """Base of every planner's params dataclass (its fields are the planner's parameters)."""

    @property
    def iteration_limit(self) -> int | None:
        """The planner's iteration bound for the StopCondition, if it has one."""
        value = getattr(self, "max_iterations", None)
        return int(value) if value is not None else None


P = TypeVar("P", bound=PlannerParams, covariant=True)


@dataclass(frozen=True)
class PlannerSpec(Generic[P]):
    """A planner by name: its solve function, its params type (with defaults) and a summary.

    A planner module's solve never reads files, prints or plots.
    """

    name: str
    planner: Callable[[Problem, P, np.random.Generator, StopCondition], PlanResult]
    params_type: type[P]
    summary: str

    def make_params(self, values: Mapping[str, object]) -> P:
        """Params from a mapping; unknown keys raise KeyError naming the key."""
        names = {f.name for f in dataclasses.fields(self.params_type)}
        for key in values:
            if key not in names:
                raise KeyError(key)
        return self.params_type(**values)

    def solve(self, problem: Problem, params: PlannerParams, rng: np.random.Generator,
              stop: StopCondition) -> PlanResult:
        """Run the planner; params must be of this planner's params type."""
        if not isinstance(params, self.params_type):
            raise TypeError(f"{self.name} takes {self.params_type.__name__}, "
                            f"not {type(params).__name__}")
        return self.planner(problem, params, rng, stop)


def precheck(problem: Problem) -> PlanResult | None:
    """The answer before any search, or None: an invalid start, or a target that no path
    reaches at all (`feasibility.unreachable_reason`, exact; the planners would otherwise
    search until their limit)."""
    from ras_mav.planning.feasibility import unreachable_reason  # it imports the MILP model

    reason = start_problem(problem)
    if reason:
        return PlanResult(PlanStatus.INVALID_START, None, message=reason)
    geometry = unreachable_reason(problem.with_margin(0.0))
    if geometry:
        return PlanResult(PlanStatus.INFEASIBLE, None, None, {"feasibility": "geometry"},
                          geometry)
    return None


MARGIN_LADDER = (1.0, 0.5, 0.25, 0.1, 0.0)  # fractions of the preferred margin, tried in turn


def margin_ladder(problem: Problem, preferred: float, skipped: dict[float, str] | None = None,
                  extra: float = 0.0) -> Iterator[tuple[float, Problem]]:
    """(margin, problem at that margin), largest first, skipping margins proven useless.

    A margin m is skipped without a search when the start is closer than m to a box (every
    plan begins there), or when the boxes inflated by m wall the target off from the start
    (`feasibility.unreachable_reason`, exact and fast; `extra`: the planner's own clearance
    on top of the margin, so that only the passages its paths can use count); `skipped`
    collects why. Margin 0 is always offered (its infeasibility is the classifier's to prove).
    """
    from ras_mav.planning.feasibility import unreachable_reason  # it imports the MILP model

    for m in sorted({preferred * s for s in MARGIN_LADDER}, reverse=True):
        pm = problem.with_margin(m)
        why = None
        if m > 0:
            why = ("the start is closer than that to a box" if not pm.state_valid(pm.x0)
                   else unreachable_reason(pm, extra))
            if why and extra > 0 and not why.startswith("the start"):
                why += f" (boxes inflated by {m + extra:.4g})"
        if why:
            if skipped is not None:
                skipped[m] = why
            continue
        yield m, pm


def margin_note(used: float, preferred: float, skipped: dict[float, str] | None = None) -> str:
    """The phrase a plan's message carries about its margin (and why the preferred failed)."""
    if used == preferred:
        return f"margin {used:g}"
    why = (skipped or {}).get(preferred)
    return f"margin {used:g} (preferred {preferred:g} does not work" + (
        f": {why})" if why else ")")


def start_problem(problem: Problem) -> str | None:
    """Why the start is invalid, or None."""
    x0 = problem.x0
    if not problem.in_domain(x0):
        return f"start {x0.tolist()} is outside the domain"
    for i, box in enumerate(problem.unsafe):
        if box.contains(float(x0[0]), float(x0[2])):
            return f"start ({x0[0]:g}, {x0[2]:g}) is inside unsafe box {i}"
    return None
