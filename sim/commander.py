"""COMMAND_LONG / COMMAND_INT handling: every command gets a result, unknown ones UNSUPPORTED.

NaN parameters are tolerated: a NaN where a value is optional means "use the default"
(MAVSDK sends param4 = NaN with NAV_LAND and NaN altitudes with NAV_TAKEOFF).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mav2

from .autopilot import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    FlightController,
)
from .streams import MessageFactory, StreamSchedule

FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces (MAVLink common.xml)


@dataclass
class CommandOutcome:
    """The ACK result plus any messages to send to the requester after the ACK."""

    result: int
    replies: list[mav2.MAVLink_message] = field(default_factory=list)


def _finite(x: float, default: float) -> float:
    return x if math.isfinite(x) else default


class Commander:
    """Dispatches commands to the flight controller and the stream schedule."""

    def __init__(
        self,
        fc: FlightController,
        schedule: StreamSchedule,
        factory: MessageFactory,
        home_alt_m: float,
        takeoff_floor: bool = False,
    ) -> None:
        self.fc = fc
        self.schedule = schedule
        self.factory = factory
        self.home_alt_m = home_alt_m
        self.takeoff_floor = takeoff_floor

    def _takeoff_height(self, alt: float) -> float:
        """Height above home for NAV_TAKEOFF param 7 (PX4: AMSL; ArduPilot: relative).

        With the floor on, as PX4's navigator takeoff.cpp: MIS_TAKEOFF_ALT is the minimum, a
        lower request is raised to it ("Using minimum takeoff altitude", critical when more
        than 0.1 m below), and a missing altitude takes it (the same text, as info).
        """
        fc = self.fc
        floor_m = fc.params["MIS_TAKEOFF_ALT"]
        if not math.isfinite(alt):
            if self.takeoff_floor:
                fc.announce(
                    f"Using minimum takeoff altitude: {floor_m:.2f} m", mav2.MAV_SEVERITY_INFO
                )
            return floor_m
        height = alt - self.home_alt_m if fc.persona.takeoff_alt_is_amsl else alt
        if self.takeoff_floor and height < floor_m:
            if height < floor_m - 0.1:
                fc.announce(
                    f"Using minimum takeoff altitude: {floor_m:.2f} m", mav2.MAV_SEVERITY_CRITICAL
                )
            height = floor_m
        return height

    def handle(
        self,
        command: int,
        params: Sequence[float],
        t_s: float,
        schedule: StreamSchedule | None = None,
    ) -> CommandOutcome:
        """Run one command (params p1..p7, NaN allowed) at vehicle time ``t_s``.

        ``schedule`` is the stream table of the link the command came in on (PX4: a
        SET_MESSAGE_INTERVAL changes the rate on that link only); default the onboard link's.
        """
        p = [float(x) for x in params]
        fc = self.fc
        sched = schedule if schedule is not None else self.schedule
        if command == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _finite(p[1], 0.0) == FORCE_MAGIC
            arm = _finite(p[0], 0.0)
            if arm == 1.0:
                return CommandOutcome(fc.arm(t_s, force))
            if arm == 0.0:
                return CommandOutcome(fc.disarm(t_s, force))
            return CommandOutcome(MAV_RESULT_DENIED)
        if command == mav2.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(x) for x in p[:3]):
                return CommandOutcome(MAV_RESULT_DENIED)
            mode = fc.persona.mode_from_set_mode(p[0], p[1], p[2])
            if mode is None:
                return CommandOutcome(MAV_RESULT_UNSUPPORTED)
            return CommandOutcome(fc.set_mode(mode, t_s))
        if command == mav2.MAV_CMD_NAV_TAKEOFF:
            if not fc.armed:
                return CommandOutcome(fc.takeoff(t_s, 0.0))  # refused: not armed
            height = self._takeoff_height(p[6])
            if not 0.1 <= height <= 1000.0:
                return CommandOutcome(MAV_RESULT_DENIED)
            return CommandOutcome(fc.takeoff(t_s, height))
        if command == mav2.MAV_CMD_NAV_LAND:
            return CommandOutcome(fc.land(t_s))
        if command == mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return CommandOutcome(fc.set_mode(fc.persona.mode(fc.persona.rtl_mode), t_s))
        if command == mav2.MAV_CMD_NAV_LOITER_UNLIM:
            return CommandOutcome(fc.set_mode(fc.persona.mode(fc.persona.hold_mode), t_s))
        if command == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]) or not math.isfinite(p[1]):
                return CommandOutcome(MAV_RESULT_DENIED)
            ok = sched.set_interval_us(int(p[0]), p[1], t_s)
            return CommandOutcome(MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        if command == mav2.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return CommandOutcome(MAV_RESULT_DENIED)
            mid = int(p[0])
            reply = self.factory.mav.message_interval_encode(
                mid & 0xFFFF, sched.interval_us(mid) if sched.can_build(mid) else 0
            )
            return CommandOutcome(MAV_RESULT_ACCEPTED, [reply])
        if command in (mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            if command == mav2.MAV_CMD_REQUEST_MESSAGE:
                if not math.isfinite(p[0]):
                    return CommandOutcome(MAV_RESULT_DENIED)
                mid = int(p[0])
            msg = self.factory.build(mid, t_s) if 0 <= mid < 1 << 24 else None
            if msg is None:
                return CommandOutcome(MAV_RESULT_DENIED)
            return CommandOutcome(MAV_RESULT_ACCEPTED, [msg])
        if command == mav2.MAV_CMD_DO_SET_HOME:
            return CommandOutcome(MAV_RESULT_DENIED)
        if command == mav2.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return CommandOutcome(MAV_RESULT_UNSUPPORTED)
        if command == mav2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return CommandOutcome(MAV_RESULT_TEMPORARILY_REJECTED)
        return CommandOutcome(MAV_RESULT_UNSUPPORTED)
