"""The end of a completed flight: hold where the plan ended, or land and disarm."""

from __future__ import annotations

from collections.abc import Callable

from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.vehicle import Vehicle
from ras_mav.record import schemas


def land_or_hold(v: Vehicle, topics: FlightTopics, hold: bool,
                 enter: Callable[[str], None]) -> None:
    """Hold (the autopilot's hold mode) when `hold`, else land and wait for the disarm."""
    if hold:
        enter("hold")
        topics.say(f"holding ({v.action.hold()})")
        return
    enter("land")
    r = v.action.land()
    if not r.ok:
        topics.say(f"land: {r}", schemas.WARNING)
        return
    v.land_and_disarm()
    enter("done")
    topics.say("landed and disarmed")
