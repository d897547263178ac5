"""Replay a flight log: re-send its recorded /mavlink/tx frames with their original timing.

Every frame the ground sent (heartbeats, commands, setpoints) goes out again byte for byte
at its recorded offset from the first one, divided by `speed`; the clock starts at the new
endpoint's first HEARTBEAT, as the original flight's did. The new session is recorded as a
normal flight log (attachments copied, setpoints re-logged against their new tx frames), so
`ras-mav analyze` reads it like any other. `replay_check` re-flies on a fresh SITL started
as the original one was (same start, disturbances and seed) and compares the flown tracks.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.analyze.session import RecordedSession
from ras_mav.analyze.spec import Track, interp_track, mission_of, timing_of, track_of, vehicle_sysid
from ras_mav.clock import WALL, Clock
from ras_mav.errors import LinkError, LogFormatError, UsageError
from ras_mav.record import FlightLog, Recorder, schemas
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port

# Two flights of the same stream on the same seeded SITL differ by host scheduling jitter
# (send times, the SITL's physics tick phase), which grows with the speed factor: measured
# here 1.6 cm at SITL speed 2 and 5, 7.7 cm at 10 (2 cores). Replay --check passes when
# the largest horizontal deviation between the two flown tracks, over the stream and the
# stay, is at most REPLAY_TOL_M; --sitl slows the replay to SITL_SPEED_MAX by default.
REPLAY_TOL_M = 0.05
SITL_SPEED_MAX = 5.0
_TAIL_S = 0.5  # wall seconds of telemetry kept after the last frame


@dataclass
class ReplayResult:
    log: Path
    frames_sent: int
    setpoints: int
    duration_wall_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"log": str(self.log), "frames_sent": self.frames_sent,
                "setpoints": self.setpoints, "duration_wall_s": self.duration_wall_s}


@dataclass
class Deviation:
    max_m: float  # largest horizontal distance between the two flown tracks
    at_t_s: float  # stream time of it
    rms_m: float
    compared_s: float  # length of the common window
    tolerance_m: float

    @property
    def ok(self) -> bool:
        return self.max_m <= self.tolerance_m

    def to_dict(self) -> dict[str, Any]:
        return {**self.__dict__, "ok": self.ok}


def replay(src: FlightLog, url: str, out: Path, speed: float = 1.0,
           meta: dict[str, str] | None = None, clock: Clock = WALL,
           target_system: int | None = None, rate: float | None = None) -> ReplayResult:
    """Re-send src's tx frames to `url` with their timing / speed; record to `out`.

    The endpoint's vehicle is locked as `fly` locks it (`target_system` picks one among
    several); it must be the system the recorded frames address, since they go out as they
    are (LinkError otherwise, before any is sent)."""
    if not (math.isfinite(speed) and speed > 0):
        raise UsageError("--speed", "a positive number", speed)
    tx = [f for f in src.frames if f.direction == "tx"]
    if not tx:
        raise LogFormatError(f"{src.path}: no /mavlink/tx frames to replay")
    by_tx = {int(k): i for i, k in enumerate(src.setpoints.tx_index) if k >= 0}
    t_first = tx[0].t_mono_ns
    phases = sorted(src.phases)
    with Recorder(out) as rec:
        for name, blob in src.attachments.items():
            rec.attach(name, blob)
        for name, data in src.metadata.items():
            if name not in ("clock", "run", "replay", "lock", "vehicle"):
                rec.metadata(name, data)
        rec.metadata("run", {"tool": "ras-mav replay", "endpoint": url,
                             "source": src.path.name, "speed": f"{speed:g}"})
        rec.metadata("replay", {"source": str(src.path), "speed": f"{speed:g}",
                                **(meta or {})})
        session = RecordedSession(url, rec, clock, target_system, rate)
        try:
            _check_vehicle(src, session.wait_heartbeat().sysid, url)
            start = clock.monotonic_ns()
            p = 0
            n_sp = 0
            for f in tx:
                due = start + (f.t_mono_ns - t_first) / speed
                while p < len(phases) and phases[p][0] <= f.t_mono_ns:
                    t_p = int(start + (phases[p][0] - t_first) / speed)
                    rec.message(schemas.PHASE, {"t_mono_ns": t_p, "phase": phases[p][1],
                                                "detail": phases[p][2]}, t_p)
                    p += 1
                clock.sleep_until(due / 1e9)
                frame = session.send_raw(f.raw)
                k = by_tx.get(f.index)
                if k is not None:
                    _log_setpoint(rec, src, k, frame.t_mono_ns, frame.index)
                    n_sp += 1
            clock.sleep_until(clock.monotonic_s() + _TAIL_S)
            for t_p0, name, detail in phases[p:]:
                t_p = int(start + (t_p0 - t_first) / speed)
                rec.message(schemas.PHASE, {"t_mono_ns": t_p, "phase": name, "detail": detail},
                            t_p)
        finally:
            session.close()
        wall = (clock.monotonic_ns() - start) / 1e9
    return ReplayResult(out, len(tx), n_sp, wall)


def _check_vehicle(src: FlightLog, sysid: int, url: str) -> None:
    recorded = vehicle_sysid(src)
    if recorded is not None and recorded != sysid:
        raise LinkError(f"{url}: the vehicle is system {sysid}, but {src.path.name} addresses "
                        f"system {recorded} (its frames are re-sent as recorded)")


def _log_setpoint(rec: Recorder, src: FlightLog, k: int, t_mono_ns: int, tx_index: int) -> None:
    sp = src.setpoints
    rec.message(schemas.SETPOINT, {
        "index": k, "phase": sp.phase[k], "t_s": float(sp.t_s[k]), "t_mono_ns": t_mono_ns,
        "tx_index": tx_index, "pos_ned_m": sp.pos_ned_m[k], "vel_ned_mps": sp.vel_ned_mps[k],
        "acc_ned_mps2": sp.acc_ned_mps2[k], "feedback_ned_m": sp.feedback_ned_m[k],
        "type_mask": int(sp.type_mask[k])}, t_mono_ns)


def sitl_options_of(log: FlightLog, speed: float = 1.0) -> SitlOptions:
    """The SITL a log was flown on: its `sitl` metadata, else `fly --sitl`'s convention
    (on the ground at the mission's start, the mission's disturbances and seed, the speed
    factor fitted from the log's clocks), times `speed`. A lockstep flight (speed 1 in
    vehicle time) is replayed on a wall-clock SITL: the replay re-sends on the wall."""
    opts = SitlOptions.from_metadata(log.metadata.get("sitl", {}))
    if opts is None:
        autopilot = log.metadata.get("vehicle", {}).get("autopilot", "px4")
        rate = timing_of(log, track_of(log)).clock.rate
        opts = SitlOptions.for_mission(mission_of(log), round(rate, 2), autopilot)
    opts.speed *= speed
    opts.lockstep = False
    return opts


def replay_sitl(src: FlightLog, out: Path, speed: float = 1.0) -> ReplayResult:
    """Replay on a fresh SITL process started as the original flight's was."""
    opts = sitl_options_of(src, speed)
    port = free_udp_port()
    with SitlProcess(opts, port):
        return replay(src, f"udpin:127.0.0.1:{port}", out, speed,
                      {"sitl": json.dumps(opts.__dict__)}, rate=opts.speed)


def deviation(a: FlightLog, b: FlightLog, tolerance_m: float = REPLAY_TOL_M) -> Deviation:
    """Largest horizontal distance between two flown tracks on their common stream clock."""
    ta, tb = track_of(a), track_of(b)
    ma, mb = timing_of(a, ta), timing_of(b, tb)
    end = min(ma.end_vehicle_s - ma.t0_vehicle_s, mb.end_vehicle_s - mb.t0_vehicle_s)
    t = np.arange(0.0, max(end, 0.0) + 1e-9, 0.02)
    pa, pb = _at(ta, ma.t0_vehicle_s + t), _at(tb, mb.t0_vehicle_s + t)
    d = np.hypot(*(pa[:, :2] - pb[:, :2]).T)
    if not len(d):
        return Deviation(math.inf, 0.0, math.inf, 0.0, tolerance_m)
    j = int(np.argmax(d))
    return Deviation(float(d[j]), float(t[j]), float(np.sqrt(np.mean(d * d))), float(end),
                     tolerance_m)


def _at(track: Track, t_vehicle_s: np.ndarray) -> np.ndarray:
    return interp_track(track, t_vehicle_s)[0]

