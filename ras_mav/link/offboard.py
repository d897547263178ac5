"""Offboard: owns the setpoint clock; prime, start, stream on the vehicle's clock, hold, stop.

One sender thread sends SET_POSITION_TARGET_LOCAL_NED without pause while the facade is
active: a hold setpoint at `resend_hz` (vehicle time) between streams, and a stream's
setpoints at their own times. Setpoint k of a stream is sent when the vehicle clock reads
t0 + t_s[k]; link/schedule.py decides when (wait, send, or skip one already more than two
periods late, counted), and every sleep runs on the link's Clock. PX4's rule is kept here:
OFFBOARD is entered only after priming.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ras_mav.link import _protocol as protocol
from ras_mav.link import schedule
from ras_mav.link.action import Action, ActionResult
from ras_mav.link.telemetry import Telemetry
from ras_mav.link.transport import Link, MavFrame, Message
from ras_mav.link.vehicle_clock import VehicleClock
from ras_mav.setpoints import DEFAULT_TYPE_MASK, SetpointStream

TRANSIT_PHASE = "transit"  # the phase of a stream's setpoints at negative stream times


@dataclass
class Sent:
    """One setpoint as sent, for the log: stream time, what was sent, and its frame."""

    index: int  # stream index, or -1 for hold setpoints
    phase: str
    t_s: float  # stream time (vehicle s since the stream's start), 0 for holds
    frame: MavFrame
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    acc_ned_mps2: np.ndarray
    feedback_ned_m: np.ndarray
    type_mask: int


Feedback = Callable[[float, np.ndarray], np.ndarray]  # (stream t_s, planned pos) -> offset
# (reference pos, reference vel) -> an acceleration added to the feed-forward (robust flight)
AccelFeedback = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class _Job:
    """The stream being sent: from setpoint start_k on, setpoint k at t0_s + t_s[k]."""

    stream: SetpointStream
    t0_s: float
    phase: str
    feedback: Feedback | None
    start_k: int


def _with_accel_feedback(f: AccelFeedback | None, pos: np.ndarray, vel: np.ndarray,
                         acc: np.ndarray) -> np.ndarray:
    return acc if f is None else acc + f(pos, vel)


def _boot_ms(clock: VehicleClock) -> int:
    """The vehicle's time in ms for time_boot_ms (0 while its clock is not known yet)."""
    try:
        return int(max(0.0, clock.now()) * 1000) & 0xFFFFFFFF
    except Exception:
        return 0


def _position_target(link: Link, boot_ms: int, sysid: int, compid: int, type_mask: int,
                     wire: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> Message:
    """SET_POSITION_TARGET_LOCAL_NED for (wire position, vel, acc) in the local NED frame."""
    return link._mav.set_position_target_local_ned_encode(
        boot_ms, sysid, compid, protocol.MAV_FRAME_LOCAL_NED, type_mask,
        float(wire[0]), float(wire[1]), float(wire[2]), float(vel[0]), float(vel[1]),
        float(vel[2]), float(acc[0]), float(acc[1]), float(acc[2]), 0.0, 0.0)


class Offboard:
    def __init__(self, link: Link, telemetry: Telemetry, action: Action,
                 on_sent: Callable[[Sent], None] | None = None, resend_hz: float = 20.0) -> None:
        self.link, self.telemetry, self.action = link, telemetry, action
        self.clock: VehicleClock = telemetry.clock
        self.ground = link.clock
        self.on_sent = on_sent
        self.resend_hz = resend_hz
        self._lock = threading.Lock()
        self._hold = np.zeros(3)
        self._hold_phase = "hold"
        self._job: _Job | None = None
        self.accel_feedback: AccelFeedback | None = None  # on stream and hold setpoints
        self._stream_done = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.skipped = 0
        self.sent = 0
        self.send_mono_ns: list[int] = []  # send times of stream setpoints (for jitter)

    @property
    def active(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def set_hold(self, pos_ned_m: np.ndarray, phase: str = "hold") -> None:
        """Between streams, keep sending a position hold at pos_ned_m."""
        with self._lock:
            self._hold = np.asarray(pos_ned_m, float).copy()
            self._hold_phase = phase
            self._job = None

    def prime(self, pos_ned_m: np.ndarray, min_s: float = 1.0) -> None:
        """Start sending (hold at pos) and wait until at least min_s of wall time passed."""
        self.set_hold(pos_ned_m, "prime")
        if not self.active:
            self._stop.clear()
            self._thread = self.ground.start_thread(self._run, "ras-mav-offboard")
        t0 = self.ground.monotonic_s()
        while self.ground.monotonic_s() - t0 < min_s or self.sent < 5:
            self.ground.sleep(0.02)

    def start(self) -> ActionResult:
        """Switch to the offboard mode (OFFBOARD on PX4, GUIDED on ArduPilot); needs prime()."""
        if not self.active:
            return ActionResult("start offboard", "NO_SETPOINT_SET")
        name = self.telemetry.modes.offboard
        r = self.action.set_mode(name)
        if not r.ok:
            return r
        # An ACK is not the mode: wait for a heartbeat that shows it (MAVSDK waits 3 s too),
        # so that a heartbeat sent before the switch is never read as "left offboard".
        wall_s = max(0.5, 3.0 / max(self.telemetry.clock.rate, 1e-6))
        if not self.telemetry.wait(lambda t: t.mode == name, wall_s):
            return ActionResult(f"start {name}", "MODE_NOT_CONFIRMED")
        return r

    def stream(self, stream: SetpointStream, t0_vehicle_s: float,
               feedback: Feedback | None = None, phase: str = "stream",
               start_index: int = 0) -> None:
        """Begin streaming at vehicle time t0 (returns at once; see wait_stream), from
        setpoint start_index on (a splice: the earlier ones were sent as the old stream's)."""
        with self._lock:
            self._job = _Job(stream, t0_vehicle_s, phase, feedback, start_index)
            self._stream_done.clear()

    def wait_stream(self, timeout_s: float) -> bool:
        return self.ground.wait(self._stream_done, timeout_s)

    def stop(self) -> None:
        """Stop sending (the autopilot will fail safe if still in offboard)."""
        self._stop.set()
        if self._thread is not None:
            self.ground.join(self._thread, 2.0)

    def send_setpoint(self, index: int, phase: str, t_s: float, pos: np.ndarray,
                      vel: np.ndarray, acc: np.ndarray, fb: np.ndarray,
                      type_mask: int) -> Sent | None:
        """Send one SET_POSITION_TARGET_LOCAL_NED (pos + fb, vel, acc) now, outside any
        stream; None before the vehicle's identity is known."""
        ident = self.telemetry.identity
        if ident is None:
            return None
        p = pos + fb
        wire = p + np.array([0.0, 0.0, self.telemetry.home_d_m])  # heights are from home
        frame = self.link.send(_position_target(self.link, _boot_ms(self.clock), ident.sysid,
                                                ident.compid, type_mask, wire, vel, acc))
        self.sent += 1
        if index >= 0:
            self.send_mono_ns.append(frame.t_mono_ns)
        sent = Sent(index, phase, t_s, frame, p, vel, acc, fb, type_mask)
        if self.on_sent is not None:
            self.on_sent(sent)
        return sent

    # -- sender thread -------------------------------------------------------------------
    def _run(self) -> None:
        zero = np.zeros(3)
        ground = self.ground
        next_hold = ground.monotonic_s()
        k = 0
        current: _Job | None = None
        while not self._stop.is_set():
            with self._lock:
                job, hold, hold_phase = self._job, self._hold, self._hold_phase
            if job is not current:
                current, k = job, (job.start_k if job is not None else 0)
            if job is None:
                now = ground.monotonic_s()
                if now < next_hold:
                    ground.sleep(min(next_hold - now, schedule.POLL_S))
                    continue
                acc = _with_accel_feedback(self.accel_feedback, hold, zero, zero)
                self.send_setpoint(-1, hold_phase, 0.0, hold, zero, acc, zero, DEFAULT_TYPE_MASK)
                next_hold = now + 1.0 / (self.resend_hz * self.clock.rate)
                continue
            s, feedback = job.stream, job.feedback
            step = schedule.next_step(self.clock.mono_at(job.t0_s + s.t_s[k]), ground.monotonic_s(),
                                      self.clock.rate, 1.0 / s.rate_hz, k == len(s) - 1)
            if step.action is schedule.Action.WAIT:
                ground.sleep(step.sleep_s)
                if not step.then_send:
                    continue
            if step.action is schedule.Action.SKIP:
                self.skipped += 1
                k += 1
                continue
            pos = s.pos_ned_m[k]
            fb = feedback(float(s.t_s[k]), pos) if feedback is not None else zero
            ph = job.phase if s.t_s[k] >= 0 else TRANSIT_PHASE  # before the plan's start
            acc = _with_accel_feedback(self.accel_feedback, pos, s.vel_ned_mps[k],
                                       s.acc_ned_mps2[k])
            self.send_setpoint(k, ph, float(s.t_s[k]), pos, s.vel_ned_mps[k], acc, fb,
                               s.type_mask)
            k += 1
            if k >= len(s):
                with self._lock:
                    if self._job is job:
                        # the plan's last point, without the follower's last correction:
                        # the autopilot's own position loop holds it (PX4's has an
                        # integrator; a correction frozen there offset the hold by 5 cm
                        # on the PX4-like SITL and failed the stay)
                        self._hold = s.pos_ned_m[-1].copy()
                        self._hold_phase = "stay"
                        self._job = None
                next_hold = ground.monotonic_s()
                self._stream_done.set()
