"""Flight metrics: tracking error, the setpoint stream's timing, link loss, and the timeline.

Each function takes the FlightLog (plus the clock placement from spec.py) and returns a
small dataclass with a `to_dict()`. Times are on the stream's clock (vehicle seconds since
stream t_s = 0) unless a name says `_wall_` (ground monotonic, what the sender experienced).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ras_mav.analyze.spec import Timing, Track, stream_mask, vehicle_sysid
from ras_mav.link import _protocol as protocol
from ras_mav.record import FlightLog, schemas

AXES = ("north", "east", "down")
TRACK_THRESHOLD_M = 0.10  # "time above threshold" counts |error| beyond this
_LAG_MAX_S = 1.0
_LAG_STEP_S = 0.01


@dataclass
class AxisTracking:
    axis: str
    rms_m: float
    max_m: float
    above_s: float  # time with |error| > threshold
    lag_s: float  # shift of the planned track that best matches the flown one

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class Tracking:
    """Flown minus planned (setpoint without the ground-side feedback) per NED axis.
    t_s (S,), error_m (S, 3), planned/flown (S, 3) on the stream clock."""

    axes: list[AxisTracking]
    threshold_m: float
    horizontal_rms_m: float
    horizontal_max_m: float
    t_s: np.ndarray = field(repr=False)
    error_m: np.ndarray = field(repr=False)
    planned_ned_m: np.ndarray = field(repr=False)
    flown_ned_m: np.ndarray = field(repr=False)
    planned_vel_ned_mps: np.ndarray = field(repr=False)
    flown_vel_ned_mps: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"threshold_m": self.threshold_m, "horizontal_rms_m": self.horizontal_rms_m,
                "horizontal_max_m": self.horizontal_max_m,
                "axes": {a.axis: a.to_dict() for a in self.axes}}


def tracking(log: FlightLog, track: Track, timing: Timing,
             threshold_m: float = TRACK_THRESHOLD_M) -> Tracking:
    sp = log.setpoints
    keep = stream_mask(sp.phase)
    st, order = sp.t_s[keep], np.argsort(sp.t_s[keep], kind="stable")
    st = st[order]
    plan_pos = (sp.pos_ned_m[keep] - np.nan_to_num(sp.feedback_ned_m[keep]))[order]
    plan_vel = sp.vel_ned_mps[keep][order]
    t = track.t_s - timing.t0_vehicle_s
    win = (t >= st[0]) & (t <= timing.end_vehicle_s - timing.t0_vehicle_s)
    t = t[win]
    flown, flown_v = track.pos_ned_m[win], track.vel_ned_mps[win]
    planned = np.column_stack([np.interp(t, st, plan_pos[:, i]) for i in range(3)])
    planned_v = np.column_stack([np.interp(t, st, plan_vel[:, i]) for i in range(3)])
    err = flown - planned
    dt = np.diff(t, append=t[-1]) if len(t) else np.zeros(0)
    axes = []
    for i, name in enumerate(AXES):
        e = err[:, i]
        lag = _lag(t, flown[:, i], st, plan_pos[:, i]) if len(t) > 3 else 0.0
        axes.append(AxisTracking(name, _rms(e), float(np.max(np.abs(e))) if len(e) else 0.0,
                                 float(dt[np.abs(e) > threshold_m].sum()), lag))
    h = np.hypot(err[:, 0], err[:, 1])
    return Tracking(axes, threshold_m, _rms(h), float(h.max()) if len(h) else 0.0, t, err,
                    planned, flown, planned_v, flown_v)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else 0.0


def _lag(t: np.ndarray, flown: np.ndarray, st: np.ndarray, planned: np.ndarray) -> float:
    """The delay L in [0, 1] s minimising rms(flown(t) - planned(t - L)); 0 if flat."""
    if np.ptp(planned) < 1e-6:
        return 0.0
    lags = np.arange(0.0, _LAG_MAX_S + 1e-9, _LAG_STEP_S)
    cost = [np.mean((flown - np.interp(t - lag, st, planned)) ** 2) for lag in lags]
    return float(lags[int(np.argmin(cost))])


@dataclass
class StreamStats:
    """The setpoint stream as sent: rate on the vehicle clock, intervals on the wall."""

    count: int
    rate_hz: float  # achieved, vehicle clock
    nominal_hz: float
    interval_mean_wall_ms: float
    jitter_wall_ms: float  # standard deviation of the send interval
    interval_max_wall_ms: float
    gaps: int  # intervals longer than twice the nominal period
    gap_max_s: float  # the longest interval, vehicle seconds
    late: int  # setpoints sent more than one period after their stream time
    late_max_s: float
    intervals_wall_ms: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "intervals_wall_ms"}


def stream_stats(log: FlightLog, timing: Timing) -> StreamStats:
    sp = log.setpoints
    keep = stream_mask(sp.phase)
    mono = np.sort(sp.t_mono_ns[keep])
    sent_v = timing.clock.vehicle_s(sp.t_mono_ns[keep])
    d_wall = np.diff(mono) / 1e6
    d_v = d_wall / 1e3 * timing.clock.rate
    period_v = 1.0 / timing.rate_hz
    span_v = float(sent_v.max() - sent_v.min()) if len(sent_v) > 1 else 0.0
    lateness = sent_v - sp.t_s[keep] - timing.t0_vehicle_s
    return StreamStats(
        count=int(keep.sum()),
        rate_hz=(len(sent_v) - 1) / span_v if span_v > 0 else 0.0,
        nominal_hz=timing.rate_hz,
        interval_mean_wall_ms=float(d_wall.mean()) if len(d_wall) else 0.0,
        jitter_wall_ms=float(d_wall.std()) if len(d_wall) else 0.0,
        interval_max_wall_ms=float(d_wall.max()) if len(d_wall) else 0.0,
        gaps=int(np.sum(d_v > 2 * period_v)),
        gap_max_s=float(d_v.max()) if len(d_v) else 0.0,
        late=int(np.sum(lateness > period_v)),
        late_max_s=float(max(lateness.max(), 0.0)) if len(lateness) else 0.0,
        intervals_wall_ms=d_wall,
    )


@dataclass
class LinkStats:
    """Per (sysid, compid, direction): frames seen and lost (MAVLink seq gaps, mod 256)."""

    peers: list[dict[str, Any]]
    bad_frames: int  # rx bytes that did not parse or failed their CRC
    commands: list[dict[str, Any]]  # each COMMAND_LONG: command, result, latency_wall_ms
    vehicle_sysid: int | None = None  # the system the ground locked onto (None: unknown)
    foreign_frames: int = 0  # rx frames from any other system (never used by the ground)
    foreign_by_system: dict[int, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {**self.__dict__,
                "foreign_by_system": {str(k): v for k, v in self.foreign_by_system.items()}}


def _foreign(log: FlightLog, me: int | None) -> dict[int, int]:
    """rx frames (parsed) per system other than the vehicle's."""
    counts: dict[int, int] = {}
    if me is None:
        return counts
    for f in log.frames:
        if f.direction == "rx" and f.crc_ok and f.sysid != me:
            counts[f.sysid] = counts.get(f.sysid, 0) + 1
    return dict(sorted(counts.items()))


def link_stats(log: FlightLog) -> LinkStats:
    last: dict[tuple[int, int, str], int] = {}
    seen: dict[tuple[int, int, str], int] = {}
    lost: dict[tuple[int, int, str], int] = {}
    repeats: dict[tuple[int, int, str], int] = {}
    bad = 0
    for f in log.frames:
        if not f.crc_ok:
            bad += 1
            continue
        key = (f.sysid, f.compid, f.direction)
        if key in last:
            gap = (f.seq - last[key] - 1) % 256
            if gap == 255:  # the same seq again: a duplicate or a sender that never counts
                repeats[key] += 1
            else:
                lost[key] += gap
        else:
            lost[key] = repeats[key] = 0
        last[key] = f.seq
        seen[key] = seen.get(key, 0) + 1
    peers = []
    for key in sorted(seen):
        n, k = seen[key], lost[key]
        peers.append({"sysid": key[0], "compid": key[1], "direction": key[2], "received": n,
                      "lost": k, "loss_pct": 100.0 * k / (n + k) if n + k else 0.0,
                      "repeated_seq": repeats[key],
                      "seq_frozen": n > 2 and repeats[key] == n - 1})
    acks = log.messages.get(schemas.decoded_topic("rx", "COMMAND_ACK"), [])
    commands = []
    for m in log.messages.get(schemas.decoded_topic("tx", "COMMAND_LONG"), []):
        d = m.data
        ack = next((a.data for a in acks if a.data.get("command") == d.get("command")
                    and a.data["t_mono_ns"] >= d["t_mono_ns"]), None)
        commands.append({
            "t_mono_ns": d["t_mono_ns"], "command": d.get("command"),
            "name": _CMD_NAMES.get(d.get("command"), str(d.get("command"))),
            "result": None if ack is None else protocol.RESULT_NAMES.get(ack.get("result"),
                                                                   str(ack.get("result"))),
            "latency_wall_ms": None if ack is None else (ack["t_mono_ns"] - d["t_mono_ns"]) / 1e6,
        })
    me = vehicle_sysid(log)
    foreign = _foreign(log, me)
    return LinkStats(peers, bad, commands, me, sum(foreign.values()), foreign)


_CMD_NAMES = {protocol.CMD_NAV_LAND: "NAV_LAND", protocol.CMD_NAV_TAKEOFF: "NAV_TAKEOFF",
              protocol.CMD_DO_SET_MODE: "DO_SET_MODE",
              protocol.CMD_COMPONENT_ARM_DISARM: "ARM_DISARM",
              protocol.CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL",
              protocol.CMD_REQUEST_MESSAGE: "REQUEST_MESSAGE"}


@dataclass
class Event:
    t_s: float  # stream clock (vehicle seconds since stream t_s = 0); negative before it
    kind: str  # mode, arming, phase, failsafe, statustext, log
    text: str

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def timeline(log: FlightLog, timing: Timing) -> list[Event]:
    """Mode and arming changes (the vehicle's HEARTBEATs, no other system's), phases,
    failsafes, STATUSTEXT, log lines."""

    def at(mono_ns: int) -> float:
        return float(timing.clock.vehicle_s(mono_ns) - timing.t0_vehicle_s)

    events: list[Event] = []
    mode, armed = None, None
    me = vehicle_sysid(log)
    sysid_of = {f.index: f.sysid for f in log.frames if f.direction == "rx"} if me else {}
    for m in log.messages.get(schemas.decoded_topic("rx", "HEARTBEAT"), []):
        d = m.data
        if d.get("autopilot") == protocol.MAV_AUTOPILOT_INVALID or \
                (me is not None and sysid_of.get(int(d.get("index", -1)), me) != me):
            continue
        name = protocol.mode_map(d.get("autopilot", 0)).name_of(int(d.get("custom_mode", 0)))
        arm = bool(int(d.get("base_mode", 0)) & protocol.MAV_MODE_FLAG_SAFETY_ARMED)
        if name != mode:
            events.append(Event(at(d["t_mono_ns"]), "mode", name))
            mode = name
        if arm != armed:
            events.append(Event(at(d["t_mono_ns"]), "arming", "armed" if arm else "disarmed"))
            armed = arm
    for t, phase, detail in log.phases:
        events.append(Event(at(t), "phase", f"{phase}{': ' + detail if detail else ''}"))
    w = log.wall_minus_mono_ns
    for rec in log.logs:
        ts = rec.get("timestamp") or {}
        mono = int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0)) - w
        text = str(rec.get("message", ""))
        kind = ("failsafe" if "failsafe" in text.lower()
                else "statustext" if rec.get("name") == "vehicle" else "log")
        events.append(Event(at(mono), kind, text))
    for m in log.messages.get(schemas.PLAN_REPLAN, []):
        d = m.data
        events.append(Event(at(int(d.get("t_mono_ns", 0))), "replan",
                            f"{d.get('action', 'replan')}: {d.get('reason', '')}"))
    events.sort(key=lambda e: e.t_s)
    return events


def replan_paths(log: FlightLog) -> list[np.ndarray]:
    """The positions (K, 2), field units, of each plan made in flight (/plan/replan)."""
    out = []
    for m in log.messages.get(schemas.PLAN_REPLAN, []):
        states = np.asarray(m.data.get("states") or [], float)
        if states.ndim == 2 and states.shape[1] == 4:
            out.append(states[:, [0, 2]])
    return out


def mode_changes(events: list[Event]) -> list[Event]:
    return [e for e in events if e.kind in ("mode", "failsafe", "replan")]
