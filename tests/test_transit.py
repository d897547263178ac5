"""The transit to the plan's start (ras_mav/transit.py): planned by the planners, verified,
exact at the start state (with its velocity), joined to the plan, compiled as one stream."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ras_mav.mission import load_mission
from ras_mav.planning import solve_mission
from ras_mav.setpoints import VehicleLimits
from ras_mav.trajectory import transit_stream
from ras_mav.transit import dock_inputs, join, lead_in_steps, plan_transit
from ras_mav.verify import simulate, verify
from tests.conftest import MISSIONS


@pytest.fixture(scope="module")
def framed():
    return load_mission(MISSIONS / "paper-framed.toml")


def test_transit_from_the_target_avoids_every_box_and_ends_on_the_start(framed):
    t = plan_transit(framed, np.array([4.5, 0.0, 4.5, 0.0]), framed.problem.x0)
    assert not isinstance(t, str), t
    assert t.verdict.ok and set(t.verdict.checks) == {"domain", "avoid_samples",
                                                      "avoid_between", "u_bound", "v_bound"}
    assert t.verdict.min_clearance >= framed.problem.margin - 1e-6
    assert np.allclose(t.plan.states[-1], framed.problem.x0, atol=1e-6)
    assert np.allclose(simulate(t.plan.tau_s, t.plan.x0, t.plan.inputs), t.plan.states)
    assert np.max(np.abs(t.plan.inputs)) <= framed.problem.dynamics.u_max + 1e-9


def test_lead_in_ends_at_the_start_with_its_velocity(framed):
    start = np.array([0.5, 0.3, 0.5, 0.3])
    t = plan_transit(framed, np.array([0.5, 0.0, 0.5, 0.0]), start)
    assert not isinstance(t, str), t
    assert np.allclose(t.plan.states[-1], start, atol=1e-6)
    lead = t.plan.inputs[-t.lead_steps:]
    assert lead.mean(axis=0) == pytest.approx([0.3, 0.3], abs=0.01)  # v / (n tau) on average
    assert np.max(np.abs(lead)) <= 0.5  # within the lead-in's share of u_max
    assert t.lead_steps == lead_in_steps(start[[1, 3]], 0.1, 1.0)


def test_no_safe_transit_says_why(framed):
    inside = plan_transit(framed, np.array([1.5, 0.0, 1.5, 0.0]), framed.problem.x0)
    assert inside == "the vehicle is inside unsafe box 0 at (1.500, 1.500)"
    fast = plan_transit(framed, np.array([0.5, 0.0, 0.5, 0.0]), np.array([0.5, 0.8, 0.5, 0.3]))
    assert isinstance(fast, str) and fast.startswith("no safe lead-in")


def test_dock_inputs_are_exact():
    x_from, x_to = np.array([0.31, 0.004, 0.29, -0.002]), np.array([0.5, 0.3, 0.5, 0.1])
    u = dock_inputs(x_from, x_to, 12, 0.1)
    assert np.allclose(simulate(0.1, x_from, u)[-1], x_to, atol=1e-12)


def test_joined_stream_has_the_plan_from_time_zero(framed):
    plan = solve_mission(framed).plan
    assert plan is not None
    t = plan_transit(framed, np.array([4.5, 0.0, 4.5, 0.0]), plan.x0)
    assert not isinstance(t, str)
    joined = join(t, plan)
    whole = dataclasses.replace(framed.problem, x0=joined.x0)
    v = verify(whole, joined)
    for name in ("states", "domain", "avoid_samples", "avoid_between", "u_bound", "v_bound"):
        assert v.checks[name].ok, name  # (reach: this start is already in the target)
    s = transit_stream(t, plan, framed.frame, VehicleLimits(1.0, 1.0), 0.8)
    k0 = int(np.argmin(np.abs(s.t_s)))
    assert s.t_s[0] == pytest.approx(-t.duration_s * s.stretch)
    assert abs(s.t_s[k0]) <= 0.5 / s.rate_hz  # stretched: 0 may fall between two setpoints
    at0 = [np.interp(0.0, s.t_s, s.pos_ned_m[:, i]) for i in range(3)]
    assert at0 == pytest.approx(framed.frame.to_ned(plan.x0[[0, 2]]), abs=1e-4)
    assert s.duration_s == pytest.approx(plan.duration_s * s.stretch, abs=1.0 / s.rate_hz)


def test_transit_from_a_moving_hover_state(framed):
    """Re-planned in the air (takeoff drift): from the measured state with its velocity."""
    x_from = np.array([4.4, -0.2, 4.5, 0.1])
    t = plan_transit(framed, x_from, framed.problem.x0)
    assert not isinstance(t, str), t
    assert np.allclose(t.plan.states[0], x_from) and np.allclose(t.plan.states[-1],
                                                                  framed.problem.x0, atol=1e-6)


def test_flown_avoid_covers_the_airborne_time_before_the_plan(framed):
    """A track that crosses box 0 before the plan's start (t < 0, armed) fails avoid there;
    reach and stay are judged from t = 0 on; the violation's state is an airborne sample."""
    from ras_mav.flight.verdict import FlownWindow, flown_verdict

    t = np.linspace(-4.0, 3.0, 701)
    x = np.where(t < 0, 1.5 + 0.0 * t, 4.5)  # in box 0 (1..2 x 1..2) before 0, then target
    y = np.where(t < 0, 1.5 + 0.0 * t, 4.5)
    pos = framed.frame.to_ned(np.column_stack([x, y]))
    vel = np.zeros_like(pos)
    mission_only = flown_verdict(framed, t, pos, vel, FlownWindow(0.0, 3.0, 0.1))
    assert mission_only.verdict.checks["avoid_samples"].ok  # the old window: blind to it
    judged = flown_verdict(framed, t, pos, vel, FlownWindow(0.0, 3.0, 0.1, -4.0, 3.0))
    c = judged.verdict.checks["avoid_samples"]
    assert not c.ok and c.first_time_s == pytest.approx(-4.0)
    assert judged.verdict.checks["reach"].ok and judged.verdict.checks["stay"].ok
    on = judged.for_check("avoid_samples")
    assert on.samples[c.first_step][[0, 2]] == pytest.approx([1.5, 1.5])
    assert judged.verdict.min_clearance == 0.0
    assert FlownWindow.from_extra(judged.verdict.extra) == FlownWindow(0.0, 3.0, 0.1, -4.0, 3.0)


def test_transit_from_a_hover_outside_the_field(framed):
    """In wind the takeoff drifts: a vehicle hovering 0.12 west of the paper's field edge
    (measured in moderate air from the (0.2, 2.5) start) still gets its verified transit,
    in the field grown to hold it; the mission part is judged in the real field."""
    start = np.array([0.2, 0.0, 2.5, 0.0])
    t = plan_transit(framed, np.array([-0.12, -0.05, 2.67, 0.12]), start)
    assert not isinstance(t, str), t
    assert t.verdict.ok and np.allclose(t.plan.states[-1], start, atol=1e-6)
    assert t.plan.states[:, 0].min() < 0.0  # it did fly from outside
