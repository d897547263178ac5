"""The MILP-backed fast planner (`multirate`, the default's fallback) and the default
(`registry.DEFAULT_PLANNER`): random moving starts verify, infeasible starts carry a
reason, the clearance margin (the mission's, by default) and the contingency option do what
they claim (checked independently: the verifier's clearance, and the failsafe stops
re-simulated here)."""

import numpy as np
import pytest

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition, start_problem
from ras_mav.planning.contingency import contingency_fraction
from ras_mav.verify import check_trajectory, simulate, verify

FAST = "multirate"


def paper_problem(x0, margin=0.0) -> Problem:
    boxes = (Box(1, 2, 1, 2), Box(1, 2, 3, 5), Box(3, 4, 1, 2), Box(3, 4, 2.5, 3.5))
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                   Target(Box(4, 5, 4, 5), 0.1), np.array(x0, float), margin=margin)


def plan(problem, name=FAST, **params):
    spec = registry.get(name)
    return spec.solve(problem, spec.make_params(params), np.random.default_rng(0),
                      StopCondition(time_limit_s=60.0))


def test_seeded_random_moving_starts_verify_or_are_proven_infeasible():
    rng = np.random.default_rng(2024)
    solved = 0
    for _ in range(12):
        while True:
            x0 = np.array([rng.uniform(0, 5), rng.uniform(-1, 1),
                           rng.uniform(0, 5), rng.uniform(-1, 1)])
            problem = paper_problem(x0)
            if start_problem(problem) is None and not problem.in_target(x0):
                break
        result = plan(problem)
        assert result.status in (PlanStatus.EXACT_SOLUTION, PlanStatus.INFEASIBLE), result.message
        if result.status is PlanStatus.EXACT_SOLUTION:
            verdict = verify(problem, result.plan)
            assert verdict.ok, verdict.first_violation
            solved += 1
        else:
            assert result.message
    assert solved >= 8


@pytest.mark.parametrize("x0, where", [
    ((0.7, 1.0, 1.5, 0.0), "box 0"),  # 1 m/s toward box 0, 0.3 away
    ((4.7, 1.0, 0.5, 0.0), "wall x = 5"),
])
def test_infeasible_examples_have_a_reason(x0, where):
    result = plan(paper_problem(x0))
    assert result.status is PlanStatus.INFEASIBLE
    assert where in result.message and "braking needs 0.50" in result.message
    assert "0.30 available" in result.message


def test_braking_really_cannot_stop_in_time():
    # Independent of the planner: full braking from 1 m/s, 0.3 before box 0, still hits it.
    problem = paper_problem((0.7, 1.0, 1.5, 0.0))
    u = np.tile([-1.0, 0.0], (10, 1))
    states = simulate(0.1, problem.x0, u)
    assert not check_trajectory(problem, states, u, 0.1).checks["avoid_between"].ok


def test_clearance_margin_is_kept():
    problem = paper_problem((2.5, 0.0, 2.5, 0.0))
    result = plan(problem, margin=0.1)
    assert result.status is PlanStatus.EXACT_SOLUTION
    verdict = verify(problem, result.plan)
    assert verdict.ok
    assert verdict.min_clearance >= 0.1 - 1e-6
    assert result.stats["margin_used"] == pytest.approx(0.1)


def test_margin_falls_back_to_the_largest_that_works_and_says_so():
    # (2.1, 1.5) starts 0.1 from box 0: a margin of 0.3 cannot be kept there.
    problem = paper_problem((2.1, 0.0, 1.5, 0.0))
    result = plan(problem, margin=0.3)
    assert result.status is PlanStatus.EXACT_SOLUTION
    used = result.stats["margin_used"]
    assert 0.0 < used < 0.1 and "preferred 0.3" in result.message
    assert verify(problem, result.plan).min_clearance >= used - 1e-6


def test_margin_preference_is_the_missions():
    problem = paper_problem((2.5, 0.0, 2.5, 0.0), margin=0.1)
    result = plan(problem)
    assert result.stats["margin_used"] == pytest.approx(0.1)
    assert verify(problem, result.plan).min_clearance >= 0.1 - 1e-6


@pytest.mark.parametrize("name", [FAST, registry.DEFAULT_PLANNER])
def test_contingency_every_state_has_a_clear_failsafe_stop(name):
    problem = paper_problem((2.5, 0.0, 2.5, 0.0))
    result = plan(problem, name, contingency=True)
    assert result.status is PlanStatus.EXACT_SOLUTION
    assert verify(problem, result.plan).ok
    # independent re-check: coast 1 s at constant velocity, then full braking, per state
    for x in result.plan.states:
        v = np.array([x[1], x[3]])
        steps = int(np.ceil(np.max(np.abs(v)) / 0.1 - 1e-12)) if np.any(v) else 0
        brake = np.zeros((steps, 2))
        w = v.copy()
        for k in range(steps):
            dv = np.clip(-w, -0.1, 0.1)
            brake[k], w = dv / 0.1, w + dv
        u = np.vstack([np.zeros((10, 2)), brake])
        states = simulate(0.1, x, u)
        checks = check_trajectory(problem, states, u, 0.1).checks
        assert checks["avoid_between"].ok and checks["domain"].ok
    assert contingency_fraction(problem, result.plan) == 1.0


def test_start_closer_to_a_box_than_a_coarse_step_bulges():
    # 0.03 right of box 2: a 0.5 s coarse step's chord gap (0.031) does not fit there, so the
    # multirate search must begin with fine steps (it used to run out of horizons).
    problem = paper_problem((4.03, 0.0, 1.5, 0.0))
    result = plan(problem, FAST)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    assert verify(problem, result.plan).ok
