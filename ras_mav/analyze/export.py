"""Exports: one CSV per topic, one merged table on a common clock, and a QGC .tlog.

CSV cells: nested objects flatten to dotted names (`pose.position.x`), short arrays of
numbers to indexed names (`pos_ned_m[0]`), anything longer (a plan's state list) to a JSON
cell. The merged table is what pyulog users ask for: one row per tick of a fixed clock
(stream seconds), telemetry linearly interpolated, setpoints, phase and mode held at their
last value at or before the tick. A .tlog is, per frame, the big-endian u64 wall time in
microseconds followed by the raw MAVLink frame (QGroundControl and MAVProxy's format).
"""

from __future__ import annotations

import csv
import io
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.analyze.report import FlightReport
from ras_mav.analyze.spec import interp_track
from ras_mav.fileio import write_atomic
from ras_mav.record import FlightLog

_MAX_INLINE = 8  # arrays longer than this become one JSON cell




def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """One flat row from a JSON message (see the module docstring)."""
    out: dict[str, Any] = {}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(data, list):
        if len(data) <= _MAX_INLINE and all(not isinstance(v, dict | list) for v in data):
            for i, v in enumerate(data):
                out[f"{prefix}[{i}]"] = v
        else:
            out[prefix] = json.dumps(data, separators=(",", ":"))
    else:
        out[prefix or "value"] = data
    return out


def topic_file(topic: str) -> str:
    return topic.strip("/").replace("/", "__") + ".csv"


def topic_csv(log: FlightLog, topic: str) -> str:
    rows = [(m.log_time_ns, flatten(m.data)) for m in log.messages.get(topic, [])]
    cols: dict[str, None] = {}
    for _, r in rows:
        for k in r:
            cols.setdefault(k, None)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["log_time_ns", *cols])
    for t, r in rows:
        w.writerow([t, *(_cell(r.get(k)) for k in cols)])
    return out.getvalue()


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)
    return v


def merged_table(report: FlightReport, rate_hz: float = 20.0) -> tuple[list[str], np.ndarray,
                                                                           list[list[str]]]:
    """Numeric columns (T, C) and text columns (phase, mode) on stream time ticks."""
    r, tm = report, report.timing
    tr = r.track
    t_lo = float(tr.t_s.min() - tm.t0_vehicle_s)
    t_hi = float(tr.t_s.max() - tm.t0_vehicle_s)
    t = np.arange(np.ceil(t_lo * rate_hz), np.floor(t_hi * rate_hz) + 1) / rate_hz
    tv = t + tm.t0_vehicle_s
    pos, vel = interp_track(tr, tv)
    xy = r.mission.frame.from_ned(pos)
    sp = r.log.setpoints
    sent = tm.clock.vehicle_s(sp.t_mono_ns) - tm.t0_vehicle_s
    order = np.argsort(sent, kind="stable")
    j = np.searchsorted(sent[order], t, side="right") - 1
    has = j >= 0
    jj = order[np.maximum(j, 0)]

    def held(a: np.ndarray) -> np.ndarray:
        return np.where(has[:, None], a[jj], np.nan)

    sp_pos, sp_vel = held(sp.pos_ned_m), held(sp.vel_ned_mps)
    sp_t = np.where(has, sp.t_s[jj], np.nan)
    phases = [sp.phase[k] if h else "" for k, h in zip(jj, has)]
    mode_ev = [(e.t_s, e.text) for e in r.events if e.kind == "mode"]
    arm_ev = [(e.t_s, e.text == "armed") for e in r.events if e.kind == "arming"]
    modes = [_held_at(mode_ev, x, "") for x in t]
    armed = np.array([float(_held_at(arm_ev, x, False)) for x in t])
    cols = ["t_s", "t_vehicle_s", "north_m", "east_m", "down_m", "vn_mps", "ve_mps", "vd_mps",
            "x", "y", "sp_t_s", "sp_north_m", "sp_east_m", "sp_down_m", "sp_vn_mps",
            "sp_ve_mps", "sp_vd_mps", "err_north_m", "err_east_m", "armed"]
    num = np.column_stack([t, tv, pos, vel, xy, sp_t, sp_pos, sp_vel,
                           pos[:, :2] - sp_pos[:, :2], armed])
    return cols + ["phase", "mode"], num, [phases, modes]


def _held_at(events: list[tuple[float, Any]], t: float, default: Any) -> Any:
    value = default
    for te, v in events:
        if te <= t:
            value = v
        else:
            break
    return value


def merged_csv(report: FlightReport, rate_hz: float = 20.0) -> str:
    cols, num, text = merged_table(report, rate_hz)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(cols)
    for i in range(len(num)):
        w.writerow([*("" if np.isnan(v) else f"{v:.9g}" for v in num[i]),
                    *(col[i] for col in text)])
    return out.getvalue()


def write_csv_dir(report: FlightReport, out_dir: str | Path, rate_hz: float = 20.0
                  ) -> list[Path]:
    """Every topic's CSV and merged.csv into out_dir; returns the files written."""
    out_dir = Path(out_dir)
    files = [write_atomic(out_dir / topic_file(t), topic_csv(report.log, t).encode())
             for t in sorted(report.log.messages)]
    files.append(write_atomic(out_dir / "merged.csv", merged_csv(report, rate_hz).encode()))
    return files


def tlog_bytes(log: FlightLog) -> tuple[bytes, int]:
    """The .tlog and its frame count (frames that failed their CRC are left out)."""
    w = log.wall_minus_mono_ns
    frames = sorted((f for f in log.frames if f.crc_ok), key=lambda f: f.t_mono_ns)
    parts = [struct.pack(">Q", (f.t_mono_ns + w) // 1000) + f.raw for f in frames]
    return b"".join(parts), len(frames)


def write_tlog(log: FlightLog, path: str | Path) -> int:
    data, n = tlog_bytes(log)
    write_atomic(path, data)
    return n
