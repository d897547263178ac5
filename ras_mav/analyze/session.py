"""A recorded MAVLink session against a SITL process: the shared I/O edge of replay and tests.

`RecordedSession` joins a Link to a Recorder the way a flight log expects (every frame on
/mavlink/*, each vehicle state, each STATUSTEXT and phase, each setpoint through the
flight's own topic writer) and offers the link's facades: telemetry, action, offboard.
`fly_stream` is a minimal scripted offboard flight of a compiled stream (prime, arm,
OFFBOARD, stream, hold) through those facades; it exists so that replay, the tests and the
benchmark can make real logs without the `fly` executive. Waits run on the injected Clock.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ras_mav.clock import WALL, Clock
from ras_mav.compiler import compile_plan
from ras_mav.errors import LinkError
from ras_mav.flight.topics import FlightTopics
from ras_mav.link.action import Action
from ras_mav.link.offboard import Offboard
from ras_mav.link.telemetry import Identity, Telemetry, VehicleClock
from ras_mav.link.transport import MavFrame, open_link
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.record import Recorder, schemas
from ras_mav.setpoints import SetpointStream
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port
from ras_mav.verify import simulate


class RecordedSession:
    """A Link whose every frame goes to a Recorder, with the facades over it;
    `target_system` picks the vehicle among several (link/lock.py), `rate` is the vehicle
    clock's speed factor if known."""

    def __init__(self, url: str, recorder: Recorder, clock: Clock = WALL,
                 target_system: int | None = None, rate: float | None = None) -> None:
        self.rec, self.clock = recorder, clock
        self.topics = topics = FlightTopics(recorder, clock)
        self.link = open_link(url, tap=recorder.frame, clock=clock)
        self.telemetry = Telemetry(self.link, VehicleClock(rate, clock), on_state=topics.state,
                                   on_statustext=topics.statustext, target_system=target_system,
                                   on_foreign=topics.foreign)
        self.action = Action(self.link, self.telemetry)
        self.offboard = Offboard(self.link, self.telemetry, self.action,
                                 on_sent=self.topics.setpoint)

    def wait_heartbeat(self, timeout_s: float = 10.0) -> Identity:
        """Lock onto the vehicle (LinkError: none, or several and none chosen)."""
        ident = self.telemetry.wait_heartbeat(timeout_s)
        self.topics.vehicle(ident.sysid, ident.compid, ident.persona, ident.vehicle_type)
        return ident

    def phase(self, name: str, detail: str = "") -> None:
        self.topics.phase(name, detail)

    def send_raw(self, raw: bytes) -> MavFrame:
        """Send bytes exactly as recorded (replay); the recorder logs them as a tx frame."""
        return self.link.send_raw(raw)

    def close(self) -> None:
        self.offboard.stop()
        self.telemetry.close()
        self.link.close()
        self.topics.lock(self.telemetry.lock.summary())


def fly_stream(session: RecordedSession, stream: SetpointStream, speed: float,
               stay_s: float = 2.0, prime_s: float = 0.3) -> None:
    """Prime, arm, OFFBOARD, stream `stream` at its rate, hold `stay_s`.

    Times are vehicle seconds; the wall clock runs `speed` times slower. Every setpoint is
    logged on /setpoint/compiled with its send time and /mavlink/tx index.
    """
    clock, off = session.clock, session.offboard
    period_wall = 1.0 / (stream.rate_hz * speed)
    index = 0
    zero = np.zeros(3)

    def send(k: int, t_s: float, phase: str) -> None:
        nonlocal index
        pos, vel, acc = stream.pos_ned_m[k], stream.vel_ned_mps[k], stream.acc_ned_mps2[k]
        if phase != "stream":
            vel, acc = zero, zero
        off.send_setpoint(index, phase, t_s, pos, vel, acc, zero, stream.type_mask)
        index += 1

    session.phase("prime")
    t0 = clock.monotonic_s()
    n_prime = max(3, int(prime_s * stream.rate_hz))
    for i in range(n_prime):
        clock.sleep_until(t0 + i * period_wall)
        send(0, -(n_prime - i) / stream.rate_hz, "prime")
    session.phase("arm")
    if not session.action.arm().ok:
        raise LinkError("arming refused")
    send(0, 0.0, "prime")
    if not session.action.set_mode(session.telemetry.modes.offboard).ok:
        raise LinkError("OFFBOARD refused")
    session.phase("stream", f"{len(stream)} setpoints at {stream.rate_hz:g} Hz")
    t0 = clock.monotonic_s()
    for k in range(len(stream)):
        clock.sleep_until(t0 + k * period_wall)
        send(k, float(stream.t_s[k]), "stream")
    session.phase("stay", f"{stay_s:g} s")
    last = len(stream) - 1
    n_stay = int(stay_s * stream.rate_hz)
    t_end = float(stream.t_s[-1])
    for i in range(1, n_stay + 1):
        clock.sleep_until(t0 + (last + i) * period_wall)
        send(last, t_end + i / stream.rate_hz, "stay")
    session.phase("done")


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
        rec.attach(schemas.ATTACH_MISSION, mission.text.encode(), "application/toml")
        rec.attach(schemas.ATTACH_PLAN, json.dumps(plan.to_dict()).encode(), "application/json")
        rec.attach(schemas.ATTACH_SETPOINTS, json.dumps(stream.to_dict()).encode(),
                   "application/json")
        rec.metadata("run", {"tool": "ras-mav session", "endpoint": f"udpin:127.0.0.1:{port}",
                             "autopilot": options.autopilot, "speed": str(options.speed)})
        rec.metadata("sitl", options.to_metadata())
        session = RecordedSession(f"udpin:127.0.0.1:{port}", rec)
        try:
            session.wait_heartbeat()
            fly_stream(session, stream, options.speed, stay_s)
        finally:
            session.close()
    return log_path
