"""tools/bench_scale.py on a tiny map: its subprocess worker measures a real run (verified,
time, memory, ratio to the lower bound, PRM's build and query times) and the table shows it.
The benchmark itself (minutes) is never run by the suite."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _bench():
    spec = importlib.util.spec_from_file_location("bench_scale", ROOT / "tools" / "bench_scale.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_worker_row_and_table():
    bench = _bench()
    rows = []
    for planner in ("prm", "apf"):
        r = bench.run_one("random-boxes", 8.0, 6, 1, planner, 20.0)
        assert r["verified"], r
        assert r["time_s"] > 0 and r["mem_mb"] >= 0 and r["ratio"] >= 1.0
        r.update(family="random-boxes", size=8.0, boxes=6, seed=1, planner=planner)
        rows.append(r)
    assert rows[0]["build_s"] > 0 and rows[0]["query_s"] > 0
    md = bench.table(rows)
    assert "| random-boxes | 8×8 | 6 | prm | 1 | 1 | 1 |" in md
    assert "| random-boxes | 8×8 | 6 |" in bench.prm_table(rows)


def test_killed_run_is_counted_as_such():
    bench = _bench()
    bench.GRACE_S = 0.0  # the worker's imports alone outlast a zero limit
    r = bench.run_one("random-boxes", 8.0, 6, 1, "prm", 0.0)
    assert r["status"] == "killed" and not r["verified"]
