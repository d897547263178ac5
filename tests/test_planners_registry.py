"""One bar for every registered planner: on the paper's problem, solved, verified by the
independent verifier, and the same seed gives the same plan."""

import numpy as np
import pytest

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.verify import verify

STARTS = {"rrt-paper": (0.5, 0.0, 0.5, 0.0)}  # the paper's Fig. 1 start
DEFAULT_START = (2.5, 0.0, 2.5, 0.0)  # cheap for the MILP planners


def paper_problem(x0) -> Problem:
    boxes = (Box(1, 2, 1, 2), Box(1, 2, 3, 5), Box(3, 4, 1, 2), Box(3, 4, 2.5, 3.5))
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                   Target(Box(4, 5, 4, 5), 0.1), np.array(x0, float))


def _run(name: str, seed: int):
    spec = registry.get(name)
    problem = paper_problem(STARTS.get(name, DEFAULT_START))
    result = spec.solve(problem, spec.make_params({}), np.random.default_rng(seed),
                        StopCondition(time_limit_s=120.0))
    return problem, result


@pytest.mark.parametrize("name", registry.names())
def test_solved_verified_reproducible(name):
    problem, first = _run(name, 7)
    assert first.status is PlanStatus.EXACT_SOLUTION, first.message
    verdict = verify(problem, first.plan)
    assert verdict.ok, verdict.first_violation
    _, again = _run(name, 7)
    assert np.array_equal(first.plan.inputs, again.plan.inputs)


def test_default_is_registered():
    assert registry.DEFAULT_PLANNER in registry.names()
