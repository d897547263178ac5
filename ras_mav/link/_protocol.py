"""The only module with MAVLink numbers: message ids, command ids, type_mask bits, modes.

Everything else in ras-mav speaks in intents (arm, take off, stream setpoints) and names
(OFFBOARD, GUIDED); this module maps them onto the wire.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

MAVLINK = mavlink2  # the dialect module: MAVLink 2, common message set, chosen explicitly

# Identity of the ground side (MAV_COMP_ID_ONBOARD_COMPUTER, like an offboard companion).
GCS_SYSID = 245
GCS_COMPID = 191

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_STATE_ACTIVE = 4

MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

MAV_FRAME_LOCAL_NED = 1

# Commands (MAV_CMD)
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_COMPONENT_ARM_DISARM = 400
CMD_SET_MESSAGE_INTERVAL = 511
CMD_REQUEST_MESSAGE = 512

# MAV_RESULT
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}
RESULT_ACCEPTED = 0
RESULT_IN_PROGRESS = 5

# MAV_LANDED_STATE
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2

# SYS_STATUS sensor bits that preflight wants healthy
SENSOR_GPS = 0x20
SENSOR_PREARM_CHECK = 0x10000000

# SET_POSITION_TARGET_LOCAL_NED type_mask: a set bit means "ignore this field"
IGNORE_PX, IGNORE_PY, IGNORE_PZ = 0x001, 0x002, 0x004
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 0x008, 0x010, 0x020
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 0x040, 0x080, 0x100
FORCE_SET = 0x200
IGNORE_YAW = 0x400
IGNORE_YAW_RATE = 0x800
IGNORE_POSITION = IGNORE_PX | IGNORE_PY | IGNORE_PZ
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ

# Message ids the link watches by number (names are used elsewhere)
MSG_HEARTBEAT = 0
MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242


@dataclass(frozen=True)
class ModeMap:
    """One autopilot's mode names -> (custom main mode, sub mode) and back."""

    autopilot: int
    modes: dict[str, tuple[int, int]]
    offboard: str
    hold: str
    land: str

    def custom_mode(self, name: str) -> int:
        main, sub = self.modes[name]
        if self.autopilot == MAV_AUTOPILOT_PX4:
            return (main << 16) | (sub << 24)
        return main

    def name_of(self, custom_mode: int) -> str:
        if self.autopilot == MAV_AUTOPILOT_PX4:
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            for name, (m, s) in self.modes.items():
                if m == main and (s == sub or main != 4):
                    return name
            return f"PX4({main},{sub})"
        for name, (m, _) in self.modes.items():
            if m == custom_mode:
                return name
        return f"MODE({custom_mode})"

    def set_mode_params(self, name: str) -> tuple[float, float, float]:
        """DO_SET_MODE params 1-3."""
        main, sub = self.modes[name]
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)


PX4_MODES = ModeMap(
    autopilot=MAV_AUTOPILOT_PX4,
    modes={"MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "READY": (4, 1),
           "TAKEOFF": (4, 2), "LOITER": (4, 3), "MISSION": (4, 4), "RTL": (4, 5),
           "LAND": (4, 6), "OFFBOARD": (6, 0), "STABILIZED": (7, 0)},
    offboard="OFFBOARD", hold="LOITER", land="LAND",
)
ARDUPILOT_MODES = ModeMap(
    autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes={"STABILIZE": (0, 0), "ALT_HOLD": (2, 0), "AUTO": (3, 0), "GUIDED": (4, 0),
           "LOITER": (5, 0), "RTL": (6, 0), "LAND": (9, 0), "POSHOLD": (16, 0),
           "BRAKE": (17, 0)},
    offboard="GUIDED", hold="BRAKE", land="LAND",
)


def mode_map(autopilot: int) -> ModeMap:
    return ARDUPILOT_MODES if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA else PX4_MODES


def persona_name(autopilot: int) -> str:
    return {MAV_AUTOPILOT_PX4: "px4", MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot"}.get(
        autopilot, f"autopilot {autopilot}")


# Limits parameters: (accel per axis m/s², speed per axis m/s) names per persona
LIMIT_PARAMS = {
    MAV_AUTOPILOT_PX4: ("MPC_ACC_HOR", "MPC_XY_VEL_MAX"),
    MAV_AUTOPILOT_ARDUPILOTMEGA: ("WPNAV_ACCEL", "WPNAV_SPEED"),  # cm/s² and cm/s
}
LIMIT_PARAM_SCALE = {MAV_AUTOPILOT_PX4: 1.0, MAV_AUTOPILOT_ARDUPILOTMEGA: 0.01}
