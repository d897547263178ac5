"""The one trapezoidal profile (model.profile): its samples end at rest at the length, at
its duration, within the bounds; the per-axis time agrees with the exact discrete bound."""

import numpy as np
import pytest

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.model.profile import Trapezoid, interval_time, min_time_to_rest
from ras_mav.planning.milp import axis_lower_bound


@pytest.mark.parametrize("length,s0", [(0.3, 0.0), (4.0, 0.0), (4.0, 0.7), (0.2, 0.6)])
def test_samples_reach_the_length_at_rest_within_the_bounds(length, s0):
    p = Trapezoid(length, s0, a=1.0, v_max=1.0)
    t = np.linspace(0.0, p.duration_s, 2001)
    s, v, acc = p.sample(t)
    assert s[-1] == pytest.approx(length, abs=1e-9) and v[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.abs(v) <= 1.0 + 1e-12) and np.all(np.abs(acc) <= 1.0)
    # the speed is the derivative of the distance (the samples are one consistent motion)
    assert np.allclose(np.gradient(s, t)[5:-5], v[5:-5], atol=2e-3)
    assert p.duration_s == min_time_to_rest(length, s0, 1.0, 1.0)


def test_interval_time_is_the_continuous_bound_of_the_discrete_minimum():
    dyn = DoubleIntegrator()
    target = Target(Box(4.0, 5.0, 4.0, 5.0))
    for x0 in ([0.5, 0.0, 0.5, 0.0], [2.0, -0.8, 4.5, 0.3], [4.5, 0.9, 1.0, 0.0]):
        p = Problem(dyn, Box(0, 5, 0, 5), (), target, np.array(x0, float))
        t = max(interval_time(x0[0], x0[1], 4.0, 5.0, 1.0, 1.0),
                interval_time(x0[2], x0[3], 4.0, 5.0, 1.0, 1.0))
        n = axis_lower_bound(p)
        assert t - dyn.tau_s <= (n + 1) * dyn.tau_s <= t + 3 * dyn.tau_s
