"""`contingency=True` keeps what it claims: every plan state has a clear failsafe stop (1 s
coast at constant velocity, then full braking), judged by the independent verifier's
trajectory check (`contingency_fraction`), on the paper mission and the reference starts,
for the default planner (its LPs' stop bounds) and for multirate (its MILP's stop rows)."""

from pathlib import Path

import numpy as np
import pytest

from ras_mav.mission import load_mission
from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import multirate, registry, routelp
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.planning.contingency import contingency_fraction, rest_fraction
from ras_mav.verify import verify

REFERENCE = [(0.5, 0.5), (0.5, 4.5), (2.5, 2.5), (4.5, 0.5), (0.2, 2.5)]
MISSION = Path(__file__).resolve().parent.parent / "missions" / "paper.toml"


def paper_problem(x0, margin=0.1) -> Problem:
    boxes = (Box(1, 2, 1, 2), Box(1, 2, 3, 5), Box(3, 4, 1, 2), Box(3, 4, 2.5, 3.5))
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                   Target(Box(4, 5, 4, 5), 0.1), np.array(x0, float), margin=margin)


def run(problem, name=registry.DEFAULT_PLANNER, **params):
    spec = registry.get(name)
    return spec.solve(problem, spec.make_params(params), np.random.default_rng(0),
                      StopCondition(time_limit_s=60.0))


def test_paper_mission_every_state_has_a_clear_stop():
    problem = load_mission(MISSION).problem
    result = run(problem, contingency=True)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    assert verify(problem, result.plan).ok
    assert contingency_fraction(problem, result.plan) == 1.0
    assert result.stats["contingency_fraction"] == 1.0
    assert "100.0% of states" in result.message


@pytest.mark.parametrize("xy", REFERENCE)
def test_reference_starts_every_state_has_a_clear_stop(xy):
    problem = paper_problem((xy[0], 0.0, xy[1], 0.0))
    result = run(problem, contingency=True)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    assert verify(problem, result.plan).ok
    assert contingency_fraction(problem, result.plan) == 1.0
    plain = run(problem)  # the option costs time but never more than about double
    assert plain.plan.n_steps <= result.plan.n_steps <= 2 * plain.plan.n_steps


def test_lp_stop_bounds_alone_give_clear_stops_at_zero_margin():
    # no margin to hide behind: the chord-gap allowance alone covers the partial last
    # braking step, and the cuts' tangent gap is inside the bound
    for xy in REFERENCE:
        problem = paper_problem((xy[0], 0.0, xy[1], 0.0), margin=0.0)
        plan, how, _ = routelp.lp_plan(problem, routelp.RouteLpParams(), None, 1.0)
        assert plan is not None and how == "lp"
        assert verify(problem, plan).ok
        assert contingency_fraction(problem, plan) == 1.0


def test_milp_stop_rows_give_clear_stops():
    problem = paper_problem((2.5, 0.0, 2.5, 0.0))
    result = run(problem, multirate.NAME, contingency=True)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    assert verify(problem, result.plan).ok
    assert contingency_fraction(problem, result.plan) == 1.0
    assert result.stats["cruise_speed"] == 1.0  # by the stop rows, not a slower cruise


def test_moving_start_without_a_clear_stop_is_reported_over_the_rest():
    # 0.2 m/s toward the wall x = 0 from 0.2: the coast alone reaches the wall, so the
    # start's own stop leaves the field; one braking step later a stop is clear again
    problem = paper_problem((0.2, -0.2, 0.5, 0.0))
    result = run(problem, contingency=True)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    assert verify(problem, result.plan).ok
    total, rest, start_ok = rest_fraction(problem, result.plan)
    assert not start_ok and rest == 1.0 and total < 1.0
    assert "after the start" in result.message
