"""Telemetry: the latest VehicleState, the vehicle's identity and clock, and waits on them.

Which system is the vehicle is the VehicleLock's decision (link/lock.py): until it is made
no frame changes the state, and after it only the locked system's frames do.

The vehicle's clock is what setpoints are scheduled on: LOCAL_POSITION_NED carries
time_boot_ms, and the VehicleClock (link/vehicle_clock.py) maps it to the ground's
monotonic clock. Waits run on the link's Clock.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ras_mav.errors import LinkError, NoVehicleError
from ras_mav.link import _protocol as protocol
from ras_mav.link.lock import Identity, VehicleLock, is_autopilot, window_s
from ras_mav.link.transport import Link, MavFrame
from ras_mav.link.vehicle_clock import VehicleClock

__all__ = ["Identity", "Telemetry", "VehicleClock", "VehicleState"]


@dataclass(frozen=True)
class VehicleState:
    """What the ground side knows of the vehicle at one LOCAL_POSITION_NED."""

    t_s: float  # vehicle clock (time since boot), s
    t_mono_ns: int  # ground monotonic time of reception
    pos_ned_m: np.ndarray  # (3,)
    vel_ned_mps: np.ndarray  # (3,)
    armed: bool
    mode: str
    landed: bool

    def to_dict(self) -> dict:
        return {"t_s": self.t_s, "t_mono_ns": self.t_mono_ns, "pos_ned_m": self.pos_ned_m,
                "vel_ned_mps": self.vel_ned_mps, "armed": self.armed, "mode": self.mode,
                "landed": self.landed}


@dataclass
class _Latest:
    armed: bool = False
    mode: str = ""
    custom_mode: int | None = None
    landed: bool = True
    sensors_ok: bool | None = None
    home_alt_m: float | None = None
    home_ned_m: np.ndarray | None = None  # HOME_POSITION x, y, z in the local frame
    state: VehicleState | None = None
    params: dict[str, float] = field(default_factory=dict)


class Telemetry:
    """Subscribes to a Link; thread-safe reads of the latest state and waits for changes."""

    def __init__(self, link: Link, clock: VehicleClock | None = None,
                 on_state: Callable[[VehicleState], None] | None = None,
                 on_statustext: Callable[[str, int], None] | None = None,
                 target_system: int | None = None,
                 on_foreign: Callable[[MavFrame], None] | None = None) -> None:
        self.link = link
        self.clock = clock or VehicleClock(clock=link.clock)
        self.lock = VehicleLock(target_system)
        self.identity: Identity | None = None  # set by wait_heartbeat, from the lock
        self._on_foreign = on_foreign
        self._told: set[int] = set()  # foreign systems already reported
        self._last_vehicle_ns: int | None = None  # ground time of the vehicle's last frame
        self.modes = protocol.PX4_MODES
        self._on_state = on_state
        self._on_text = on_statustext
        self._latest = _Latest()
        # the down coordinate of the ground under home: states are reported relative to it
        # and setpoints sent with it added (PX4's home z is not 0 when the estimator's
        # origin is not at the take-off spot); set once in preflight (use_home_height)
        self.home_d_m = 0.0
        self._cond = threading.Condition()
        self._unsub = link.subscribe(self._on_frame)

    def close(self) -> None:
        self._unsub()

    # -- reads ---------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState | None:
        return self._latest.state

    @property
    def mode(self) -> str:
        return self._latest.mode

    @property
    def armed(self) -> bool:
        return self._latest.armed

    @property
    def sensors_ok(self) -> bool | None:
        return self._latest.sensors_ok

    @property
    def home_alt_m(self) -> float | None:
        return self._latest.home_alt_m

    @property
    def landed(self) -> bool:
        """EXTENDED_SYS_STATE says on the ground (True until it says otherwise)."""
        return self._latest.landed

    @property
    def home_ned_m(self) -> np.ndarray | None:
        return self._latest.home_ned_m

    def use_home_height(self) -> float:
        """Take heights from home from now on (HOME_POSITION z; 0 before it arrived)."""
        home = self._latest.home_ned_m
        self.home_d_m = float(home[2]) if home is not None else 0.0
        return self.home_d_m

    def param(self, name: str) -> float | None:
        return self._latest.params.get(name)

    def silent_for_s(self) -> float:
        """Seconds since the vehicle's last frame: another system's chatter does not keep a
        lost vehicle alive (the link's last frame of anyone until the lock)."""
        last = self._last_vehicle_ns
        if last is None:
            return self.link.silent_for_s()
        return (self.link.clock.monotonic_ns() - last) / 1e9

    # -- waits ---------------------------------------------------------------------------
    def wait(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> bool:
        """Wait until predicate(self) holds (re-checked on every update); False on timeout."""
        ground = self.link.clock
        deadline = ground.monotonic_s() + timeout_s
        with self._cond:
            while not predicate(self):
                left = deadline - ground.monotonic_s()
                if left <= 0:
                    return False
                ground.wait_cond(self._cond, min(left, 0.1))
        return True

    def wait_heartbeat(self, timeout_s: float) -> Identity:
        """Lock onto the vehicle (link/lock.py): its first heartbeat (the target system's if
        one was given) within timeout_s, then, without a target, one heartbeat period more
        to hear any other autopilot. LinkError if none; VehiclesError if several."""
        lock = self.lock
        if not self.wait(lambda t: lock.ready, timeout_s):
            # nobody at all: the flight failed (exit 1); only others: a wrong --target-system
            error = LinkError if lock.candidates else NoVehicleError
            raise error(f"{self.link.url}: {lock.missing()} within {timeout_s:g} s")
        if lock.target_system is None and lock.first_candidate_mono_ns is not None:
            self.link.clock.sleep_until(lock.first_candidate_mono_ns / 1e9
                                        + window_s(self.clock.rate))
        ident = lock.decide(self.link.url)
        with self._cond:
            self.modes = protocol.mode_map(ident.autopilot)
            hb = lock.last_heartbeat.get(ident.sysid)
            if hb is not None:
                self._heartbeat(hb)
            self.identity = ident
            self._cond.notify_all()
        return ident

    def request_param(self, name: str, timeout_s: float = 1.5) -> float | None:
        ident = self.identity
        if ident is None:
            return None
        for _ in range(2):
            frame = self.link.wait_for(
                lambda f: f.name == "PARAM_VALUE" and f.sysid == ident.sysid
                and _param_id(f.msg.param_id) == name,
                timeout_s, send=self.link._mav.param_request_read_encode(
                    ident.sysid, ident.compid, name.encode("ascii"), -1))
            if frame is not None:
                return float(frame.msg.param_value)
        return None

    def request_limits(self) -> tuple[float, float] | None:
        """The vehicle's horizontal (accel m/s², speed m/s) per-axis limits from its
        parameters (PX4 MPC_ACC_HOR, MPC_XY_VEL_MAX; ArduPilot WPNAV_*, in cm), or None."""
        ident = self.identity
        autopilot = ident.autopilot if ident is not None else protocol.MAV_AUTOPILOT_PX4
        accel_name, speed_name = protocol.LIMIT_PARAMS.get(autopilot,
                                                    protocol.LIMIT_PARAMS[protocol.MAV_AUTOPILOT_PX4])
        scale = protocol.LIMIT_PARAM_SCALE.get(autopilot, 1.0)
        accel, speed = self.request_param(accel_name), self.request_param(speed_name)
        if accel is None or speed is None:
            return None
        return accel * scale, speed * scale

    # -- reader thread -------------------------------------------------------------------
    def _on_frame(self, frame: MavFrame) -> None:
        ident = self.identity
        vehicle = self.lock.observe(frame)  # counts every frame, candidates before the lock
        if ident is None:
            with self._cond:
                self._cond.notify_all()  # a wait on the lock re-checks
            return
        if not vehicle:
            self._foreign(frame)
            return
        self._last_vehicle_ns = frame.t_mono_ns
        msg, name = frame.msg, frame.name
        latest = self._latest
        if name == "HEARTBEAT":
            if not is_autopilot(msg) or frame.compid != ident.compid:
                return
            self._heartbeat(msg)
        elif name == "LOCAL_POSITION_NED":
            t_s = msg.time_boot_ms / 1000.0
            self.clock.add(frame.t_mono_ns / 1e9, t_s)
            st = VehicleState(t_s, frame.t_mono_ns, np.array([msg.x, msg.y, msg.z - self.home_d_m]),
                              np.array([msg.vx, msg.vy, msg.vz]), latest.armed, latest.mode,
                              latest.landed)
            latest.state = st
            if self._on_state is not None:
                self._on_state(st)
        elif name == "EXTENDED_SYS_STATE":
            latest.landed = msg.landed_state == protocol.LANDED_ON_GROUND
        elif name == "SYS_STATUS":
            need = protocol.SENSOR_GPS
            present = msg.onboard_control_sensors_present
            health = msg.onboard_control_sensors_health
            prearm = protocol.SENSOR_PREARM_CHECK
            latest.sensors_ok = bool(health & need) and (
                not present & prearm or bool(health & prearm))
        elif name == "HOME_POSITION":
            latest.home_alt_m = msg.altitude / 1000.0
            latest.home_ned_m = np.array([msg.x, msg.y, msg.z], dtype=float)
        elif name == "PARAM_VALUE":
            latest.params[_param_id(msg.param_id)] = float(msg.param_value)
        elif name == "STATUSTEXT" and self._on_text is not None:
            text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else msg.text
            self._on_text(text.rstrip("\x00"), int(msg.severity))
        with self._cond:
            self._cond.notify_all()

    def _heartbeat(self, msg: Any) -> None:
        latest = self._latest
        latest.armed = bool(msg.base_mode & protocol.MAV_MODE_FLAG_SAFETY_ARMED)
        latest.custom_mode = msg.custom_mode
        latest.mode = self.modes.name_of(msg.custom_mode)

    def _foreign(self, frame: MavFrame) -> None:
        """A frame of another system: ignored (the lock counts it); the first of each such
        system after the lock is reported."""
        if frame.crc_ok and frame.sysid not in self._told and self._on_foreign is not None:
            self._told.add(frame.sysid)
            self._on_foreign(frame)


def _param_id(raw: object) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")
