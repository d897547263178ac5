"""The paper's RRT: plans that the independent verifier accepts, reproducibly."""

from dataclasses import replace

import numpy as np
import pytest

from ras_mav.model import AvoidStrength
from ras_mav.planning import registry, solve_mission
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.planning.rrt_paper import RrtPaperParams
from ras_mav.verify import verify


@pytest.mark.parametrize("seed", range(20))
def test_finds_and_verifies_on_the_paper_mission(paper_mission, seed):
    result = solve_mission(paper_mission, planner="rrt-paper", seed=seed)
    assert result.status is PlanStatus.EXACT_SOLUTION, result.message
    verdict = verify(paper_mission.problem, result.plan)
    assert verdict.ok, verdict.summary_lines()
    assert result.plan.seed == seed and result.plan.mission == "paper"


def test_same_seed_same_plan_and_other_seed_other_plan(paper_mission):
    a = solve_mission(paper_mission, planner="rrt-paper", seed=11).plan
    b = solve_mission(paper_mission, planner="rrt-paper", seed=11).plan
    c = solve_mission(paper_mission, planner="rrt-paper", seed=12).plan
    assert np.array_equal(a.inputs, b.inputs) and np.array_equal(a.states, b.states)
    assert not (a.inputs.shape == c.inputs.shape and np.array_equal(a.inputs, c.inputs))


def test_sample_strength_plans_satisfy_the_papers_spec(paper_problem):
    problem = replace(paper_problem, avoid=AvoidStrength.SAMPLE)
    spec = registry.get("rrt-paper")
    for seed in range(5):
        r = spec.solve(problem, RrtPaperParams(), np.random.default_rng(seed), StopCondition())
        assert r.status.solved
        assert verify(problem, r.plan).ok


def test_steering_respects_the_input_and_velocity_bounds(paper_mission):
    plan = solve_mission(paper_mission, planner="rrt-paper", seed=4).plan
    assert np.max(np.abs(plan.inputs)) <= 1.0 + 1e-12
    assert np.max(np.abs(plan.states[:, [1, 3]])) <= 1.0 + 1e-12


def test_a_tiny_budget_ends_in_timeout_with_the_tree(paper_problem):
    spec = registry.get("rrt-paper")
    r = spec.solve(paper_problem, RrtPaperParams(max_iterations=50), np.random.default_rng(0),
                   StopCondition(max_iterations=50))
    assert r.status is PlanStatus.TIMEOUT and r.plan is None
    assert r.tree is not None and 1 < r.tree.size <= 51
    assert r.stats["iterations"] == 50


def test_invalid_start_is_reported(paper_problem):
    spec = registry.get("rrt-paper")
    r = spec.solve(paper_problem.with_start([1.5, 0, 1.5, 0]), RrtPaperParams(),
                   np.random.default_rng(0), StopCondition())
    assert r.status is PlanStatus.INVALID_START and "box 0" in r.message


def test_strict_goal_and_damping_stay_also_verify(paper_mission):
    for params in (RrtPaperParams(goal="strict", max_iterations=50_000),
                   RrtPaperParams(goal="strict", stay="damping", max_iterations=50_000)):
        r = solve_mission(paper_mission, planner="rrt-paper", params=params, seed=3)
        assert r.status.solved, r.message
        assert verify(paper_mission.problem, r.plan).ok


def test_the_stay_segment_ends_at_rest_inside_the_target(paper_mission):
    plan = solve_mission(paper_mission, planner="rrt-paper", seed=5).plan
    stay = plan.states[plan.reach_index:]
    assert np.all(np.abs(stay[:, [1, 3]]) <= 0.1 + 1e-9)
    assert np.all(np.abs(plan.states[-1, [1, 3]]) <= 1e-9)
    assert np.all((stay[:, 0] >= 4) & (stay[:, 0] <= 5) & (stay[:, 2] >= 4) & (stay[:, 2] <= 5))


def test_a_settle_box_the_rrt_misses_falls_back_to_the_target_and_says_so(paper_mission):
    """Seed 15 finds no rest in the 0.5 x 0.5 settle box in 10,000 iterations: the plan to
    the target's edge is used (the settle point is a preference, like the margin)."""
    r = solve_mission(paper_mission, planner="rrt-paper", seed=15)
    assert r.status is PlanStatus.EXACT_SOLUTION, r.message
    assert "settle point skipped (no node reached the target" in r.message
    assert r.stats["settle_skipped"].startswith("no node reached")
    assert verify(paper_mission.problem, r.plan).ok
    deep = solve_mission(paper_mission, planner="rrt-paper", seed=5)
    assert "settle_skipped" not in deep.stats
