"""A recorded MAVLink session against a SITL process: the shared I/O edge of replay and tests.

`RecordedSession` joins a
Link to a Recorder the way a flight log expects: every frame on /mavlink/*, each
LOCAL_POSITION_NED as a /vehicle/state (with the last HEARTBEAT's mode and armed bit), each
STATUSTEXT on /log. `fly_stream` is a minimal scripted offboard flight of a compiled stream
(prime, arm, OFFBOARD, stream, hold); it exists so that replay, the tests and the benchmark
can make real logs without the `fly` executive.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.compiler import compile_plan
from ras_mav.errors import LinkError
from ras_mav.link import _protocol as P
from ras_mav.link.transport import Link, MavFrame, open_link
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.record import Recorder
from ras_mav.record import schemas as S
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port
from ras_mav.verify import simulate


@dataclass
class _Vehicle:
    mode: str = ""
    armed: bool = False
    autopilot: int = P.MAV_AUTOPILOT_PX4
    heartbeats: int = 0
    acks: list[Any] = field(default_factory=list)


class RecordedSession:
    """A Link whose every frame goes to a Recorder, plus the derived state and log topics."""

    def __init__(self, url: str, recorder: Recorder) -> None:
        self.rec = recorder
        self.vehicle = _Vehicle()
        self.link: Link = open_link(url, tap=self._tap)

    def _tap(self, frame: MavFrame) -> None:
        self.rec.frame(frame)
        if frame.direction != "rx" or not frame.crc_ok:
            return
        msg = frame.msg
        if frame.name == "HEARTBEAT" and frame.compid == 1:
            v = self.vehicle
            v.autopilot = msg.autopilot
            v.mode = P.mode_map(msg.autopilot).name_of(msg.custom_mode)
            v.armed = bool(msg.base_mode & P.MAV_MODE_FLAG_SAFETY_ARMED)
            v.heartbeats += 1
        elif frame.name == "LOCAL_POSITION_NED":
            self.rec.message(S.VEHICLE_STATE, {
                "t_s": msg.time_boot_ms / 1000.0, "t_mono_ns": frame.t_mono_ns,
                "pos_ned_m": [msg.x, msg.y, msg.z], "vel_ned_mps": [msg.vx, msg.vy, msg.vz],
                "armed": self.vehicle.armed, "mode": self.vehicle.mode,
                "landed": False}, frame.t_mono_ns)
        elif frame.name == "STATUSTEXT":
            level = S.WARNING if msg.severity <= 4 else S.INFO
            self.rec.log(str(msg.text), level, "vehicle", frame.t_mono_ns)

    def wait_heartbeat(self, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.vehicle.heartbeats == 0:
            if time.monotonic() > deadline:
                raise LinkError(f"{self.link.url}: no HEARTBEAT within {timeout_s:g} s")
            time.sleep(0.01)

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int | None:
        """COMMAND_LONG to the vehicle; its ACK result (None if none came)."""
        p = [*params] + [0.0] * (7 - len(params))
        self.link.send(self.link.mav.command_long_encode(1, 1, cmd, 0, *p))
        ack = self.link.wait_for(lambda f: f.name == "COMMAND_ACK" and f.msg.command == cmd,
                                 timeout_s)
        return None if ack is None else int(ack.msg.result)

    def phase(self, name: str, detail: str = "") -> None:
        self.rec.message(S.PHASE, {"t_mono_ns": time.monotonic_ns(), "phase": name,
                                   "detail": detail})

    def send_raw(self, raw: bytes, index: int, t_mono_ns: int | None = None) -> MavFrame:
        """Send bytes exactly as recorded and log them as a tx frame (replay)."""
        self.link.send_raw(raw)
        t = time.monotonic_ns() if t_mono_ns is None else t_mono_ns
        msg = _parse_one(raw)
        if msg is None:
            frame = MavFrame(t, "tx", raw, 0, 0, 0, -1, "BAD_DATA", False, False, index)
        else:
            h = msg.get_header()
            frame = MavFrame(t, "tx", raw, h.srcSystem, h.srcComponent, h.seq, msg.get_msgId(),
                             msg.get_type(), msg.get_signed(), True, index, msg)
        self.rec.frame(frame)
        return frame

    def close(self) -> None:
        self.link.close()


def _parse_one(raw: bytes) -> Any:
    parser = P.MAVLINK.MAVLink(None, P.GCS_SYSID, P.GCS_COMPID)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(raw) or []
    except Exception:  # an unparsable recorded frame is still re-sent as bytes
        return None
    return msgs[0] if msgs and msgs[0].get_type() != "BAD_DATA" else None


def setpoint_msg(link: Link, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                 type_mask: int, t_boot_ms: int = 0) -> Any:
    return link.mav.set_position_target_local_ned_encode(
        t_boot_ms, 1, 1, P.MAV_FRAME_LOCAL_NED, type_mask, *map(float, pos), *map(float, vel),
        *map(float, acc), 0.0, 0.0)


def fly_stream(session: RecordedSession, stream: Any, speed: float, stay_s: float = 2.0,
               prime_s: float = 0.3) -> None:
    """Prime, arm, OFFBOARD, stream `stream` (a SetpointStream) at its rate, hold `stay_s`.

    Times are vehicle seconds; the wall clock runs `speed` times slower. Every setpoint is
    logged on /setpoint/compiled with its send time and /mavlink/tx index.
    """
    link, rec = session.link, session.rec
    period_wall = 1.0 / (stream.rate_hz * speed)
    index = 0

    def send(k: int, t_s: float, phase: str) -> None:
        nonlocal index
        pos, vel, acc = stream.pos_ned_m[k], stream.vel_ned_mps[k], stream.acc_ned_mps2[k]
        if phase != "stream":
            vel, acc = np.zeros(3), np.zeros(3)
        frame = link.send(setpoint_msg(link, pos, vel, acc, stream.type_mask))
        rec.message(S.SETPOINT, {
            "index": index, "phase": phase, "t_s": t_s, "t_mono_ns": frame.t_mono_ns,
            "tx_index": frame.index, "pos_ned_m": pos, "vel_ned_mps": vel,
            "acc_ned_mps2": acc, "feedback_ned_m": [0.0, 0.0, 0.0],
            "type_mask": stream.type_mask}, frame.t_mono_ns)
        index += 1

    session.phase("prime")
    t0 = time.monotonic()
    n_prime = max(3, int(prime_s * stream.rate_hz))
    for i in range(n_prime):
        _sleep_until(t0 + i * period_wall)
        send(0, -(n_prime - i) / stream.rate_hz, "prime")
    session.phase("arm")
    if session.command(P.CMD_COMPONENT_ARM_DISARM, 1.0) != P.RESULT_ACCEPTED:
        raise LinkError("arming refused")
    send(0, 0.0, "prime")
    modes = P.mode_map(session.vehicle.autopilot)
    if session.command(P.CMD_DO_SET_MODE, *modes.set_mode_params(modes.offboard)) != 0:
        raise LinkError("OFFBOARD refused")
    session.phase("stream", f"{len(stream)} setpoints at {stream.rate_hz:g} Hz")
    t0 = time.monotonic()
    for k in range(len(stream)):
        _sleep_until(t0 + k * period_wall)
        send(k, float(stream.t_s[k]), "stream")
    session.phase("stay", f"{stay_s:g} s")
    last = len(stream) - 1
    n_stay = int(stay_s * stream.rate_hz)
    t_end = float(stream.t_s[-1])
    for i in range(1, n_stay + 1):
        _sleep_until(t0 + (last + i) * period_wall)
        send(last, t_end + i / stream.rate_hz, "stay")
    session.phase("done")


def _sleep_until(t_wall: float) -> None:
    left = t_wall - time.monotonic()
    if left > 0.002:
        time.sleep(left - 0.001)
    while time.monotonic() < t_wall:
        pass


def axis_plan(mission: Mission, waypoints: list[tuple[float, float]]) -> Plan:
    """A rest-to-rest plan through waypoints, one axis at a time, exact under the dynamics.

    Each leg is accelerate / cruise / brake with n = round(v_max / (u_max tau)) steps of
    equal |u| <= u_max at either end; the cruise count is the smallest that keeps |u| and
    |v| within bounds. Deterministic and instant, so tests and benchmarks need no planner.
    """
    dyn = mission.problem.dynamics
    tau = dyn.tau_s
    n = max(1, round(dyn.v_max / (dyn.u_max * tau)))
    inputs: list[tuple[float, float]] = []
    x, y = float(mission.problem.x0[0]), float(mission.problem.x0[2])
    for wx, wy in waypoints:
        for axis, d in ((0, wx - x), (1, wy - y)):
            if abs(d) < 1e-12:
                continue
            m = 0
            while True:
                a = abs(d) / (n * tau * tau * (n + m))
                if a <= dyn.u_max + 1e-12 and a * n * tau <= dyn.v_max + 1e-12:
                    break
                m += 1
            u = math.copysign(a, d)
            legs = [u] * n + [0.0] * m + [-u] * n
            inputs += [(v, 0.0) if axis == 0 else (0.0, v) for v in legs]
        x, y = wx, wy
    u_arr = np.array(inputs, float).reshape(-1, 2)
    states = simulate(tau, mission.problem.x0, u_arr)
    t = mission.problem.target
    inside = [k for k, s in enumerate(states) if t.contains(s)]
    return Plan(tau, mission.problem.x0.copy(), u_arr, states, inside[0] if inside else len(u_arr),
                "axis-waypoints", {"waypoints": [list(w) for w in waypoints]}, None,
                mission=mission.name)


def record_flight(mission: Mission, plan: Plan, log_path: Path, options: SitlOptions,
                  stay_s: float = 2.0, truth_csv: Path | None = None) -> Path:
    """Fly `plan` on a fresh SITL process and record the log as `fly` would lay it out."""
    stream = compile_plan(plan, mission.frame)
    port = free_udp_port()
    with SitlProcess(options, port, truth_csv), Recorder(log_path) as rec:
        rec.attach(S.ATTACH_MISSION, mission.text.encode(), "application/toml")
        rec.attach(S.ATTACH_PLAN, json.dumps(plan.to_dict()).encode(), "application/json")
        rec.attach(S.ATTACH_SETPOINTS, json.dumps(stream.to_dict()).encode(),
                   "application/json")
        rec.metadata("run", {"tool": "ras-mav session", "endpoint": f"udpin:127.0.0.1:{port}",
                             "autopilot": options.autopilot, "speed": options.speed})
        rec.metadata("sitl", options.to_metadata())
        session = RecordedSession(f"udpin:127.0.0.1:{port}", rec)
        try:
            session.wait_heartbeat()
            fly_stream(session, stream, options.speed, stay_s)
        finally:
            session.close()
    return log_path
