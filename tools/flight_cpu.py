"""Where a lockstep fly case's CPU goes: per ground thread, the SITL, and the wall time.

Runs campaign fly cases in this process, one after another, as a pool worker runs them
(`ras_mav.campaign.execute.run_case`, the SITL forked from this one-threaded process), and
prints per case the CPU of each ground thread (its `thread_time` when it ends), of the main
thread (planning, the executive, the analysis), of the SITL (getrusage of the reaped
children) and the voluntary context switches of each thread (`/proc/self/task/<tid>`); then
the medians over the cases after the first (which pays the imports and first-call costs).

    python tools/flight_cpu.py [SPEC.toml] [--cases N] [--cpu K]

SPEC defaults to missions/campaigns/paper-fly.toml (two starts, calm and moderate air).
`--cpu K` pins this process (and so its SITL) to core K first, as the campaign pool does
for lockstep flights (ras_mav/campaign/pool.py): the numbers with and without it show what
the pinning saves. The cases are the spec's first N (repeated if it has fewer).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

_lock = threading.Lock()
_threads: Counter[str] = Counter()  # "cpu <name>" s, "cs <name>" switches, this case
_bootstrap = threading.Thread._bootstrap_inner  # type: ignore[attr-defined]


def _switches() -> int:
    try:
        status = Path(f"/proc/self/task/{threading.get_native_id()}/status").read_text()
        return int(status.split("voluntary_ctxt_switches:")[1].split()[0])
    except (OSError, IndexError, ValueError):
        return 0


def _measured(self: threading.Thread) -> None:
    try:
        _bootstrap(self)
    finally:
        name = self.name.removeprefix("ras-mav-").split(" ")[0]
        with _lock:
            _threads[f"cpu {name}"] += time.thread_time()
            _threads[f"cs {name}"] += _switches()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec", nargs="?", default=str(ROOT / "missions/campaigns/paper-fly.toml"))
    ap.add_argument("--cases", type=int, default=5)
    ap.add_argument("--cpu", type=int, default=None, help="pin to this core first")
    args = ap.parse_args(argv)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    threading.Thread._bootstrap_inner = _measured  # type: ignore[attr-defined]
    from ras_mav.campaign.cases import expand
    from ras_mav.campaign.execute import run_case
    from ras_mav.campaign.spec import load_spec

    cases = expand(load_spec(args.spec))
    out = Path(tempfile.mkdtemp(prefix="ras-mav-flight-cpu-"))
    rows: list[dict[str, float]] = []
    for i in range(args.cases):
        case = cases[i % len(cases)]
        _threads.clear()
        main_cpu0, sw0 = time.thread_time(), _switches()
        kids0, wall0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        row = run_case(case, str(out / str(i)))
        wall = time.perf_counter() - wall0
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        time.sleep(0.05)  # the flight's threads have ended and been counted
        r = {"wall": wall, "cpu main": time.thread_time() - main_cpu0,
             "cs main": _switches() - sw0,
             "cpu sitl": kids.ru_utime - kids0.ru_utime + kids.ru_stime - kids0.ru_stime,
             **_threads}
        r["cpu total"] = sum(v for k, v in r.items() if k.startswith("cpu "))
        rows.append(r)
        print(f"case {i} {row['status']} passed={row['passed']} " +
              " ".join(f"{k} {v:.3f}" if k.startswith(("cpu", "wall")) else f"{k} {v:.0f}"
                       for k, v in sorted(r.items())), flush=True)
    later = rows[1:] or rows
    keys = sorted({k for r in later for k in r})
    print("median (cases 2..n): " + " ".join(
        f"{k} {statistics.median(r.get(k, 0.0) for r in later):.3f}" for k in keys))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
