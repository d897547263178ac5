"""The only module with MAVLink numbers: message ids, command ids, type_mask bits, modes.

Everything else in ras-mav speaks in intents (arm, take off, stream setpoints) and names
(OFFBOARD, GUIDED); this module maps them onto the wire. Every number comes from
pymavlink's MAVLink 2 `common` dialect by name, except the autopilots' own custom-mode
numbers, which no MAVLink dialect defines (their sources are named at the tables below).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

MAVLINK = mavlink2  # the dialect module: MAVLink 2, common message set, chosen explicitly

# Identity of the ground side (like an offboard companion computer).
GCS_SYSID = 245
GCS_COMPID = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER

MAV_TYPE_GCS = mavlink2.MAV_TYPE_GCS
MAV_TYPE_ONBOARD_CONTROLLER = mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
MAV_AUTOPILOT_INVALID = mavlink2.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_PX4 = mavlink2.MAV_AUTOPILOT_PX4
MAV_STATE_ACTIVE = mavlink2.MAV_STATE_ACTIVE

MAV_MODE_FLAG_SAFETY_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

MAV_FRAME_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED

# Commands (MAV_CMD)
CMD_NAV_LAND = mavlink2.MAV_CMD_NAV_LAND
CMD_NAV_TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
CMD_DO_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
CMD_COMPONENT_ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
CMD_SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
CMD_REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE

# MAV_RESULT names without their prefix ("ACCEPTED", "DENIED", ...)
RESULT_NAMES = {value: entry.name.removeprefix("MAV_RESULT_")
                for value, entry in mavlink2.enums["MAV_RESULT"].items()
                if not entry.name.endswith("ENUM_END")}
RESULT_NAMES.setdefault(6, "CANCELLED")  # MAV_RESULT_CANCELLED: newer than some dialects

# MAV_LANDED_STATE
LANDED_ON_GROUND = mavlink2.MAV_LANDED_STATE_ON_GROUND

# SYS_STATUS sensor bits that preflight wants healthy
SENSOR_GPS = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
SENSOR_PREARM_CHECK = mavlink2.MAV_SYS_STATUS_PREARM_CHECK

# SET_POSITION_TARGET_LOCAL_NED type_mask (POSITION_TARGET_TYPEMASK): a set bit = "ignore"
IGNORE_PX = mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
IGNORE_PY = mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
IGNORE_PZ = mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
IGNORE_VX = mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
IGNORE_VY = mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
IGNORE_VZ = mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
IGNORE_AX = mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
IGNORE_AY = mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
IGNORE_AZ = mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
IGNORE_YAW = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
IGNORE_YAW_RATE = mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
IGNORE_POSITION = IGNORE_PX | IGNORE_PY | IGNORE_PZ
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ

# Message ids requested by number (names are used elsewhere)
MSG_HOME_POSITION = mavlink2.MAVLINK_MSG_ID_HOME_POSITION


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


# PX4's custom modes: (main mode, sub mode) from PX4-Autopilot src/modules/commander/
# px4_custom_mode.h (PX4_CUSTOM_MAIN_MODE_*, PX4_CUSTOM_SUB_MODE_AUTO_*), packed into
# HEARTBEAT.custom_mode as main << 16 | sub << 24.
PX4_MODES = ModeMap(
    autopilot=MAV_AUTOPILOT_PX4,
    modes={"MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "READY": (4, 1),
           "TAKEOFF": (4, 2), "LOITER": (4, 3), "MISSION": (4, 4), "RTL": (4, 5),
           "LAND": (4, 6), "OFFBOARD": (6, 0), "STABILIZED": (7, 0)},
    offboard="OFFBOARD", hold="LOITER", land="LAND",
)
# ArduPilot Copter's flight mode numbers (ArduCopter/mode.h, enum class Mode::Number),
# which its HEARTBEAT carries as custom_mode.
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

# MAV_PARAM_TYPE (PARAM_VALUE / PARAM_SET)
PARAM_TYPE_REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
PARAM_TYPE_INT32 = mavlink2.MAV_PARAM_TYPE_INT32
PARAM_TYPE_UINT32 = mavlink2.MAV_PARAM_TYPE_UINT32
PARAM_TYPE_INT16 = mavlink2.MAV_PARAM_TYPE_INT16
PARAM_TYPE_UINT16 = mavlink2.MAV_PARAM_TYPE_UINT16
PARAM_TYPE_INT8 = mavlink2.MAV_PARAM_TYPE_INT8
PARAM_TYPE_UINT8 = mavlink2.MAV_PARAM_TYPE_UINT8

# Streams the ground asks for in preflight (SET_MESSAGE_INTERVAL)
MSG_LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_EXTENDED_SYS_STATE = mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
MSG_GLOBAL_POSITION_INT = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
