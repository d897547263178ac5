"""The default planner (`route-lp`): the LP path agrees with the independent verifier, the
geometry cache changes nothing but the time, infeasible starts carry their reason, the
mission's margin is the preference, and the MILP fallback takes over when the LPs fail."""

import subprocess
import sys

import numpy as np
import pytest

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry, route, routelp
from ras_mav.planning.axis_lp import solve_axis
from ras_mav.planning.base import PlanStatus, StopCondition, start_problem
from ras_mav.verify import simulate, verify


def paper_problem(x0, margin=0.0) -> Problem:
    boxes = (Box(1, 2, 1, 2), Box(1, 2, 3, 5), Box(3, 4, 1, 2), Box(3, 4, 2.5, 3.5))
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                   Target(Box(4, 5, 4, 5), 0.1), np.array(x0, float), margin=margin)


def plan(problem, **params):
    return routelp.solve(problem, routelp.RouteLpParams(**params), np.random.default_rng(0),
                         StopCondition(time_limit_s=60.0))


def random_start(rng, moving: bool) -> np.ndarray:
    while True:
        v = rng.uniform(-1, 1, 2) if moving else np.zeros(2)
        x0 = np.array([rng.uniform(0, 5), v[0], rng.uniform(0, 5), v[1]])
        p = paper_problem(x0)
        if start_problem(p) is None and not p.in_target(x0):
            return x0


def test_is_the_default():
    assert registry.DEFAULT_PLANNER == routelp.NAME


@pytest.mark.parametrize("moving", [False, True])
def test_seeded_random_starts_verify_or_are_infeasible(moving):
    rng = np.random.default_rng(11 if moving else 12)
    methods = []
    for _ in range(15):
        problem = paper_problem(random_start(rng, moving))
        result = plan(problem)
        assert result.status in (PlanStatus.EXACT_SOLUTION, PlanStatus.INFEASIBLE), result.message
        if result.status is PlanStatus.INFEASIBLE:
            assert moving and result.message
            continue
        verdict = verify(problem, result.plan)
        assert verdict.ok, verdict.first_violation
        methods.append(result.stats["method"])
    assert methods.count("lp") >= len(methods) // 2  # the LP path is the common one


def test_lp_path_alone_is_verified():
    # No MILP at all: the LP plan is judged by the verifier, which re-simulates the inputs.
    problem = paper_problem((0.5, 0.0, 0.5, 0.0))
    lp, how, n_lp = routelp.lp_plan(problem, routelp.RouteLpParams())
    assert lp is not None and how == "lp" and n_lp >= 2
    assert verify(problem, lp).ok
    assert lp.reach_index <= 1.05 * 56  # within 5 % of the proven minimum N* = 56


def test_near_optimal_on_reference_starts():
    for xy, n_star in [((4.5, 0.5), 45), ((2.5, 2.5), 31), ((0.2, 2.5), 48)]:
        problem = paper_problem((xy[0], 0.0, xy[1], 0.0))
        result = plan(problem)
        assert verify(problem, result.plan).ok
        assert n_star <= result.plan.reach_index <= 1.05 * n_star


def test_cache_gives_the_same_plan():
    problem = paper_problem((0.5, 0.0, 4.5, 0.0))
    route.clear_cache()
    cold = plan(problem, use_cache=False)
    misses = route.cached_geometry.cache_info().misses
    warm1 = plan(problem)
    hits = route.cached_geometry.cache_info().hits
    warm2 = plan(problem)
    info = route.cached_geometry.cache_info()
    assert info.hits == hits + 1 and info.misses == misses + 1
    assert np.array_equal(cold.plan.inputs, warm1.plan.inputs)
    assert np.array_equal(cold.plan.inputs, warm2.plan.inputs)
    # another geometry (a margin) is another key, not a stale entry
    other = route.geometry(problem.with_margin(0.2))
    assert other.boxes[0].x_lo < route.geometry(problem).boxes[0].x_lo


def test_axis_lp_matches_re_simulation():
    # One axis from rest at 0.5 to [4, 5] in 45 steps: the inputs re-simulate into the bounds.
    def bounds(n):
        lo, hi = np.zeros(n + 2), np.full(n + 2, 5.0)
        lo[n:] = 4.0
        return lo, hi

    n = 45
    lo, hi = bounds(n)
    u = solve_axis(0.5, 0.0, lo, hi, n, 0.1, 1.0, 1.0, 0.1)
    assert u is not None
    states = simulate(0.1, np.array([0.5, 0.0, 0.0, 0.0]), np.column_stack([u, 0 * u]))
    assert np.all(states[n:, 0] >= 4.0) and abs(states[-1, 1]) < 1e-9
    assert np.all(np.abs(states[:, 1]) <= 1.0 + 1e-9)
    assert solve_axis(0.5, 0.0, *bounds(30), 30, 0.1, 1.0, 1.0, 0.1) is None  # 3.5 in 3 s: no


@pytest.mark.parametrize("x0, where", [
    ((0.7, 1.0, 1.5, 0.0), "box 0"),  # 1 m/s toward box 0, 0.3 away
    ((4.7, 1.0, 0.5, 0.0), "wall x = 5"),
    ((2.5, 0.0, 0.3, -1.0), "wall y = 0"),
])
def test_infeasible_examples_have_a_reason(x0, where):
    result = plan(paper_problem(x0))
    assert result.status is PlanStatus.INFEASIBLE
    assert where in result.message and "braking needs 0.50" in result.message


def test_margin_comes_from_the_mission():
    problem = paper_problem((2.5, 0.0, 2.5, 0.0), margin=0.1)
    result = plan(problem)
    assert result.status is PlanStatus.EXACT_SOLUTION
    assert result.stats["margin_used"] == pytest.approx(0.1)
    assert verify(problem, result.plan).min_clearance >= 0.1 - 1e-6
    override = plan(problem, margin=0.0)
    assert override.stats["margin_used"] == 0.0


def test_margin_falls_back_to_the_largest_that_works_and_says_so():
    problem = paper_problem((2.1, 0.0, 1.5, 0.0), margin=0.3)  # 0.1 from box 0
    result = plan(problem)
    assert result.status is PlanStatus.EXACT_SOLUTION
    used = result.stats["margin_used"]
    assert 0.0 < used < 0.1 and "preferred 0.3" in result.message
    assert verify(problem, result.plan).min_clearance >= used - 1e-6


def test_milp_fallback_when_the_lps_give_up():
    # No LP horizon allowed that can work: the multirate MILP must still solve it.
    problem = paper_problem((2.5, 0.0, 2.5, 0.0))
    result = plan(problem, max_up=0, max_down=0, estimate_scale=0.2)
    assert result.status is PlanStatus.EXACT_SOLUTION and result.stats["method"] == "milp"
    assert verify(problem, result.plan).ok


def test_serpentine_field_takes_the_lp_path():
    # Three walls to weave around: a route with six corners, timed well above its estimate.
    boxes = (Box(1.0, 1.4, 0.0, 4.2), Box(2.4, 2.8, 0.8, 5.0), Box(3.6, 4.0, 0.0, 4.2))
    problem = Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                      Target(Box(4.2, 5.0, 0.0, 0.8), 0.1), np.array([0.5, 0.0, 0.5, 0.0]),
                      margin=0.1)
    result = plan(problem)
    assert result.status is PlanStatus.EXACT_SOLUTION and result.stats["method"] == "lp"
    verdict = verify(problem, result.plan)
    assert verdict.ok and verdict.min_clearance >= 0.1 - 1e-6


def test_the_lp_solver_prints_nothing():
    """HiGHS (highspy) is silenced before its first use: `plan --json` owns stdout."""
    code = ("import numpy as np; from ras_mav.planning.axis_lp import solve_axis; "
            "lo = np.full(52, 0.0); hi = np.full(52, 5.0); lo[-2:] = 4.0; "
            "print('u' if solve_axis(0.5, 0.0, lo, hi, 50, 0.1, 1.0, 1.0, 0.1) is not None "
            "else 'none', end='')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout == "u"
