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

import pyarrow as pa
import pyarrow.parquet as pq

from ras_mav.campaign.columns import COLUMNS, NAMES, empty_row
from ras_mav.errors import UsageError

__all__ = ["NAMES", "SCHEMA", "ResultStore", "check_out_dir", "done_ids", "empty_row",
           "read_results"]

RESULTS = "results.parquet"
MANIFEST = "campaign.json"
FORMAT_TAG = "ras-mav.campaign/1"

_ARROW = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(),
          "bool": pa.bool_()}
SCHEMA = pa.schema([(name, _ARROW[kind]) for name, kind, _ in COLUMNS])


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
