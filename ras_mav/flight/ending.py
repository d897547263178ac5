"""The end of a completed flight: hold where the plan ended, or land and disarm."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.vehicle import Vehicle
from ras_mav.record import schemas

FINAL_HEIGHT_M = 0.3  # an offboard descent ends this high above home, then LAND
DESCENT_SPEED_MPS = 0.7  # for the descent's time limit (PX4's MPC_Z_VEL_MAX_DN is 1)


def descend_over(v: Vehicle, topics: FlightTopics, point_ned_m: np.ndarray,
                 enter: Callable[[str], None]) -> None:
    """Descend in offboard over `point_ned_m` (the settle point) to FINAL_HEIGHT_M: the
    autopilot's LAND holds where it starts, so a vehicle that the gusts have pushed off the
    settle point would otherwise land from there and drift on (measured: left the target
    during the landing in moderate air), while the offboard hold keeps pulling it back."""
    enter("descend")
    p = np.asarray(point_ned_m, float).copy()
    height = -float(p[2])
    if height <= FINAL_HEIGHT_M:
        return
    p[2] = -FINAL_HEIGHT_M
    v.off.set_hold(p, "descend")
    v.watch(v.reached(lambda st: abs(st.pos_ned_m[2] - p[2]) < 0.1
                      and abs(st.vel_ned_mps[2]) < 0.2),
            (height - FINAL_HEIGHT_M) / DESCENT_SPEED_MPS + 5.0, "descend", strict=False)
    topics.say(f"descended over the settle point to {FINAL_HEIGHT_M:g} m")


def land_or_hold(v: Vehicle, topics: FlightTopics, hold: bool,
                 enter: Callable[[str], None], over_ned_m: np.ndarray | None = None) -> None:
    """Hold (the autopilot's hold mode) when `hold`, else land and wait for the disarm;
    with `over_ned_m`, descend over it in offboard first (descend_over)."""
    if hold:
        enter("hold")
        topics.say(f"holding ({v.action.hold()})")
        return
    if over_ned_m is not None:
        descend_over(v, topics, over_ned_m, enter)
    enter("land")
    r = v.action.land()
    if not r.ok:
        topics.say(f"land: {r}", schemas.WARNING)
        return
    v.land_and_disarm()
    enter("done")
    topics.say("landed and disarmed")
