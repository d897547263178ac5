"""Preflight against the real autopilot: stream rates, offboard limits, takeoff floor, the
stream-loss failsafe. Each part says what it found and what it changed, in one line.

- Rates are asked for, not assumed (PX4 streams LOCAL_POSITION_NED at 1 Hz on a normal-mode
  link, e.g. a radio): SET_MESSAGE_INTERVAL for what the ground uses, then the rate
  actually received is measured on the vehicle's clock, and a rate that stays too low ends
  the flight before it streams.
- Limits as PX4 binds them in offboard (mc_pos_control PositionControl): the horizontal
  speed as a norm by MPC_XY_VEL_MAX, the acceleration by the tilt limit, g tan
  MPC_TILTMAX_AIR (MPC_ACC_HOR is for auto modes). The compiler bounds per axis, so a norm
  N allows N / sqrt 2 per axis on a diagonal; the flight keeps the mission's own envelope
  (dynamics u_max, v_max times m_per_unit) when that is lower.
- MIS_TAKEOFF_ALT is PX4's *minimum* takeoff height: when it is above the mission's alt_m
  it is set to alt_m for the flight (and restored after); if the vehicle will not take it,
  the takeoff climbs to the floor and the go-to-start leg brings the vehicle to alt_m.
- COM_OBL_RC_ACT decides what PX4 does when the setpoint stream stops; without RC its
  manual fall-backs (0-2) end in Return (climb to RTL_RETURN_ALT, fly home). Anything but
  Hold or Land is warned about; with `failsafe_hold` it is set to Hold for the flight.

Every parameter changed is put back by ParamGuard.restore() at the end of the flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.watchdog import Abort
from ras_mav.link import _protocol as protocol
from ras_mav.link.action import Action
from ras_mav.link.params import Params, ParamValue
from ras_mav.link.telemetry import Telemetry
from ras_mav.link.transport import Link, MavFrame
from ras_mav.record import schemas
from ras_mav.setpoints import VehicleLimits

G_MPS2 = 9.80665
# what the ground asks for, vehicle Hz: positions feed the follower, the tracking checks and
# the vehicle-clock estimate; EXTENDED_SYS_STATE the landed state; the ground uses no
# ATTITUDE and only logs GLOBAL_POSITION_INT, so those two are asked down (PX4 sends 100 and
# 50 Hz on its onboard link), which bounds the ground's receive load.
STREAM_ASKS_HZ = {protocol.MSG_LOCAL_POSITION_NED: 30.0, protocol.MSG_EXTENDED_SYS_STATE: 5.0,
                  protocol.MSG_ATTITUDE: 10.0, protocol.MSG_GLOBAL_POSITION_INT: 5.0}
POSITION_MIN_HZ = 20.0  # below this (2/3 of the ask, room for 30 % loss) the flight refuses
RATE_WINDOW_S = 1.5  # vehicle seconds of LOCAL_POSITION_NED the rate is measured over
FAILSAFE_ACTIONS = {0: "Position", 1: "Altitude", 2: "Stabilized", 3: "Return", 4: "Land",
                    5: "Hold", 6: "Terminate", 7: "Disarm"}  # commander failsafe.cpp
FAILSAFE_HOLD = 5


@dataclass
class ParamGuard:
    """Parameters changed for the flight, with the values to put back."""

    params: Params | None = None
    changed: list[ParamValue] = field(default_factory=list)

    def restore(self, topics: FlightTopics) -> None:
        if self.params is None:
            return
        for old in reversed(self.changed):
            got = self.params.set(old.name, old.value, old.param_type)
            ok = got is not None and abs(got.value - old.value) < 1e-4
            topics.say(f"{old.name} restored to {old.value:g}" if ok else
                       f"{old.name}: could not restore {old.value:g}",
                       schemas.INFO if ok else schemas.WARNING)
        self.changed.clear()


def ask_rates(link: Link, tel: Telemetry, action: Action, topics: FlightTopics) -> float:
    """Ask for the streams the ground needs and measure LOCAL_POSITION_NED on the vehicle's
    clock; returns the rate (Hz), or Abort when it stays below POSITION_MIN_HZ."""
    hz = 0.0
    for _ in range(2):
        for msgid, ask_hz in STREAM_ASKS_HZ.items():
            r = action.command(protocol.CMD_SET_MESSAGE_INTERVAL, float(msgid), 1e6 / ask_hz,
                               what=f"set message interval {msgid}")
            if not r.ok and msgid == protocol.MSG_LOCAL_POSITION_NED:
                topics.say(f"preflight: LOCAL_POSITION_NED at {ask_hz:g} Hz: {r}",
                           schemas.WARNING)
        hz = measure_position_hz(link, tel)
        if hz >= POSITION_MIN_HZ:
            topics.say(f"preflight: LOCAL_POSITION_NED at {hz:.0f} Hz (asked "
                       f"{STREAM_ASKS_HZ[protocol.MSG_LOCAL_POSITION_NED]:g} Hz)")
            return hz
    raise Abort(f"preflight: LOCAL_POSITION_NED arrives at {hz:.1f} Hz after asking for "
                f"{STREAM_ASKS_HZ[protocol.MSG_LOCAL_POSITION_NED]:g} Hz (need >= "
                f"{POSITION_MIN_HZ:g} Hz to stream setpoints)")


def measure_position_hz(link: Link, tel: Telemetry) -> float:
    """LOCAL_POSITION_NED per vehicle second over RATE_WINDOW_S (by time_boot_ms)."""
    stamps: list[float] = []
    ident = tel.identity

    def on(frame: MavFrame) -> None:
        if frame.name == "LOCAL_POSITION_NED" and frame.crc_ok and (
                ident is None or frame.sysid == ident.sysid):
            stamps.append(frame.msg.time_boot_ms / 1000.0)

    unsub = link.subscribe(on)
    try:
        link.clock.sleep(tel.clock.wall_s(RATE_WINDOW_S))
    finally:
        unsub()
    if len(stamps) < 2 or stamps[-1] <= stamps[0]:
        return len(stamps) / RATE_WINDOW_S
    return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def offboard_limits(params: Params, envelope: VehicleLimits, topics: FlightTopics
                    ) -> VehicleLimits | None:
    """Per-axis limits to compile for on PX4 (norm speed, tilt-bound acceleration, within
    the mission's envelope), or None when the parameters do not answer."""
    speed, tilt = params.read("MPC_XY_VEL_MAX"), params.read("MPC_TILTMAX_AIR")
    if speed is None or tilt is None:
        return None
    accel_norm = G_MPS2 * math.tan(math.radians(min(max(tilt.value, 1.0), 89.0)))
    axis = VehicleLimits(min(envelope.accel_max_mps2, accel_norm / math.sqrt(2)),
                         min(envelope.speed_max_mps, speed.value / math.sqrt(2)))
    topics.say(f"vehicle limits (PX4 offboard): speed {speed.value:g} m/s and acceleration "
               f"{accel_norm:.2f} m/s² (g tan {tilt.value:g}°) as norms; mission envelope "
               f"{envelope.accel_max_mps2:g} m/s², {envelope.speed_max_mps:g} m/s per axis; "
               f"flying within {axis.accel_max_mps2:.3g} m/s², {axis.speed_max_mps:.3g} m/s "
               "per axis")
    return axis


def takeoff_height(params: Params, alt_m: float, guard: ParamGuard,
                   topics: FlightTopics) -> float:
    """The height the takeoff will climb to: alt_m, after lowering MIS_TAKEOFF_ALT to it
    where PX4's floor is higher; the floor itself if the vehicle will not lower it."""
    floor = params.read("MIS_TAKEOFF_ALT")
    if floor is None or floor.value <= alt_m + 0.01:
        return alt_m
    got = params.set(floor.name, alt_m, floor.param_type)
    if got is not None and abs(got.value - alt_m) < 0.01:
        guard.changed.append(floor)
        topics.say(f"MIS_TAKEOFF_ALT set to {alt_m:g} m for this flight (was "
                   f"{floor.value:g} m, PX4's minimum takeoff height; restored after)")
        return alt_m
    topics.say(f"MIS_TAKEOFF_ALT is {floor.value:g} m and was not lowered: taking off to "
               f"{floor.value:g} m, the go-to-start leg brings the vehicle to {alt_m:g} m",
               schemas.WARNING)
    return floor.value


def stream_loss_failsafe(params: Params, hold: bool, guard: ParamGuard,
                         topics: FlightTopics) -> None:
    """Read COM_OBL_RC_ACT; warn unless Hold or Land; with `hold`, set Hold for the flight."""
    act = params.read("COM_OBL_RC_ACT")
    if act is None:
        topics.say("preflight: COM_OBL_RC_ACT did not answer: the stream-loss failsafe is "
                   "unknown", schemas.WARNING)
        return
    value = int(round(act.value))
    name = FAILSAFE_ACTIONS.get(value, f"unknown {value}")
    if hold and value != FAILSAFE_HOLD:
        got = params.set(act.name, FAILSAFE_HOLD, act.param_type)
        if got is not None and int(round(got.value)) == FAILSAFE_HOLD:
            guard.changed.append(act)
            topics.say(f"COM_OBL_RC_ACT set to {FAILSAFE_HOLD} (Hold) for this flight (was "
                       f"{value}, {name}; restored after)")
            return
        topics.say(f"COM_OBL_RC_ACT: the vehicle kept {value} ({name}), not Hold",
                   schemas.WARNING)
    if value in (4, 5):
        topics.say(f"preflight: stream-loss failsafe COM_OBL_RC_ACT = {value} ({name})")
        return
    fallback = " (without RC PX4 falls back to Return)" if value in (0, 1, 2) else ""
    topics.say(f"preflight: stream-loss failsafe COM_OBL_RC_ACT = {value} ({name}){fallback}:"
               " if the setpoints stop the vehicle will not hold where it is; "
               "`fly --failsafe-hold` sets Hold for the flight", schemas.WARNING)
