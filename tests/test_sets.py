"""Boxes and the exact parabola-between-samples test."""

import numpy as np
import pytest

from ras_mav.model import Box
from ras_mav.verify import _steps_meet_box

BOX = Box(1.0, 2.0, 1.0, 2.0)


def test_box_is_closed():
    assert BOX.contains(1.0, 1.5) and BOX.contains(2.0, 2.0)
    assert not BOX.contains(0.999999, 1.5)
    assert BOX.distance(0.0, 1.5) == pytest.approx(1.0)
    assert BOX.distance(3.0, 3.0) == pytest.approx(np.sqrt(2))


def test_parabola_cutting_a_corner_whose_samples_are_outside():
    """Both samples lie outside the box; the path between them crosses its corner."""
    tau = 0.1
    for ux, uy in ((0.0, 0.0), (0.5, -0.5), (-1.0, 1.0)):
        px, vx, py, vy = 0.97, 0.9, 1.06, -0.9
        t = np.linspace(0, tau, 4001)
        xs, ys = px + vx * t + 0.5 * ux * t**2, py + vy * t + 0.5 * uy * t**2
        assert not BOX.contains(xs[0], ys[0]) and not BOX.contains(xs[-1], ys[-1])
        assert any(BOX.contains(x, y) for x, y in zip(xs, ys))
        assert BOX.step_touches(px, vx, py, vy, ux, uy, tau)
        states = np.array([[px, vx, py, vy], [xs[-1], vx + ux * tau, ys[-1], vy + uy * tau]])
        assert _steps_meet_box(states, np.array([[ux, uy]]), tau, BOX)[0]
    # The same step shifted 0.05 away from the corner misses.
    assert not BOX.step_touches(0.92, 0.9, 1.01, -0.9, 0.0, 0.0, tau)


def test_touching_a_closed_edge_counts():
    # Moving along y = 2.0 (the top edge) from the left into the box's edge.
    assert BOX.step_touches(0.95, 1.0, 2.0, 0.0, 0.0, 0.0, 0.1)
    assert not BOX.step_touches(0.8, 1.0, 2.0, 0.0, 0.0, 0.0, 0.1)


def test_two_independent_segment_tests_agree_with_dense_sampling():
    """Planner-side root candidates, verifier-side intervals, and dense sampling agree."""
    rng = np.random.default_rng(7)
    tau = 0.1
    disagreements = 0
    checked = 0
    for _ in range(3000):
        px, py = rng.uniform(0.7, 2.3, 2)
        vx, vy = rng.uniform(-1, 1, 2)
        ux, uy = rng.uniform(-1, 1, 2)
        a = BOX.step_touches(px, vx, py, vy, ux, uy, tau)
        states = np.array([[px, vx, py, vy], [0, 0, 0, 0]])
        b = bool(_steps_meet_box(states, np.array([[ux, uy]]), tau, BOX)[0])
        t = np.linspace(0, tau, 801)
        xs, ys = px + vx * t + 0.5 * ux * t**2, py + vy * t + 0.5 * uy * t**2
        dense = bool(np.any((xs >= 1) & (xs <= 2) & (ys >= 1) & (ys <= 2)))
        assert a == b
        # Dense sampling can only miss grazing contacts; never the reverse.
        if dense:
            assert a
        disagreements += a != dense
        checked += 1
    assert disagreements <= checked * 0.01
