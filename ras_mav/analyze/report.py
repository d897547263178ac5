"""FlightReport: everything `ras-mav analyze` says about one log, and its text/JSON forms.

`analyze(log)` is pure computation on a FlightLog (no files written); html.py and export.py
turn the report into files. The Markdown summary is what a person reads in a terminal: the
verdict first, then the first violation, then the numbers that explain it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np

from ras_mav.analyze import metrics
from ras_mav.analyze import spec as spec_check
from ras_mav.mission import Mission
from ras_mav.record import FlightLog

# The terminal timeline: every phase, mode and arming change, failsafe and vehicle message.
TIMELINE_KINDS = ("phase", "mode", "arming", "failsafe", "statustext")


@dataclass
class FlightReport:
    log: FlightLog = field(repr=False)
    mission: Mission = field(repr=False)
    track: spec_check.Track = field(repr=False)
    timing: spec_check.Timing
    spec: spec_check.SpecResult
    tracking: metrics.Tracking
    stream: metrics.StreamStats
    link: metrics.LinkStats
    events: list[metrics.Event]
    notes: list[str]

    @property
    def outcome(self) -> dict[str, Any] | None:
        return spec_check.outcome_of(self.log)

    @property
    def aborted(self) -> str | None:
        """Why the flight did not complete (None: it completed, or the log does not say)."""
        o = self.outcome
        return None if o is None or o.get("completed", True) else str(o.get("reason", ""))

    @property
    def ok(self) -> bool:
        """The spec held on a flight that flew the mission to its end."""
        return self.spec.ok and self.aborted is None

    @property
    def truncated(self) -> bool:
        return self.log.truncated

    def truncated_from_s(self) -> float | None:
        """Stream time of the last recovered message, for a truncated log."""
        if not self.log.truncated or self.log.truncated_after_ns is None:
            return None
        mono = self.log.truncated_after_ns - self.log.wall_minus_mono_ns
        return float(self.timing.clock.vehicle_s(mono) - self.timing.t0_vehicle_s)

    def flown_xy(self) -> np.ndarray:
        """Flown field positions (S, 2) in the analysis window."""
        t, w = self.track.t_s, spec_check.recorded_window(self.log)
        lo = w.air_from_vehicle_s if w is not None and w.air_from_vehicle_s is not None \
            else self.timing.t0_vehicle_s - 1.0
        hi = w.air_to_vehicle_s if w is not None and w.air_to_vehicle_s is not None \
            else self.timing.end_vehicle_s
        win = (t >= lo) & (t <= hi)
        return self.mission.frame.from_ned(self.track.pos_ned_m[win])

    def summary(self) -> dict[str, float]:
        """The headline numbers, also what --baseline compares."""
        tr, st = self.tracking, self.stream
        out = {"spec_ok": float(self.ok), "min_clearance": self.spec.verdict.min_clearance,
               "tracking_rms_m": tr.horizontal_rms_m, "tracking_max_m": tr.horizontal_max_m,
               "stream_rate_hz": st.rate_hz, "stream_jitter_wall_ms": st.jitter_wall_ms,
               "stream_gaps": float(st.gaps), "stream_late": float(st.late),
               "flight_s": float(self.spec.sample_t_s[-1]) if len(self.spec.sample_t_s) else 0.0,
               "frames": float(len(self.log.frames))}
        for a in tr.axes[:2]:
            out[f"lag_{a.axis}_s"] = a.lag_s
        for b in self.spec.boxes:
            out[f"clearance_box{b.index}"] = b.min_distance
        out["link_lost"] = float(sum(p["lost"] for p in self.link.peers))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "log": str(self.log.path), "mission": self.mission.name, "ok": self.ok,
            "flown": True, "completed": self.aborted is None, "aborted": self.aborted,
            "truncated": self.truncated, "truncated_from_s": self.truncated_from_s(),
            "chunks": self.log.chunks, "notes": self.notes,
            "clock": {"speed_factor": self.timing.clock.rate, "stretch": self.timing.stretch,
                      "stream_rate_hz": self.timing.rate_hz},
            "spec": self.spec.to_dict(), "tracking": self.tracking.to_dict(),
            "stream": self.stream.to_dict(), "link": self.link.to_dict(),
            "timeline": [e.to_dict() for e in self.events], "summary": self.summary(),
            "metadata": self.log.metadata,
        }


class NotFlown(Exception):
    """The log records a flight that never streamed (aborted before the transit)."""


def not_flown_reason(log: FlightLog) -> str | None:
    """The logged reason when `fly` recorded that nothing was flown, else None."""
    o = spec_check.outcome_of(log)
    if o is None or o.get("flown", True):
        return None
    return str(o.get("reason", "")) or "no reason recorded"


def analyze(log: FlightLog, threshold_m: float = metrics.TRACK_THRESHOLD_M) -> FlightReport:
    """Every check and metric of one flight log. Raises LogFormatError if unusable and
    NotFlown if the log records a flight that never happened."""
    reason = not_flown_reason(log)
    if reason is not None:
        raise NotFlown(reason)
    mission = spec_check.mission_of(log)
    track = spec_check.track_of(log)
    timing = spec_check.timing_of(log, track)
    result = spec_check.check_flown(log, mission, track, timing)
    notes = list(result.notes)
    if log.plan is None:
        notes.append("no plan.json attachment: the planned path is the setpoint stream")
    report = FlightReport(log, mission, track, timing, result,
                          metrics.tracking(log, track, timing, threshold_m),
                          metrics.stream_stats(log, timing), metrics.link_stats(log),
                          metrics.timeline(log, timing), notes)
    for p in report.link.peers:
        if p["seq_frozen"]:
            notes.append(f"{p['direction']} {p['sysid']}/{p['compid']}: the MAVLink sequence "
                         "number never advances, so its loss cannot be measured")
    if log.truncated:
        frm = report.truncated_from_s()
        where = f" from t = {frm:.2f} s on" if frm is not None else ""
        report.notes.insert(0, f"TRUNCATED: the file has no footer; {log.chunks} complete "
                               f"chunks recovered, data missing{where}")
    return report


def compare(report: FlightReport, base: FlightReport) -> list[dict[str, Any]]:
    """Per headline metric: this run, the baseline, and the difference."""
    a, b = report.summary(), base.summary()
    rows = []
    for key in a:
        if key in b:
            va, vb = a[key], b[key]
            diff = va - vb if math.isfinite(va) and math.isfinite(vb) else math.nan
            rows.append({"metric": key, "this": va, "baseline": vb, "diff": diff})
    return rows


def _f(x: Any, spec: str = ".3f") -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not math.isfinite(x):
        return "∞" if x > 0 else "–"
    return format(x, spec)


def markdown(report: FlightReport, baseline: list[dict[str, Any]] | None = None) -> str:
    """The short summary printed on stdout."""
    r, v = report, report.spec.verdict
    head = "SPEC HELD" if r.ok else "SPEC VIOLATED" if not r.spec.ok else \
        f"FLIGHT ABORTED: {r.aborted}"
    lines = [f"# {r.log.path.name}: {head}", ""]
    started = r.log.metadata.get("run", {}).get("start_time") or _start(r.log)
    lines.append(f"mission **{r.mission.name}**, avoid = {v.avoid.value}, "
                 f"{_f(r.summary()['flight_s'], '.1f')} s checked at tau = "
                 f"{r.spec.tau_s:g} s, speed factor {r.timing.clock.rate:.2f}, {started}")
    for n in r.notes:
        lines.append(f"> {n}")
    lines += ["", "| check | result | first violation |", "|---|---|---|"]
    for name, c in v.checks.items():
        req = "" if name in v.required else " (not required)"
        where = "" if c.ok or c.first_time_s is None else f"t = {c.first_time_s:.2f} s"
        res = "ok" if c.ok else "**FAIL**"
        lines.append(f"| {name}{req} | {res} | {where} {c.detail if not c.ok else ''} |")
    fv = r.spec.first_violation_state
    if fv is not None:
        x = fv["x"]
        lines.append("")
        lines.append(f"First violation: **{fv['check']}** at t = {fv['t_s']:.2f} s, "
                     f"x = {x[0]:.3f}, y = {x[2]:.3f}, vx = {x[1]:.3f}, vy = {x[3]:.3f}")
    lines += ["", "| box | bounds | min clearance | at t | inside |", "|---|---|---|---|---|"]
    for b in r.spec.boxes:
        lines.append(f"| {b.index} | {list(b.bounds)} | {_f(b.min_distance)} | "
                     f"{_f(b.t_s, '.2f')} s | {_f(b.inside_s, '.2f')} s |")
    tr, st = r.tracking, r.stream
    lines += ["", f"Tracking (flown − planned, threshold {tr.threshold_m:g} m): horizontal "
              f"RMS {tr.horizontal_rms_m:.3f} m, max {tr.horizontal_max_m:.3f} m", "",
              "| axis | RMS m | max m | above s | lag s |", "|---|---|---|---|---|"]
    for a in tr.axes:
        lines.append(f"| {a.axis} | {a.rms_m:.3f} | {a.max_m:.3f} | {a.above_s:.2f} | "
                     f"{a.lag_s:.2f} |")
    lines += ["", f"Setpoints: {st.count} at {st.rate_hz:.1f} Hz (nominal {st.nominal_hz:g}), "
              f"jitter {st.jitter_wall_ms:.2f} ms, {st.gaps} gaps (longest "
              f"{st.gap_max_s:.3f} s), {st.late} late (max {st.late_max_s:.3f} s)"]
    loss = ", ".join(f"{p['direction']} {p['sysid']}/{p['compid']}: {p['lost']} lost of "
                     f"{p['received'] + p['lost']}" for p in r.link.peers)
    lines.append(f"Link: {loss or 'no frames'}; {r.link.bad_frames} bad frames")
    if r.link.foreign_frames:
        lines.append(f"Other systems: {r.link.foreign_frames} frames not from the vehicle "
                     f"(system {r.link.vehicle_sysid}), never used: " + ", ".join(
                         f"system {s}: {n}" for s, n in r.link.foreign_by_system.items()))
    cmds = ", ".join(f"{c['name']} {c['result'] or 'no ack'}" + (
        "" if c["latency_wall_ms"] is None else f" in {c['latency_wall_ms']:.1f} ms")
        for c in r.link.commands)
    if cmds:
        lines.append(f"Commands: {cmds}")
    shown = [e for e in r.events if e.kind in TIMELINE_KINDS]
    if shown:
        rest = len(r.events) - len(shown)
        more = f" (and {rest} log lines: --json or the HTML report has them)" if rest else ""
        lines += ["", "Timeline: " + "; ".join(f"{e.t_s:.2f} s {e.kind} {e.text}"
                                              for e in shown) + more]
    if baseline:
        lines += ["", "| metric | this | baseline | diff |", "|---|---|---|---|"]
        for row in baseline:
            lines.append(f"| {row['metric']} | {_f(row['this'], '.4g')} | "
                         f"{_f(row['baseline'], '.4g')} | {_f(row['diff'], '+.4g')} |")
    return "\n".join(lines) + "\n"


def _start(log: FlightLog) -> str:
    if not log.frames:
        return ""
    wall = (log.frames[0].t_mono_ns + log.wall_minus_mono_ns) / 1e9
    return datetime.fromtimestamp(wall, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
