"""Telemetry: which messages are streamed at what rate on each link, and how each is built.

Rates are in vehicle time, so at speed S a 30 Hz stream arrives at 30*S Hz of wall time
(as in PX4 SITL with a speed factor). Each link has its own table, PX4's default for its
mode (mavlink_main.cpp ``Mavlink::configure_streams_to_default``: MAVLINK_MODE_ONBOARD for
the offboard-API link to 14540, MAVLINK_MODE_NORMAL for the GCS link to 14550);
SET_MESSAGE_INTERVAL changes the table of the link it came from.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav2

from .autopilot import FlightController
from .disturbances import Disturbances
from .persona import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED
from .vec import ZERO3, Vec3, norm

EARTH_RADIUS_M = 6378137.0
GRAVITY_MPS2 = 9.80665

ONBOARD = "onboard"
NORMAL = "normal"
COMPAT = "compat"  # the single table this SITL used before per-link modes (--link-rates)
CATCH_UP_BEATS = 4  # a stream later than this many intervals skips ahead instead
GPS_RATE_HZ = 10.0  # PX4 streams GPS_RAW_INT "unlimited" on onboard: every GPS sample

# PX4 mavlink_main.cpp configure_streams_to_default(), for the messages this SITL builds
LINK_RATES_HZ: dict[str, dict[int, float]] = {
    ONBOARD: {
        mav2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mav2.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
        mav2.MAVLINK_MSG_ID_GPS_RAW_INT: GPS_RATE_HZ,
        mav2.MAVLINK_MSG_ID_ATTITUDE: 100.0,
        mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
        mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
        mav2.MAVLINK_MSG_ID_VFR_HUD: 10.0,
        mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
        mav2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        mav2.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    },
    NORMAL: {
        mav2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mav2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        mav2.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        mav2.MAVLINK_MSG_ID_ATTITUDE: 15.0,
        mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
        mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
        mav2.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        mav2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        mav2.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    },
    COMPAT: {
        mav2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mav2.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
        mav2.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
        mav2.MAVLINK_MSG_ID_ATTITUDE: 20.0,
        mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
        mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
        mav2.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
        mav2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        mav2.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    },
}
DEFAULT_RATES_HZ = LINK_RATES_HZ[ONBOARD]
ON_REQUEST = (mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)

_SENSORS = (
    mav2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav2.MAV_SYS_STATUS_SENSOR_GPS
    | mav2.MAV_SYS_STATUS_AHRS
    | mav2.MAV_SYS_STATUS_PREARM_CHECK
)
_CAPABILITIES = (
    mav2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)


class StreamSchedule:
    """One link's per-message intervals in vehicle seconds and their next due times."""

    def __init__(self, mode: str = ONBOARD) -> None:
        self.mode = mode
        self._defaults_hz = LINK_RATES_HZ[mode]
        self._interval_s = {mid: 1.0 / hz for mid, hz in self._defaults_hz.items()}
        self._next_s = dict.fromkeys(self._interval_s, 0.0)
        self._soonest_s = 0.0  # min(_next_s): before it nothing is due

    def can_build(self, msgid: int) -> bool:
        return msgid in self._defaults_hz or msgid in ON_REQUEST

    def set_interval_us(self, msgid: int, interval_us: float, t_s: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else microseconds."""
        if msgid not in self._defaults_hz or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            self._interval_s.pop(msgid, None)
            self._next_s.pop(msgid, None)
        else:
            if interval_us == 0:
                interval_s = 1.0 / self._defaults_hz[msgid]
            else:
                interval_s = max(interval_us * 1e-6, 1e-3)
            self._interval_s[msgid] = interval_s
            self._next_s[msgid] = t_s
        self._soonest_s = min(self._next_s.values(), default=math.inf)
        return True

    def interval_us(self, msgid: int) -> int:
        iv = self._interval_s.get(msgid)
        return -1 if iv is None else int(round(iv * 1e6))

    def due(self, t_s: float) -> list[int]:
        if t_s < self._soonest_s:
            return []
        out = []
        for mid, nxt in self._next_s.items():
            if t_s >= nxt:
                out.append(mid)
                iv = self._interval_s[mid]
                # keep the phase, catching up a few late beats one per call (a loaded
                # machine wakes the loop late); skip ahead rather than burst after a stall
                late = t_s - nxt < CATCH_UP_BEATS * iv
                self._next_s[mid] = nxt + iv if late else t_s + iv
        self._soonest_s = min(self._next_s.values(), default=math.inf)
        return out


class MessageFactory:
    """Builds telemetry messages from the vehicle's (measured) state."""

    def __init__(
        self,
        mav: mav2.MAVLink,
        fc: FlightController,
        disturbances: Disturbances,
        home: tuple[float, float, float],
    ) -> None:
        self.mav = mav
        self.fc = fc
        self.dist = disturbances
        self.home_lat_deg, self.home_lon_deg, self.home_alt_m = home
        self._cos_lat0 = math.cos(math.radians(self.home_lat_deg))

    def heartbeat(self) -> mav2.MAVLink_message:
        fc = self.fc
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if fc.armed else 0)
        state = mav2.MAV_STATE_ACTIVE if fc.armed else mav2.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            mav2.MAV_TYPE_QUADROTOR, fc.persona.autopilot, base, fc.mode.custom_mode, state
        )

    def _latlon(self, pos_ned_m: Vec3) -> tuple[int, int, int]:
        lat = self.home_lat_deg + math.degrees(pos_ned_m[0] / EARTH_RADIUS_M)
        lon = self.home_lon_deg + math.degrees(pos_ned_m[1] / (EARTH_RADIUS_M * self._cos_lat0))
        alt_mm = int(round((self.home_alt_m - pos_ned_m[2]) * 1000.0))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm

    def build(self, msgid: int, t_s: float) -> mav2.MAVLink_message | None:
        """One message of type ``msgid`` at vehicle time ``t_s``, or None if not buildable."""
        fc, veh = self.fc, self.fc.vehicle
        ms = int(t_s * 1000.0 + 1e-6) & 0xFFFFFFFF  # whole ms exactly (lockstep times)
        m = self.mav
        if msgid == mav2.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if msgid == mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            p, v = self.dist.measure3(veh.pos3, veh.vel3)
            return m.local_position_ned_encode(ms, *p, *v)
        if msgid == mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            p, v = self.dist.measure3(veh.pos3, veh.vel3)
            lat, lon, alt = self._latlon(p)
            rel = int(round(-p[2] * 1000.0))
            vc = [int(round(x * 100.0)) for x in v]
            return m.global_position_int_encode(ms, lat, lon, alt, rel, *vc, 0)
        if msgid == mav2.MAVLINK_MSG_ID_ATTITUDE:
            a = veh.acc3
            roll = math.atan2(a[1], GRAVITY_MPS2)
            pitch = math.atan2(-a[0], GRAVITY_MPS2)
            return m.attitude_encode(ms, roll, pitch, 0.0, 0.0, 0.0, 0.0)
        if msgid == mav2.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt = self._latlon(veh.pos3)
            gs = int(round(norm(*veh.vel3[:2]) * 100.0))
            return m.gps_raw_int_encode(
                int(t_s * 1e6), mav2.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 80, 120, gs, 0, 12
            )
        if msgid == mav2.MAVLINK_MSG_ID_SYS_STATUS:
            return m.sys_status_encode(
                _SENSORS, _SENSORS, _SENSORS, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0
            )
        if msgid == mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return m.extended_sys_state_encode(mav2.MAV_VTOL_STATE_UNDEFINED, fc.landed_state)
        if msgid == mav2.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = self._latlon(ZERO3)
            return m.home_position_encode(
                lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t_s * 1e6)
            )
        if msgid == mav2.MAVLINK_MSG_ID_VFR_HUD:
            ground_mps = norm(*veh.vel3[:2])
            thr = 0 if not fc.armed else 50
            return m.vfr_hud_encode(ground_mps, ground_mps, 0, thr, -veh.pos3[2], -veh.vel3[2])
        if msgid == mav2.MAVLINK_MSG_ID_BATTERY_STATUS:
            cells = [4050] * 4 + [65535] * 6
            return m.battery_status_encode(0, 0, 0, 2500, cells, -1, -1, -1, 100)
        if msgid == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            version = (1 << 24) | (15 << 16) | 255
            return m.autopilot_version_encode(
                _CAPABILITIES, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x5349544C
            )
        return None
