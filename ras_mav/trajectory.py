"""Trajectory helpers beside the compiler: the plan compiled within the headroom, and the
transit (transit.py) and the plan compiled as one stream."""

from __future__ import annotations

import dataclasses

import numpy as np

from ras_mav.compiler import compile_plan
from ras_mav.frames import FieldFrame
from ras_mav.model.sets import Box
from ras_mav.plan import Plan
from ras_mav.setpoints import SetpointStream, VehicleLimits
from ras_mav.transit import Transit, join


def compile_with_headroom(plan: Plan, frame: FieldFrame, limits: VehicleLimits,
                          headroom: float) -> SetpointStream:
    """Compile within a share `headroom` of the vehicle's acceleration and speed limits, so
    that the autopilot and the path follower still have authority to correct errors: a
    near-time-optimal plan runs at the limit (measured: 0.6 m tracking error into a box
    without it). The speed share is for PX4's cascaded loop, which overshoots the planned
    speed: on the PX4-like SITL, paper mission, headroom 0.8 on the acceleration alone
    (stretch 1.118) flew peaks |v| 1.034 and |u| 0.993 against the bound 1 (+0.05 in the
    verdict); on both (stretch 1.25) 0.924 and 0.836, the ideal vehicle's margins."""
    budget = VehicleLimits(limits.accel_max_mps2 * headroom, limits.speed_max_mps * headroom)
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


STAY_INSET_M = 0.1  # how far inside the target's edges the stay holds (at most its half-width)


def stay_point(end_xy: np.ndarray, target: Box, frame: FieldFrame,
               inset_m: float = STAY_INSET_M) -> np.ndarray:
    """Where the stay holds (NED, m): the plan's end (field units, (2,)) moved at most
    inset_m inside the target's edges. Plans end on the target's edge (route-lp's paper
    plan 5 mm inside its corner), and a PX4 position loop that settles with a few
    centimetres of overshoot (its velocity integrator) then left the target during the stay
    (measured on the PX4-like SITL under load). The box is convex, so the short move from
    the plan's end to this point stays in the target."""
    m = inset_m / frame.m_per_unit
    mx = min(m, 0.5 * (target.x_hi - target.x_lo))
    my = min(m, 0.5 * (target.y_hi - target.y_lo))
    xy = np.array([np.clip(end_xy[0], target.x_lo + mx, target.x_hi - mx),
                   np.clip(end_xy[1], target.y_lo + my, target.y_hi - my)])
    return frame.to_ned(xy)
