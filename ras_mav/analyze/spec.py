"""The spec verdict on the flown track: telemetry resampled at tau, checked by verify.py.

Clocks: a flight log has three. States carry the vehicle's clock (time_boot_ms, `t_s`) and
the ground's receive time (`t_mono_ns`); setpoints carry the stream's own time (`t_s`, 0 at
the first streamed setpoint) and the ground's send time. A straight-line fit of vehicle time
against ground time (its slope is the SITL speed factor) puts all three on the vehicle's
clock, which is the one the dynamics run on. The flown track is judged from the stream's
t_s = 0 to the last setpoint sent before landing, every tau times the compiler's stretch,
with velocities as flown (see compiler.ned_track_to_field).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ras_mav.compiler import ned_track_to_field
from ras_mav.errors import LogFormatError, RasMavError
from ras_mav.mission import Mission, parse_mission
from ras_mav.record import FlightLog
from ras_mav.record import schemas as S
from ras_mav.verify import Verdict, check_trajectory

# Slack on the flown track's bounds (field units, per second or per s²): telemetry is noisy
# and the input is a difference of two measured velocities, so a flown |u| of 1.04 is not a
# violation of u_max = 1 that the vehicle committed. Positions (domain, avoid, reach) get
# no slack; rest at the end is |v| <= FLOWN_REST_TOL. The same numbers as the executive's
# own verdict at the end of `fly`, so the two agree on the same track.
FLOWN_BOUND_TOL = 0.05
FLOWN_REST_TOL = 0.05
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
        raise LogFormatError(f"{log.path}: no {S.ATTACH_MISSION} attachment: the spec "
                             "cannot be checked")
    try:
        return parse_mission(tomllib.loads(log.mission_text), f"{log.path}:{S.ATTACH_MISSION}",
                             log.mission_text)
    except tomllib.TOMLDecodeError as exc:
        raise LogFormatError(f"{log.path}: attached mission is not TOML ({exc})") from None
    except RasMavError as exc:
        raise LogFormatError(f"{log.path}: attached mission: {exc}") from None


def track_of(log: FlightLog) -> Track:
    """The flown track: /vehicle/state, or LOCAL_POSITION_NED if the log has no states."""
    st = log.states
    if len(st.t_s):
        return Track(st.t_s, st.t_mono_ns, st.pos_ned_m, st.vel_ned_mps, st.mode, st.armed)
    rows = log.topic(S.decoded_topic("rx", "LOCAL_POSITION_NED"))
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
    sent_v = clock.vehicle_s(sp.t_mono_ns)
    streamed = stream_mask(sp.phase)
    lead = sent_v[streamed] - sp.t_s[streamed]
    t0 = float(np.percentile(lead, 5))  # on-time sends; late ones only lift the lead
    flying = np.array([p not in LAND_PHASES for p in sp.phase])
    end = float(sent_v[flying].max()) if flying.any() else float(sent_v.max())
    meta = _setpoint_meta(log)
    stretch = float(meta.get("stretch", 1.0))
    if "rate_hz" in meta:
        rate = float(meta["rate_hz"])
    else:
        d = np.diff(sp.t_s[streamed])
        rate = 1.0 / float(np.median(d)) if len(d) and np.median(d) > 0 else 50.0
    return Timing(clock, t0, min(end, float(track.t_s.max())), stretch, rate)


def _setpoint_meta(log: FlightLog) -> dict[str, Any]:
    blob = log.attachments.get(S.ATTACH_SETPOINTS)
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
    order = np.argsort(track.t_s, kind="stable")
    t = track.t_s[order]
    pos = np.column_stack([np.interp(t_vehicle_s, t, track.pos_ned_m[order, i])
                           for i in range(3)])
    vel = np.column_stack([np.interp(t_vehicle_s, t, track.vel_ned_mps[order, i])
                           for i in range(3)])
    return pos, vel


def check_flown(log: FlightLog, mission: Mission, track: Track, timing: Timing) -> SpecResult:
    """Resample the track at tau from the stream's start and check every part of the spec."""
    prob = mission.problem
    tau = prob.dynamics.tau_s
    step_v = tau * timing.stretch
    notes: list[str] = []
    first_v = max(timing.t0_vehicle_s, float(track.t_s.min()))
    if first_v > timing.t0_vehicle_s + step_v:
        notes.append(f"telemetry starts {first_v - timing.t0_vehicle_s:.2f} s after the stream")
    n = int(math.floor((timing.end_vehicle_s - timing.t0_vehicle_s) / step_v + 1e-9))
    n = max(n, 0)
    t_v = timing.t0_vehicle_s + np.arange(n + 1) * step_v
    pos, vel = interp_track(track, t_v)
    samples = ned_track_to_field(mission.frame, pos, vel)
    verdict = check_trajectory(prob, samples, None, step_v, rest_tol=FLOWN_REST_TOL,
                               bound_tol=FLOWN_BOUND_TOL)
    verdict.extra["bound_tol"] = FLOWN_BOUND_TOL
    sample_t = np.arange(n + 1) * tau * timing.stretch
    # Per-box clearance on every telemetry sample in the window, plus the tau samples.
    in_win = (track.t_s >= timing.t0_vehicle_s) & (track.t_s <= timing.end_vehicle_s)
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
    if fv is not None and fv.first_step is not None and fv.first_step < len(samples):
        k = fv.first_step
        fv.first_time_s = float(sample_t[k])
        x = samples[k]
        fv_state = {"check": fv.name, "step": k, "t_s": float(sample_t[k]),
                    "x": [float(v) for v in x], "pos_ned_m": [float(v) for v in pos[k]],
                    "vel_ned_mps": [float(v) for v in vel[k]]}
    for c in verdict.checks.values():
        if c.first_step is not None and c.first_step < len(sample_t):
            c.first_time_s = float(sample_t[c.first_step])
    if log.truncated:
        notes.append("log truncated: the track ends where the recovered data ends")
    return SpecResult(verdict, samples, sample_t, step_v, boxes, fv_state, notes)
