"""The hover before the transit: measure the air (flight/air_estimate.py) and, when it is
stronger than the mission declared, re-budget for the measured air: plan the mission again
with that air's margin and headroom and a settle point deep in the target; or, when that
air leaves too little acceleration to plan with (or no plan keeps its margin), do not
start the transit: descend over the hover point and abort with the one-line reason (the
executive then lands there)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ras_mav.flight.air_estimate import HOVER_S, AirEstimate, estimate_air
from ras_mav.flight.ending import descend_over
from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.vehicle import Vehicle
from ras_mav.flight.watchdog import Abort
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.planning import registry, solve_mission
from ras_mav.planning.robust import Budget, budget_for
from ras_mav.record import schemas
from ras_mav.setpoints import VehicleLimits

MIN_HEADROOM = 0.1  # share of u_max below which the measured air leaves nothing to fly with
#                    (measured: 0.5 % stretched a 2 s transit to 450 s)
DEEP_SETTLE_SHARE = 0.8  # of the target's smaller half-width, in air stronger than declared


def deep_settle_margin(m: Mission) -> float:
    """The settle margin for air stronger than declared: as deep as the target allows (a
    settle box DEEP_SETTLE_SHARE of the way to its middle), never less than the mission's.
    The stay's room is the settle margin, and the measured air is a partial picture (the
    hover shows neither the wind nor the lag)."""
    b = m.problem.target.box
    half = 0.5 * min(b.x_hi - b.x_lo, b.y_hi - b.y_lo)
    return max(m.settle_margin, DEEP_SETTLE_SHARE * half)


@dataclass(frozen=True)
class Rebudget:
    """The flight's budget, mission (with the measured air and its headroom) and plan."""

    budget: Budget
    mission: Mission
    plan: Plan
    estimate: AirEstimate


def hover(v: Vehicle, topics: FlightTopics,
          budget: Budget) -> tuple[np.ndarray, AirEstimate | None]:
    """Hold the current position HOVER_S (offboard, with the acceleration correction) and
    estimate the air from the states reported meanwhile; (the hold point, the estimate)."""
    point = v.state("air").pos_ned_m.copy()
    v.off.accel_feedback = v.accel_correction
    v.off.set_hold(point, "air")
    t0 = v.tel.clock.now()
    end = t0 + HOVER_S
    v.watch(lambda: v.tel.clock.now() >= end, HOVER_S + 5.0, "air")
    states = [s for s in topics.states if t0 <= s.t_s <= end]
    assert budget.loop is not None
    est = estimate_air(np.array([s.t_s for s in states]),
                       np.array([s.pos_ned_m for s in states]).reshape(-1, 3),
                       np.array([s.vel_ned_mps for s in states]).reshape(-1, 3), point,
                       budget.air, budget.loop)
    return point, est


def measured_air(m: Mission, budget: Budget, plan: Plan, limits: VehicleLimits, v: Vehicle,
                 topics: FlightTopics, enter: Callable[[str], None]) -> Rebudget | None:
    """The hover and its consequence: None when the air is within the declared (or could
    not be measured), a Rebudget when the mission was planned again for the measured air;
    Abort (after descending over the hover point) when no plan holds that air."""
    if not budget.robust:
        return None
    enter("air")
    point, est = hover(v, topics, budget)
    if est is None:
        topics.say("air: too few states in the hover to measure it: flying the declared "
                   "budget", schemas.WARNING)
        return None
    topics.say(est.describe(), schemas.WARNING if est.stronger else schemas.INFO)
    if not est.stronger:
        return None
    mm = replace(m, flight=replace(m.flight, air=est.air))
    assert budget.loop is not None
    new = budget_for(mm, limits.accel_max_mps2, budget.loop.autopilot)
    why = "" if new.head is None else (
        f"the measured air leaves no acceleration to plan with ({new.head.describe()})")
    if new.feasible and new.headroom < MIN_HEADROOM:
        why = (f"the measured air leaves {100 * new.headroom:.1f} % of the vehicle's "
               f"acceleration to plan with (less than {100 * MIN_HEADROOM:.0f} %: the plan "
               "would crawl)")
    result = None
    if new.feasible and new.headroom >= MIN_HEADROOM:
        mm = replace(mm, flight=replace(mm.flight, headroom=new.headroom),
                     settle_margin=deep_settle_margin(m))
        name = plan.planner if plan.planner in registry.names() else None
        result = solve_mission(mm, planner=name, seed=plan.seed, x0=plan.x0)
        if result.plan is None:
            why = (f"no plan keeps the measured air's margin {new.margin_field:.3f}: "
                   f"{result.message}")
    if result is None or result.plan is None:
        descend_over(v, topics, point, enter)
        raise Abort(f"air stronger than declared (noise {est.noise_pos_m:.3f} m, gust "
                    f"{est.gust_mps2:.2f} m/s² against {est.declared.noise_pos_m:g} m, "
                    f"{est.declared.gust_mps2:g} m/s²): {why}; not starting the transit")
    for line in new.lines():
        topics.say(f"re-budgeted for the measured air: {line}", schemas.WARNING)
    _record(topics, m, result.plan, est)
    return Rebudget(new, mm, result.plan, est)


def _record(topics: FlightTopics, m: Mission, plan: Plan, est: AirEstimate) -> None:
    """The new plan on /plan/replan (before the stream: no stream time), for analyze."""
    topics.rec.message(schemas.PLAN_REPLAN, {
        "t_s": None, "t_mono_ns": topics.clock.monotonic_ns(), "action": "replan",
        "reason": est.describe(), "planner": plan.planner, "start": plan.states[0],
        "states": plan.states, "reach_index": plan.reach_index,
        "pos_ned_m": m.frame.to_ned(plan.states[:, [0, 2]])})
