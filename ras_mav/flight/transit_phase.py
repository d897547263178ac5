"""The flight's side of the transit (ras_mav/transit.py): plan it from a measured vehicle
state, compile it with the plan into the one stream, record both; and the mode to arm in.

Planned in preflight from the point below the vehicle (on the ground, at rest: takeoff is
straight up), so a mission with no safe transit is refused before arming; planned again
from the hover state (with its velocity) if takeoff drifted the vehicle off that point.
"""

from __future__ import annotations

import numpy as np

from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.watchdog import Abort
from ras_mav.link._protocol import ModeMap
from ras_mav.link.telemetry import VehicleState
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.record import schemas
from ras_mav.setpoints import SetpointStream, VehicleLimits
from ras_mav.trajectory import transit_stream
from ras_mav.transit import Transit, plan_transit

REPLAN_DRIFT_M = 0.1  # takeoff drift beyond which the transit is planned again in the air


def planned_stream(m: Mission, plan: Plan, st: VehicleState, limits: VehicleLimits,
                   topics: FlightTopics, moving: bool = False
                   ) -> tuple[Transit, SetpointStream]:
    """The verified transit from the measured position (with the measured velocity if
    `moving`, else at rest) to the plan's start, and transit + plan compiled as one stream;
    both recorded. No safe transit: Abort with the reason."""
    x_from = np.zeros(4)
    x_from[[0, 2]] = m.frame.from_ned(st.pos_ned_m)
    if moving:
        x_from[[1, 3]] = m.frame.vec_from_ned(st.vel_ned_mps)
    transit = plan_transit(m, x_from, plan.x0)
    if isinstance(transit, str):
        raise Abort(f"no safe transit to the plan's start: {transit}")
    topics.transit(transit)
    stream = transit_stream(transit, plan, m.frame, limits, m.flight.headroom)
    topics.stream(stream.to_dict())
    for note in stream.notes:
        topics.say(note, schemas.WARNING)
    return transit, stream


def replanned_if_drifted(m: Mission, plan: Plan, st: VehicleState, stream: SetpointStream,
                         limits: VehicleLimits, topics: FlightTopics
                         ) -> tuple[Transit, SetpointStream] | None:
    """If takeoff drifted the vehicle more than REPLAN_DRIFT_M off the stream's first
    setpoint, the transit planned again from the hover state (the vehicle holds in
    offboard meanwhile); None if no new plan is needed."""
    drift_m = float(np.linalg.norm((st.pos_ned_m - stream.pos_ned_m[0])[:2]))
    if drift_m <= REPLAN_DRIFT_M:
        return None
    topics.say(f"takeoff drifted {drift_m:.2f} m: planning the transit again from the hover "
               "point", schemas.WARNING)
    return planned_stream(m, plan, st, limits, topics, moving=True)


def arming_mode(modes: ModeMap) -> str:
    """A mode that allows arming: ArduPilot arms in GUIDED, the mode it flies in; PX4
    refuses in LAND and RTL (where a landed vehicle sits), so Hold (LOITER)."""
    return "GUIDED" if modes.offboard == "GUIDED" else modes.hold
