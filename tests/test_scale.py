"""route-lp on seeded maps of every family (small sizes): planned, verified, at the mission's
margin; the margin rule on a slot just wide enough for it and one just too narrow; the
verifier's spatial filter agrees with a box-by-box check."""

import numpy as np
import pytest

from ras_mav.maps import make_map
from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry, route
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.verify import check_trajectory, verify

SPEC = registry.get("route-lp")


def plan(problem):
    return SPEC.solve(problem, SPEC.make_params({}), np.random.default_rng(0),
                      StopCondition(time_limit_s=60.0))


@pytest.mark.parametrize("family,size,count", [("random-boxes", 10, 20), ("forest", 6, 20),
                                               ("corridors", 8, 3), ("maze", 0, -1)])
def test_each_family_plans_verified_at_the_mission_margin(family, size, count):
    p = make_map(family, seed=1, size=size, count=count)
    res = plan(p)
    assert res.status is PlanStatus.EXACT_SOLUTION, res.message
    v = verify(p, res.plan)
    assert v.ok and res.stats["margin_used"] == p.margin == 0.1
    assert v.min_clearance >= 0.1 - 1e-6



@pytest.mark.parametrize("family,seed,size,count", [("maze", 5, 0, -1), ("maze", 9, 0, -1),
                                                    ("forest", 3, 20, 200)])
def test_the_margin_is_kept_where_the_last_step_or_a_late_horizon_decides(family, seed, size,
                                                                          count):
    """Maze seeds 5 and 9: the target cell overlaps a wall's margin, and the braking step
    after the reach sample braked into it (margin fell to 0). Forest seed 3: the route's
    timing fits only at 1.4 N0, past the upward search's old reach (fell to 0.05)."""
    p = make_map(family, seed=seed, size=size, count=count)
    res = plan(p)
    assert res.status is PlanStatus.EXACT_SOLUTION, res.message
    assert res.stats["margin_used"] == 0.1, res.message
    v = verify(p, res.plan)
    assert v.ok and v.min_clearance >= 0.1 - 1e-6

def slot(width):
    """A wall across a 5x5 field at y in [2, 2.5] with one slot of `width` at x = 2.5."""
    walls = (Box(0.0, 2.5, 2.0, 2.5), Box(2.5 + width, 5.0, 2.0, 2.5))
    return Problem(DoubleIntegrator(), Box(0, 5, 0, 5), walls, Target(Box(4, 5, 4, 5)),
                   np.array([0.5, 0.0, 0.5, 0.0]), margin=0.1)


def test_the_margin_rule_on_a_slot_just_wide_enough_and_just_too_narrow():
    need = 2 * (0.1 + route.route_clearance(DoubleIntegrator()))  # the rule: 0.2225 wide
    wide = plan(slot(need + 0.001))
    assert wide.status is PlanStatus.EXACT_SOLUTION and wide.stats["margin_used"] == 0.1
    assert verify(slot(need + 0.001), wide.plan).min_clearance >= 0.1 - 1e-6
    narrow = plan(slot(need - 0.001))
    assert narrow.status is PlanStatus.EXACT_SOLUTION
    assert narrow.stats["margin_used"] == 0.05  # the next rung, without a search at 0.1
    assert "enclosed by boxes 0, 1" in narrow.stats["margins_skipped"]["0.1"]
    assert "does not work: target not reachable" in narrow.message


def test_the_verifier_filter_agrees_with_checking_every_box():
    p = make_map("random-boxes", seed=3, size=10, count=25)
    res = plan(p)
    v = verify(p, res.plan)
    assert v.ok
    # the path against one grown box alone, and among all the others: the same first touch
    x, u = res.plan.states, res.plan.inputs
    wide = p.with_margin(0.0)
    touched = 0
    for b in p.unsafe[:10]:
        grown = Box(b.x_lo - 0.3, b.x_hi + 0.3, b.y_lo - 0.3, b.y_hi + 0.3)
        alone = check_trajectory(
            Problem(wide.dynamics, wide.field, (grown,), wide.target, wide.x0), x, u, 0.1)
        together = check_trajectory(
            Problem(wide.dynamics, wide.field, (*p.unsafe, grown), wide.target, wide.x0),
            x, u, 0.1)
        a, t = alone.checks["avoid_between"], together.checks["avoid_between"]
        assert (a.ok, a.first_step) == (t.ok, t.first_step)
        assert together.min_clearance == pytest.approx(min(alone.min_clearance, v.min_clearance),
                                                       abs=1e-12)
        touched += not a.ok
    assert touched > 0  # the grown boxes do reach the path: the filter was exercised
