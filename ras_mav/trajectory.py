"""Trajectory helpers beside the compiler: the plan compiled within the headroom, and the
transit (transit.py) and the plan compiled as one stream."""

from __future__ import annotations

import dataclasses

from ras_mav.compiler import compile_plan
from ras_mav.frames import FieldFrame
from ras_mav.plan import Plan
from ras_mav.setpoints import SetpointStream, VehicleLimits
from ras_mav.transit import Transit, join


def compile_with_headroom(plan: Plan, frame: FieldFrame, limits: VehicleLimits,
                          headroom: float) -> SetpointStream:
    """Compile within a share `headroom` of the vehicle's acceleration limit, so that the
    autopilot and the path follower still have authority to correct errors: a
    near-time-optimal plan runs at the limit (measured: 0.6 m tracking error into a box
    without it)."""
    budget = VehicleLimits(limits.accel_max_mps2 * headroom, limits.speed_max_mps)
    return compile_plan(plan, frame, budget)


def transit_stream(transit: Transit, plan: Plan, frame: FieldFrame, limits: VehicleLimits,
                   headroom: float) -> SetpointStream:
    """Transit and plan compiled as one stream (one stretch, so the transit ends on the
    plan's first setpoint at its velocity), its times shifted so that the plan's start is
    t_s = 0: the transit's setpoints have negative stream times, and the stream's duration,
    reach time and everything after 0 are those of the plan alone."""
    s = compile_with_headroom(join(transit, plan), frame, limits, headroom)
    lead_s = transit.duration_s * s.stretch  # on a setpoint unless stretched (then between)
    return dataclasses.replace(s, t_s=s.t_s - lead_s, reach_t_s=s.reach_t_s - lead_s)
