"""The minimum-time MILP reproduces the issue's proven minima (the fast ones; all six in
tools/bench_planners.py) and its plans pass the independent verifier."""

import numpy as np
import pytest

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import optimal
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.planning.milp import axis_lower_bound, solve_horizon
from ras_mav.verify import verify


def paper_problem(x0=(0.5, 0.0, 0.5, 0.0), margin=0.0) -> Problem:
    boxes = (Box(1, 2, 1, 2), Box(1, 2, 3, 5), Box(3, 4, 1, 2), Box(3, 4, 2.5, 3.5))
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                   Target(Box(4, 5, 4, 5), 0.1), np.array(x0, float), margin=margin)


@pytest.mark.parametrize("xy, n_star", [((4.5, 0.5), 45), ((0.2, 2.5), 48), ((2.5, 2.5), 31)])
def test_minimum_reproduced_and_verified(xy, n_star):
    problem = paper_problem((xy[0], 0.0, xy[1], 0.0))
    result = optimal.solve(problem, optimal.OptimalParams(), np.random.default_rng(0),
                           StopCondition())
    assert result.status is PlanStatus.EXACT_SOLUTION
    assert result.plan.reach_index == n_star
    assert verify(problem, result.plan).ok


def test_one_step_fewer_is_infeasible():
    problem = paper_problem((0.5, 0.0, 4.5, 0.0))
    assert solve_horizon(problem, 55).status == "infeasible"


def test_free_bound_is_exact_per_axis():
    # (4.5, 0.5): x is already home, y needs 3.5 at |v| <= 1: 1 s up, 2.5 s cruise, 1 s down.
    assert axis_lower_bound(paper_problem((4.5, 0.0, 0.5, 0.0))) == 45


def test_infeasible_start_reported_with_reason():
    problem = paper_problem((0.7, 1.0, 1.5, 0.0))  # 1 m/s toward box 0, 0.3 away
    result = optimal.solve(problem, optimal.OptimalParams(), np.random.default_rng(0),
                           StopCondition())
    assert result.status is PlanStatus.INFEASIBLE
    assert "box 0" in result.message and "braking needs 0.50" in result.message
