"""Autopilot personas: how modes are named, numbered and entered, and the setpoint rules.

The flight controller works with behaviours (hold, offboard, takeoff, land, rtl); a persona
maps its own mode names and MAVLink numbers onto them.

PX4: custom_mode = main_mode << 16 | sub_mode << 24; OFFBOARD needs a live setpoint stream
and an armed vehicle; losing the stream for COM_OF_LOSS_T fails safe to AUTO.LOITER.
ArduPilot (Copter): custom_mode = mode number; setpoints are obeyed in GUIDED only; a
velocity or acceleration target older than GUID_TIMEOUT stops the vehicle in GUIDED.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mav2

MAV_AUTOPILOT_ARDUPILOTMEGA = mav2.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_PX4 = mav2.MAV_AUTOPILOT_PX4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = mav2.MAV_MODE_FLAG_SAFETY_ARMED

# PX4 main / sub mode numbers: src/modules/commander/px4_custom_mode.h (not in the dialect)
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6

HOLD = "hold"
OFFBOARD = "offboard"
TAKEOFF = "takeoff"
LAND = "land"
RTL = "rtl"
ALTCTL = "altctl"  # PX4 Altitude with centred sticks: hold height, no horizontal control
STAB = "stab"  # PX4 Stabilized with centred sticks: level, hover thrust


@dataclass(frozen=True)
class Mode:
    """One autopilot mode: its name as clients decode it, its number and its behaviour."""

    name: str
    custom_mode: int
    behaviour: str


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Persona:
    """Everything that differs between PX4 and ArduPilot."""

    name: str
    autopilot: int
    modes: tuple[Mode, ...]
    initial_mode: str
    offboard_mode: str
    hold_mode: str
    land_mode: str
    takeoff_mode: str
    rtl_mode: str
    setpoint_loss_failsafe: bool  # PX4: leave OFFBOARD when the stream stops
    velocity_target_timeout: bool  # ArduPilot: stop after GUID_TIMEOUT, stay GUIDED
    offboard_needs_stream: bool
    takeoff_alt_is_amsl: bool  # PX4 NAV_TAKEOFF param7 is AMSL, ArduPilot's is relative
    takeoff_needs_mode: str | None = None
    by_name: dict[str, Mode] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_name", {m.name: m for m in self.modes})

    def mode(self, name: str) -> Mode:
        return self.by_name[name]

    def mode_from_custom(self, custom_mode: int) -> Mode | None:
        """The mode whose number is ``custom_mode``; PX4 ignores sub mode when main != AUTO."""
        for m in self.modes:
            if m.custom_mode == custom_mode:
                return m
        if self.autopilot == MAV_AUTOPILOT_PX4 and (custom_mode >> 16) & 0xFF != PX4_MAIN_AUTO:
            main_only = custom_mode & 0x00FF0000
            for m in self.modes:
                if m.custom_mode == main_only:
                    return m
        return None

    def mode_from_set_mode(self, base_mode: float, p2: float, p3: float) -> Mode | None:
        """Decode DO_SET_MODE (param1 base mode, param2/param3 custom main/sub or number)."""
        if not int(base_mode) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if self.autopilot == MAV_AUTOPILOT_PX4:
            return self.mode_from_custom(_px4(int(p2) & 0xFF, int(p3) & 0xFF))
        return self.mode_from_custom(int(p2))


PX4 = Persona(
    name="px4",
    autopilot=MAV_AUTOPILOT_PX4,
    modes=(
        Mode("ALTCTL", _px4(PX4_MAIN_ALTCTL), ALTCTL),
        Mode("POSCTL", _px4(PX4_MAIN_POSCTL), HOLD),
        Mode("OFFBOARD", _px4(PX4_MAIN_OFFBOARD), OFFBOARD),
        Mode("STABILIZED", _px4(PX4_MAIN_STABILIZED), STAB),
        Mode("TAKEOFF", _px4(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF), TAKEOFF),
        Mode("LOITER", _px4(PX4_MAIN_AUTO, PX4_AUTO_LOITER), HOLD),
        Mode("RTL", _px4(PX4_MAIN_AUTO, PX4_AUTO_RTL), RTL),
        Mode("LAND", _px4(PX4_MAIN_AUTO, PX4_AUTO_LAND), LAND),
    ),
    initial_mode="LOITER",
    offboard_mode="OFFBOARD",
    hold_mode="LOITER",
    land_mode="LAND",
    takeoff_mode="TAKEOFF",
    rtl_mode="RTL",
    setpoint_loss_failsafe=True,
    velocity_target_timeout=False,
    offboard_needs_stream=True,
    takeoff_alt_is_amsl=True,
)

ARDUPILOT = Persona(
    name="ardupilot",
    autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=(
        Mode("STABILIZE", mav2.COPTER_MODE_STABILIZE, HOLD),
        Mode("ALT_HOLD", mav2.COPTER_MODE_ALT_HOLD, HOLD),
        Mode("GUIDED", mav2.COPTER_MODE_GUIDED, OFFBOARD),
        Mode("LOITER", mav2.COPTER_MODE_LOITER, HOLD),
        Mode("RTL", mav2.COPTER_MODE_RTL, RTL),
        Mode("LAND", mav2.COPTER_MODE_LAND, LAND),
        Mode("POSHOLD", mav2.COPTER_MODE_POSHOLD, HOLD),
        Mode("BRAKE", mav2.COPTER_MODE_BRAKE, HOLD),
    ),
    initial_mode="STABILIZE",
    offboard_mode="GUIDED",
    hold_mode="BRAKE",
    land_mode="LAND",
    takeoff_mode="GUIDED",
    rtl_mode="RTL",
    setpoint_loss_failsafe=False,
    velocity_target_timeout=True,
    offboard_needs_stream=False,
    takeoff_alt_is_amsl=False,
    takeoff_needs_mode="GUIDED",
)

PERSONAS = {p.name: p for p in (PX4, ARDUPILOT)}
