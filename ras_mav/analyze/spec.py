"""The spec verdict on the flown track: the one flown verdict (flight/verdict.py) on a log.

Clocks: a flight log has three. States carry the vehicle's clock (time_boot_ms, `t_s`) and
the ground's receive time (`t_mono_ns`); setpoints carry the stream's own time (`t_s`, 0 at
the first streamed setpoint) and the ground's send time. A straight-line fit of vehicle time
against ground time (its slope is the SITL speed factor) puts all three on the vehicle's
clock, which is the one the dynamics run on. A log written by `fly` records the window its
verdict judged (in /check/results); analyze judges that same window with the same
function, so the two agree by construction. Without it (older logs, scripted sessions),
the window runs from the stream's t_s = 0 to the last setpoint sent before landing.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ras_mav.errors import LogFormatError, RasMavError
from ras_mav.flight import verdict as flown
from ras_mav.flight.topics import ATTACH_TRANSIT
from ras_mav.mission import Mission, parse_mission
from ras_mav.plan import Plan
from ras_mav.record import FlightLog, schemas
from ras_mav.verify import Verdict

LAND_PHASES = ("land", "landing", "disarm")


@dataclass
class ClockMap:
    """vehicle_s = offset_s + rate * mono_s (rate: the SITL's speed factor, 1 for real)."""

    offset_s: float
    rate: float

    def vehicle_s(self, t_mono_ns: np.ndarray | int) -> np.ndarray:
        return self.offset_s + self.rate * (np.asarray(t_mono_ns, np.int64) / 1e9)


@dataclass
class Track:
    """Flown telemetry: t_s (S,) vehicle seconds; pos_ned_m, vel_ned_mps (S, 3)."""

    t_s: np.ndarray
    t_mono_ns: np.ndarray
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    mode: list[str]
    armed: np.ndarray


@dataclass
class Timing:
    """Where the setpoint stream sits on the vehicle clock."""

    clock: ClockMap
    t0_vehicle_s: float  # vehicle time of stream t_s = 0
    end_vehicle_s: float  # last setpoint before landing
    stretch: float
    rate_hz: float


@dataclass
class BoxClearance:
    index: int
    bounds: tuple[float, float, float, float]
    min_distance: float  # field units; 0 means the track touched or entered it
    t_s: float | None  # stream time of the closest approach
    at_xy: tuple[float, float] | None
    inside_s: float  # time spent inside (touching counts)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class SpecResult:
    verdict: Verdict
    samples: np.ndarray  # (N+1, 4) flown field states at the check's sample times
    sample_t_s: np.ndarray  # (N+1,) stream time of each sample
    tau_s: float  # the step between samples: the plan's tau times the compiler's stretch
    boxes: list[BoxClearance]
    first_violation_state: dict[str, Any] | None
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.verdict.ok

    def to_dict(self) -> dict[str, Any]:
        return {**self.verdict.to_dict(), "tau_s": self.tau_s, "samples": len(self.samples),
                "boxes": [b.to_dict() for b in self.boxes],
                "first_violation_state": self.first_violation_state, "notes": self.notes}


def mission_of(log: FlightLog) -> Mission:
    """The mission the flight flew, from its attached mission.toml."""
    if log.mission_text is None:
        raise LogFormatError(f"{log.path}: no {schemas.ATTACH_MISSION} attachment: the spec "
                             "cannot be checked")
    try:
        return parse_mission(tomllib.loads(log.mission_text),
                             f"{log.path}:{schemas.ATTACH_MISSION}", log.mission_text)
    except tomllib.TOMLDecodeError as exc:
        raise LogFormatError(f"{log.path}: attached mission is not TOML ({exc})") from None
    except RasMavError as exc:
        raise LogFormatError(f"{log.path}: attached mission: {exc}") from None


def vehicle_sysid(log: FlightLog) -> int | None:
    """The vehicle's system id as the flight locked it (`lock`, else `vehicle` metadata)."""
    for name, key in (("lock", "vehicle_sysid"), ("vehicle", "sysid")):
        text = log.metadata.get(name, {}).get(key, "")
        if text.isdigit():
            return int(text)
    return None


def track_of(log: FlightLog) -> Track:
    """The flown track: /vehicle/state, or LOCAL_POSITION_NED if the log has no states."""
    st = log.states
    if len(st.t_s):
        return Track(st.t_s, st.t_mono_ns, st.pos_ned_m, st.vel_ned_mps, st.mode, st.armed)
    rows = log.topic(schemas.decoded_topic("rx", "LOCAL_POSITION_NED"))
    me = vehicle_sysid(log)
    if me is not None:  # the vehicle's positions only, never another system's
        sysid_of = {f.index: f.sysid for f in log.frames if f.direction == "rx"}
        rows = [r for r in rows if sysid_of.get(int(r.get("index", -1)), me) == me]
    if not rows:
        raise LogFormatError(f"{log.path}: no vehicle states or LOCAL_POSITION_NED recovered")
    return Track(np.array([r["time_boot_ms"] / 1000.0 for r in rows]),
                 np.array([r["t_mono_ns"] for r in rows], np.int64),
                 np.array([[r["x"], r["y"], r["z"]] for r in rows], float),
                 np.array([[r["vx"], r["vy"], r["vz"]] for r in rows], float),
                 [""] * len(rows), np.zeros(len(rows), bool))


def fit_clock(track: Track) -> ClockMap:
    """Least-squares vehicle time against ground time (rate 1 if too few points)."""
    mono = track.t_mono_ns.astype(np.float64) / 1e9
    if len(mono) < 2 or np.ptp(mono) <= 0:
        return ClockMap(float(track.t_s[0] - mono[0]) if len(mono) else 0.0, 1.0)
    m0 = mono.mean()
    rate, off = np.polyfit(mono - m0, track.t_s, 1)
    return ClockMap(float(off - rate * m0), float(rate))


def timing_of(log: FlightLog, track: Track) -> Timing:
    sp = log.setpoints
    if not len(sp.t_s):
        raise LogFormatError(f"{log.path}: no setpoints recovered: nothing to check")
    clock = fit_clock(track)
    meta = _setpoint_meta(log)
    stretch = float(meta.get("stretch", 1.0))
    rate = float(meta["rate_hz"]) if "rate_hz" in meta else None
    recorded = recorded_window(log)
    if recorded is not None:
        return Timing(clock, recorded.t0_vehicle_s, recorded.end_vehicle_s, stretch,
                      rate or _median_rate(sp.t_s[stream_mask(sp.phase)]))
    sent_v = clock.vehicle_s(sp.t_mono_ns)
    streamed = stream_mask(sp.phase)
    lead = sent_v[streamed] - sp.t_s[streamed]
    t0 = float(np.percentile(lead, 5))  # on-time sends; late ones only lift the lead
    flying = np.array([p not in LAND_PHASES for p in sp.phase])
    end = float(sent_v[flying].max()) if flying.any() else float(sent_v.max())
    return Timing(clock, t0, min(end, float(track.t_s.max())), stretch,
                  rate or _median_rate(sp.t_s[streamed]))


def _median_rate(t_s: np.ndarray) -> float:
    d = np.diff(t_s)
    return 1.0 / float(np.median(d)) if len(d) and np.median(d) > 0 else 50.0


def outcome_of(log: FlightLog) -> dict[str, Any] | None:
    """How `fly` said the flight ended (flown, completed, reason), or None (older logs)."""
    for check in log.checks:
        if check.get("kind") == "outcome":
            return check
    return None


def transit_of(log: FlightLog) -> Plan | None:
    """The transit plan `fly` flew to the plan's start (None if the log has none)."""
    blob = log.attachments.get(ATTACH_TRANSIT)
    if blob is None:
        return None
    try:
        return Plan.from_dict(json.loads(blob), f"{log.path}:{ATTACH_TRANSIT}")
    except (ValueError, RasMavError):
        return None


def recorded_window(log: FlightLog) -> flown.FlownWindow | None:
    """The window `fly` judged, from the log's flown /check/results (None if absent)."""
    for check in log.checks:
        if check.get("kind") == "flown":
            return flown.FlownWindow.from_extra(check)
    return None


def _setpoint_meta(log: FlightLog) -> dict[str, Any]:
    blob = log.attachments.get(schemas.ATTACH_SETPOINTS)
    if blob is None:
        return {}
    try:
        data = json.loads(blob)
    except ValueError:
        return {}
    return {k: data[k] for k in ("stretch", "rate_hz", "reach_t_s") if k in data}


def stream_mask(phases: list[str]) -> np.ndarray:
    """Setpoints on the stream's clock: phase "stream" (t_s counts from 0 there; prime,
    goto and stay setpoints carry their own or no stream time), else every setpoint."""
    mask = np.array([p == "stream" for p in phases], bool)
    return mask if mask.any() else np.ones(len(phases), bool)


def interp_track(track: Track, t_vehicle_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Track position and velocity (M, 3) at vehicle times, linear between samples."""
    return flown.interp_track(track.t_s, track.pos_ned_m, track.vel_ned_mps, t_vehicle_s)


def check_flown(log: FlightLog, mission: Mission, track: Track, timing: Timing) -> SpecResult:
    """Resample the track at tau from the stream's start and check every part of the spec."""
    prob = mission.problem
    window = recorded_window(log) or flown.FlownWindow(
        timing.t0_vehicle_s, timing.end_vehicle_s, prob.dynamics.tau_s * timing.stretch)
    step_v = window.step_s
    notes: list[str] = []
    first_v = max(timing.t0_vehicle_s, float(track.t_s.min()))
    if first_v > timing.t0_vehicle_s + step_v:
        notes.append(f"telemetry starts {first_v - timing.t0_vehicle_s:.2f} s after the stream")
    sp = log.setpoints
    keep = np.array([ph == "stream" for ph in sp.phase], bool)
    cmd = flown.Commanded(np.nan_to_num(sp.acc_ned_mps2[keep]),
                          np.nan_to_num(sp.feedback_ned_m[keep]))
    judged = flown.flown_verdict(mission, track.t_s, track.pos_ned_m, track.vel_ned_mps,
                                 window, cmd)
    verdict, samples, sample_t = judged.verdict, judged.samples, judged.sample_t_s
    # Per-box clearance on every telemetry sample in the window (the whole airborne span
    # when the log has one: the transit and the landing too), plus the tau samples.
    lo_v = window.air_from_vehicle_s if window.air_from_vehicle_s is not None \
        else timing.t0_vehicle_s
    hi_v = window.air_to_vehicle_s if window.air_to_vehicle_s is not None \
        else timing.end_vehicle_s
    in_win = (track.t_s >= lo_v) & (track.t_s <= hi_v)
    dense_xy = np.vstack([mission.frame.from_ned(track.pos_ned_m[in_win]), samples[:, [0, 2]]])
    dense_t = np.concatenate([track.t_s[in_win] - timing.t0_vehicle_s, sample_t])
    order = np.argsort(dense_t, kind="stable")
    dense_xy, dense_t = dense_xy[order], dense_t[order]
    dt = np.diff(dense_t, append=dense_t[-1] if len(dense_t) else 0.0)
    boxes = []
    for i, box in enumerate(prob.unsafe):
        if not len(dense_xy):
            boxes.append(BoxClearance(i, box.bounds, math.inf, None, None, 0.0))
            continue
        d = box.distances(dense_xy)
        j = int(np.argmin(d))
        boxes.append(BoxClearance(i, box.bounds, float(d[j]), float(dense_t[j]),
                                  (float(dense_xy[j, 0]), float(dense_xy[j, 1])),
                                  float(dt[d <= 0].sum())))
    fv = verdict.first_violation
    fv_state = None
    on = judged.for_check(fv.name) if fv is not None else judged  # avoid: airborne samples
    if fv is not None and fv.first_step is not None and fv.first_step < len(on.samples):
        k = fv.first_step
        fv.first_time_s = float(on.sample_t_s[k])
        x = on.samples[k]
        fv_state = {"check": fv.name, "step": k, "t_s": float(on.sample_t_s[k]),
                    "x": [float(v) for v in x], "pos_ned_m": [float(v) for v in on.pos_ned_m[k]],
                    "vel_ned_mps": [float(v) for v in on.vel_ned_mps[k]]}
    if log.truncated:
        notes.append("log truncated: the track ends where the recovered data ends")
    return SpecResult(verdict, samples, sample_t, step_v, boxes, fv_state, notes)
