"""Impossible missions are answered by the geometric check before any search, by every
planner: a target inside a box, a target walled in, a start walled in; a narrow but open
gap is not mistaken for a wall, and the margin ladder skips margins that wall it off."""

import numpy as np
import pytest

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition, margin_ladder
from ras_mav.planning.feasibility import classify, unreachable_reason

FIELD = Box(0.0, 5.0, 0.0, 5.0)
TARGET = Target(Box(4.0, 5.0, 4.0, 5.0))
OTHER = (Box(1.0, 2.0, 1.0, 2.0), Box(0.0, 0.5, 2.5, 3.0))  # boxes 0 and 2: not in the way
# boxes 1, 3, 4 wall the target's corner off (1 and 3 do not meet: 4 closes the corner)
WALL = (Box(3.0, 3.4, 3.6, 5.0), Box(3.6, 5.0, 3.0, 3.4), Box(3.0, 3.7, 3.0, 3.7))


def problem(boxes, x0=(0.5, 0.0, 0.5, 0.0), margin=0.0):
    return Problem(DoubleIntegrator(), FIELD, tuple(boxes), TARGET, np.array(x0, float),
                   margin=margin)


def walled():
    return problem([OTHER[0], WALL[0], OTHER[1], WALL[1], WALL[2]])


def test_target_inside_a_box():
    p = problem([*OTHER, Box(3.8, 5.0, 3.8, 5.0)])
    assert unreachable_reason(p) == "target inside box 2"


def test_target_covered_by_several_boxes():
    p = problem([Box(3.5, 4.5, 3.5, 5.0), Box(4.5, 5.0, 3.5, 5.0)])
    assert unreachable_reason(p) == "target covered by boxes 0, 1"


def test_walled_in_target_names_its_walls():
    assert unreachable_reason(walled()) == ("target not reachable: enclosed by boxes 1, 3, 4 "
                                            "and the field's edge")


def test_walled_in_start_is_named_as_such():
    p = problem([Box(0.0, 1.0, 1.0, 1.2), Box(1.0, 1.2, 0.0, 1.2)])
    assert unreachable_reason(p) == ("target not reachable: start enclosed by boxes 0, 1 "
                                     "and the field's edge")


def test_a_narrow_open_gap_is_not_a_wall_but_a_closed_corner_is():
    gap = problem([Box(3.0, 3.4, 3.6, 5.0), Box(3.6, 5.0, 3.0, 3.4), Box(3.0, 3.5, 3.0, 3.5)])
    assert unreachable_reason(gap) is None  # a 0.1-wide diagonal slot stays open
    corner = problem([Box(3.0, 4.0, 4.0, 5.0), Box(4.0, 5.0, 3.0, 4.0)])
    assert unreachable_reason(corner) is not None  # closed boxes meeting at one point
    assert classify(gap).test != "geometry"


@pytest.mark.parametrize("name", registry.names())
def test_every_planner_answers_infeasible_with_the_reason(name):
    spec = registry.get(name)
    for p, reason in ((problem([*OTHER, Box(3.8, 5.0, 3.8, 5.0)]), "target inside box 2"),
                      (walled(), "target not reachable: enclosed by boxes 1, 3, 4")):
        res = spec.solve(p, spec.make_params({}), np.random.default_rng(0),
                         StopCondition(time_limit_s=30.0))
        assert res.status is PlanStatus.INFEASIBLE
        assert res.message.startswith(reason) and res.stats["feasibility"] == "geometry"


def test_the_margin_ladder_skips_a_margin_that_walls_the_target_off():
    # the slots are 0.1 wide: a margin above 0.05 closes them, a smaller one does not
    gap = problem([Box(3.0, 3.4, 3.6, 5.0), Box(3.6, 5.0, 3.0, 3.4), Box(3.0, 3.5, 3.0, 3.5)])
    skipped: dict[float, str] = {}
    offered = [m for m, _ in margin_ladder(gap, 0.12, skipped)]
    assert offered == pytest.approx([0.03, 0.012, 0.0])
    assert sorted(skipped) == pytest.approx([0.06, 0.12])
    assert all("enclosed by" in why for why in skipped.values())
