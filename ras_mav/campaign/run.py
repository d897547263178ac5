"""run_campaign: expand the spec, skip what DIR holds (--resume), run the rest on a backend,
store rows by batch, keep or drop flight logs, and say how it went.

A backend is anything with `run(cases, on_row, tick)`: the local pool (default) or a Dask
cluster. Ctrl-C stops the backend cleanly; every row received by then is saved.
"""

from __future__ import annotations

import hashlib
import shutil
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from ras_mav.campaign.cases import Case, expand
from ras_mav.campaign.progress import Progress, is_failure
from ras_mav.campaign.results import FORMAT_TAG, ResultStore, check_out_dir, done_ids
from ras_mav.campaign.spec import CampaignSpec

KEEP_LOGS = ("all", "failed", "none")


class Backend(Protocol):
    def run(self, cases: list[Case], on_row: Callable[[dict[str, Any]], None],
            tick: Callable[[], None] = ...) -> None: ...


@dataclass
class Summary:
    name: str
    mode: str
    out_dir: str
    cases: int  # in the spec
    ran: int  # in this run
    skipped: int  # already in DIR (--resume)
    wall_s: float
    first_row_s: float | None = None  # until the first row: worker start-up and one case
    statuses: dict[str, int] = field(default_factory=dict)  # this run's rows
    passed: int = 0
    failures: int = 0
    interrupted: bool = False
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def manifest(spec: CampaignSpec, cases: list[Case]) -> dict[str, Any]:
    ids = "\n".join(sorted(c.case_id for c in cases))
    geometry = {m.name: {"field": list(m.problem.field.bounds),
                         "unsafe": [list(b.bounds) for b in m.problem.unsafe],
                         "target": list(m.problem.target.box.bounds)} for _, m in spec.missions}
    return {"format": FORMAT_TAG, "name": spec.name, "mode": spec.mode, "spec": str(spec.path),
            "cases": len(cases), "cases_sha": hashlib.sha256(ids.encode()).hexdigest(),
            "missions": geometry}


def run_campaign(spec: CampaignSpec, out_dir: Path, backend: Backend, resume: bool = False,
                 keep_logs: str = "failed", progress: Progress | None = None) -> Summary:
    cases = expand(spec)
    check_out_dir(out_dir, manifest(spec, cases), resume)
    have = done_ids(out_dir) if resume else set()
    todo = [c for c in cases if c.case_id not in have]
    summary = Summary(spec.name, spec.mode, str(out_dir), len(cases), 0,
                      len(cases) - len(todo), 0.0, notes=list(spec.notes))
    prog = progress or Progress(len(cases), already=len(cases) - len(todo))
    store = ResultStore(out_dir)
    statuses: Counter[str] = Counter()
    t0 = time.monotonic()

    def on_row(row: dict[str, Any]) -> None:
        if summary.first_row_s is None:
            summary.first_row_s = time.monotonic() - t0
        _keep_or_drop_log(out_dir, row, keep_logs)
        store.add(row)
        statuses[row["status"]] += 1
        summary.ran += 1
        summary.passed += bool(row.get("passed"))
        summary.failures += is_failure(row)
        prog.row(row)

    try:
        if todo:
            backend.run(todo, on_row, prog.tick)
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        store.close()
        prog.finish()
        summary.wall_s = time.monotonic() - t0
        summary.statuses = dict(sorted(statuses.items()))
    return summary


def _keep_or_drop_log(out_dir: Path, row: dict[str, Any], keep: str) -> None:
    """Fly mode: DIR/logs/<case_id>/ stays for every case (all), failed ones (failed) or none."""
    if row.get("mode") != "fly":
        return  # plan rows have no logs (and a stat per row is the parent's time)
    case_dir = out_dir / "logs" / str(row["case_id"])
    if not case_dir.exists():
        return
    if keep == "all" or (keep == "failed" and not row.get("passed")):
        (case_dir / "pids").unlink(missing_ok=True)
        return
    shutil.rmtree(case_dir, ignore_errors=True)
    row["log_path"] = None
