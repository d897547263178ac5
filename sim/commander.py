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

FORCE_MAGIC = 21196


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
    ) -> None:
        self.fc = fc
        self.schedule = schedule
        self.factory = factory
        self.home_alt_m = home_alt_m

    def handle(self, command: int, params: Sequence[float], t_s: float) -> CommandOutcome:
        """Run one command (params p1..p7, NaN allowed) at vehicle time ``t_s``."""
        p = [float(x) for x in params]
        fc = self.fc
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
            default_h = fc.params["MIS_TAKEOFF_ALT"]
            alt = p[6]
            if not math.isfinite(alt):
                height = default_h
            elif fc.persona.takeoff_alt_is_amsl:
                height = alt - self.home_alt_m
            else:
                height = alt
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
            ok = self.schedule.set_interval_us(int(p[0]), p[1], t_s)
            return CommandOutcome(MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        if command == mav2.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return CommandOutcome(MAV_RESULT_DENIED)
            mid = int(p[0])
            reply = self.factory.mav.message_interval_encode(
                mid & 0xFFFF, self.schedule.interval_us(mid) if self.schedule.can_build(mid) else 0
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
