"""The paper's baseline planners (astar, prm, apf) on seeded maps of every family: solved and
verified by the independent verifier, or (apf) a failure reported as such; PRM's roadmap
reused across queries; exact steering and lattice; honest statuses."""

from dataclasses import replace

import numpy as np
import pytest

from ras_mav import maps
from ras_mav.model import Box
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.planning.prm import roadmap_for, steer_inputs
from ras_mav.verify import verify

SMALL = {"random-boxes": dict(size=10, count=15), "forest": dict(size=8, count=30),
         "corridors": dict(size=8), "maze": dict(size=6), "large": dict(size=30, count=60),
         "mission": dict(name="paper")}
APF_FAILS = {"corridors"}  # the doors alternate: the field pulls into the wall below the goal


def _solve(name, problem, seed=0, **params):
    spec = registry.get(name)
    return spec.solve(problem, spec.make_params(params), np.random.default_rng(seed),
                      StopCondition(time_limit_s=60.0))


@pytest.mark.parametrize("family", sorted(SMALL))
@pytest.mark.parametrize("name", ["astar", "prm", "apf"])
def test_family_plans_and_verifies(name, family):
    problem = maps.make_map(family, 2, **SMALL[family])
    result = _solve(name, problem)
    if name == "apf" and family in APF_FAILS:
        assert result.status is PlanStatus.FAILURE and result.plan is None
        assert result.stats["local_minimum"] and "local minimum near" in result.message
        return
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    verdict = verify(problem, result.plan)
    assert verdict.ok, verdict.first_violation
    assert verdict.min_clearance >= problem.margin - 1e-9  # the margin is kept
    assert np.allclose(result.plan.states[-1][[1, 3]], 0.0, atol=1e-9)  # at rest
    assert result.plan.duration_s >= maps.lower_bound_s(problem) - 1e-9
    again = _solve(name, problem, seed=0)
    assert np.array_equal(result.plan.inputs, again.plan.inputs)


@pytest.mark.parametrize("name", ["astar", "prm", "apf"])
def test_invalid_start(name):
    problem = maps.make_map("mission", name="paper").with_start(np.array([1.5, 0, 1.5, 0]))
    assert _solve(name, problem).status is PlanStatus.INVALID_START


@pytest.mark.parametrize("name", ["astar", "prm", "apf"])
def test_moving_start_is_braked_then_planned(name):
    problem = maps.make_map("random-boxes", 3, size=10, count=10).with_start(
        np.array([0.5, 0.6, 0.5, 0.3]))
    result = _solve(name, problem)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    assert verify(problem, result.plan).ok


def test_astar_budget_is_a_timeout_not_a_proof():
    problem = maps.make_map("random-boxes", 1, size=20, count=100)
    result = _solve("astar", problem, max_expansions=5)
    assert result.status is PlanStatus.TIMEOUT and result.plan is None


def test_enclosed_target_is_infeasible_before_the_search():
    base = maps.make_map("mission", name="paper")
    walls = (Box(3.5, 5.0, 3.5, 3.7), Box(3.5, 3.7, 3.7, 5.0))
    problem = replace(base, unsafe=walls)
    for name in ("astar", "prm", "apf"):  # the geometric check answers before any search
        result = _solve(name, problem)
        assert result.status is PlanStatus.INFEASIBLE, (name, result.message)
        assert "target not reachable: enclosed by boxes 0, 1" in result.message, result.message


def test_apf_local_minimum_is_counted():
    # The classic field (no swirl) on the paper's mission: the box at [1,2]² sits squarely
    # between the start (0.5, 0.5) and the goal, so the field stalls in front of its corner.
    problem = maps.make_map("mission", name="paper")
    result = _solve("apf", problem, swirl=0.0)
    assert result.status is PlanStatus.FAILURE and result.stats["local_minimum"]


def test_prm_roadmap_built_once_and_reused():
    problem = maps.make_map("forest", 4, size=8, count=30)
    first = _solve("prm", problem)
    other = _solve("prm", problem.with_start(np.array([4.0, 0, 0.4, 0])))
    assert other.status is PlanStatus.EXACT_SOLUTION and other.stats["roadmap_reused"]
    assert other.stats["build_time_s"] == 0.0 and other.stats["query_time_s"] >= 0.0
    assert first.stats["roadmap_build_time_s"] == other.stats["roadmap_build_time_s"]
    rm, reused = roadmap_for(problem, registry.get("prm").make_params({}))
    assert reused and len(rm.nodes) >= 300


@pytest.mark.parametrize("d", [(0.0, 0.05), (3.0, -1.2), (-0.7, 0.7), (12.3, 0.0)])
def test_prm_steering_is_exact_and_straight(d):
    problem = maps.make_map("mission", name="paper")
    dyn = problem.dynamics
    p0, p1 = np.array([0.5, 0.5]), np.array([0.5, 0.5]) + np.array(d)
    u = steer_inputs(p0, p1, dyn)
    assert np.all(np.abs(u) <= dyn.u_max + 1e-12)
    states = dyn.rollout(np.array([p0[0], 0, p0[1], 0]), u)
    assert np.allclose(states[-1], [p1[0], 0, p1[1], 0], atol=1e-9)
    assert np.all(np.abs(states[:, [1, 3]]) <= dyn.v_max + 1e-9)
    # On the segment: the cross product with its direction is zero at every sample.
    rel = states[:, [0, 2]] - p0
    assert np.allclose(rel[:, 0] * d[1] - rel[:, 1] * d[0], 0.0, atol=1e-9)
