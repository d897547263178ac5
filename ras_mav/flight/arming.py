"""Arming: from a mode that allows it (a landed PX4 sits in LAND, which does not)."""

from __future__ import annotations

from collections.abc import Callable

from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.transit_phase import arming_mode
from ras_mav.flight.vehicle import Vehicle
from ras_mav.flight.watchdog import Abort
from ras_mav.link.action import ActionResult


def refused(what: str, r: ActionResult) -> Abort:
    """The Abort for a command the vehicle refused, in one line."""
    return Abort(f"vehicle refused {what}: {r.result.lower().replace('_', ' ')}")


def arm(v: Vehicle, topics: FlightTopics, enter: Callable[[str], None]) -> None:
    """Switch to a mode that allows arming if needed, enter the arm phase, arm (confirmed)."""
    want, was = arming_mode(v.tel.modes), v.tel.mode
    if was != want:
        r = v.action.set_mode(want)
        if not r.ok:
            raise refused(f"mode {want} (to arm in)", r)
        topics.say(f"mode {was or '?'} -> {want}, a mode that allows arming")
    enter("arm")
    r = v.confirmed(v.action.arm(), lambda t: t.armed, 2.0)
    if not r.ok:
        raise refused("to arm", r)
