"""DIR/results.parquet: a Parquet dataset directory, one part file per batch of rows.

Each batch is written to a hidden temporary name and renamed into place, so a reader (or a
killed campaign) only ever sees whole part files; `pyarrow.parquet.read_table(DIR /
"results.parquet")` reads them all as one table. Every case appears in exactly one part:
--resume only runs the ids that no part holds. DIR/campaign.json says which spec made DIR.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path
from typing import Any

import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from ras_mav.errors import UsageError

RESULTS = "results.parquet"
MANIFEST = "campaign.json"
FORMAT_TAG = "ras-mav.campaign/1"

# Column, type, meaning (units in the names; field units where not said otherwise).
COLUMNS: tuple[tuple[str, pa.DataType, str], ...] = (
    ("case_id", pa.string(), "hash of the case's parameters"),
    ("mode", pa.string(), "plan | fly"),
    ("mission", pa.string(), "mission name"),
    ("mission_file", pa.string(), "as written in the spec"),
    ("planner", pa.string(), "planner name"),
    ("planner_seed", pa.int64(), "seed given to the planner"),
    ("repeat", pa.int64(), "0 .. repeats-1"),
    ("start_x", pa.float64(), "start position x"),
    ("start_vx", pa.float64(), "start velocity x"),
    ("start_y", pa.float64(), "start position y"),
    ("start_vy", pa.float64(), "start velocity y"),
    ("air", pa.string(), "air level name (plan mode: none)"),
    ("seed", pa.int64(), "air seed: SITL disturbances and wind direction"),
    ("wind_n_mps2", pa.float64(), "the wind flown, north"),
    ("wind_e_mps2", pa.float64(), "the wind flown, east"),
    ("fault", pa.string(), "fault level name"),
    ("clock", pa.string(), "fly mode: 'wall xS' (lockstep later)"),
    ("status", pa.string(), "solved | infeasible | invalid | timeout | failed | error | "
                            "worker_died"),
    ("passed", pa.bool_(), "solved and verified; in fly mode also flown ok and truth safe, "
                           "reached and stayed"),
    ("verified", pa.bool_(), "the independent verifier accepts the plan"),
    ("message", pa.string(), "why, in one line"),
    ("margin_used", pa.float64(), "clearance margin the plan keeps"),
    ("planning_time_s", pa.float64(), "planner wall time"),
    ("flight_duration_s", pa.float64(), "planned time to rest in the target"),
    ("reach_time_s", pa.float64(), "planned time of first entry into the target"),
    ("min_clearance", pa.float64(), "plan's smallest distance to a box (field units)"),
    ("flown_ok", pa.bool_(), "the flight completed and its flown verdict holds"),
    ("fly_exit", pa.int64(), "as `ras-mav fly` would exit: 0, 1, 2 (link), 130"),
    ("fly_reason", pa.string(), "the executive's one-line outcome"),
    ("truth_min_clearance_m", pa.float64(), "SITL truth's smallest distance to a box, m"),
    ("truth_reached", pa.bool_(), "SITL truth entered the target (position and speed)"),
    ("truth_stayed", pa.bool_(), "and never left the target box afterwards"),
    ("settle_depth_m", pa.float64(), "final truth position's depth inside the target box, m"),
    ("max_tracking_error_m", pa.float64(), "executive's largest path error, m"),
    ("tracking_rms_m", pa.float64(), "analysis: horizontal RMS flown - planned, m"),
    ("analysis_ok", pa.bool_(), "analysis of the log: flown spec holds"),
    ("stream_rate_hz", pa.float64(), "analysis: achieved setpoint rate"),
    ("stream_gaps", pa.int64(), "analysis: setpoint gaps over 2 periods"),
    ("link_lost", pa.int64(), "analysis: frames lost by sequence gaps"),
    ("flight_time_s", pa.float64(), "vehicle time from stream start to end of stay"),
    ("log_path", pa.string(), "flight log, relative to DIR (null when not kept)"),
    ("attempts", pa.int64(), "worker processes the case needed (2 = one died)"),
    ("wall_s", pa.float64(), "wall time of the case in its worker"),
)
SCHEMA = pa.schema([(name, kind) for name, kind, _ in COLUMNS])
NAMES = tuple(SCHEMA.names)


def empty_row() -> dict[str, Any]:
    return dict.fromkeys(NAMES)


def read_results(out_dir: str | Path) -> pa.Table:
    """Every row in DIR (an empty table with the schema when there are none)."""
    path = Path(out_dir) / RESULTS
    if not path.is_dir() or not any(path.glob("part-*.parquet")):
        return SCHEMA.empty_table()
    return pq.read_table(path, schema=SCHEMA)


def done_ids(out_dir: str | Path) -> set[str]:
    table = read_results(out_dir)
    return set(table.column("case_id").to_pylist())


class ResultStore:
    """Buffers rows and writes them as whole part files, every `batch_rows` rows or
    `batch_s` seconds, whichever comes first, and on close."""

    def __init__(self, out_dir: str | Path, batch_rows: int = 500, batch_s: float = 2.0) -> None:
        self.dir = Path(out_dir) / RESULTS
        self.dir.mkdir(parents=True, exist_ok=True)
        self.batch_rows, self.batch_s = batch_rows, batch_s
        self.rows: list[dict[str, Any]] = []
        self.written = 0
        self._last = time.monotonic()

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if len(self.rows) >= self.batch_rows or time.monotonic() - self._last >= self.batch_s:
            self.flush()

    def flush(self) -> None:
        self._last = time.monotonic()
        if not self.rows:
            return
        table = pa.Table.from_pylist([{k: r.get(k) for k in NAMES} for r in self.rows],
                                     schema=SCHEMA)
        name = f"part-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.dir / f".{name}.tmp"
        pq.write_table(table, tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, self.dir / name)
        self.written += len(self.rows)
        self.rows = []

    def close(self) -> None:
        self.flush()


def check_out_dir(out_dir: Path, manifest: dict[str, Any], resume: bool) -> None:
    """A fresh DIR gets the manifest; a used one only with --resume and the same spec."""
    path = out_dir / MANIFEST
    has_rows = (out_dir / RESULTS).is_dir() and any((out_dir / RESULTS).glob("part-*.parquet"))
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError("--out", f"a campaign folder with a readable {MANIFEST}",
                             f"{path}: {exc}") from None
        if resume and old.get("cases_sha") != manifest["cases_sha"]:
            raise UsageError("--resume", f"the spec that made {out_dir} "
                             f"({old.get('name')!r}, {old.get('cases')} cases)",
                             f"{manifest['name']!r} with other cases")
    if has_rows and not resume:
        raise UsageError("--out", "a folder without campaign results (or --resume)",
                         f"{out_dir} holds results")
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{MANIFEST}.tmp")
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, path)
