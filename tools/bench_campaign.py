"""Campaign throughput: plan cases/s on the pool (1, 2 workers) and on a local Dask cluster
of 2 workers, fly flights/min (1, 2 workers; lockstep and wall clock x10), CPU seconds per
flight, peak memory per worker, and how the cost grows with the number of cases. Lockstep
flights are also run with --no-pin: the pool pins each lockstep worker to a core of its own.

    python tools/bench_campaign.py                 # Markdown table
    python tools/bench_campaign.py --quick --json  # fewer cases
    python tools/bench_campaign.py --fly-only      # the fly rows only
    python tools/bench_campaign.py --plan-only --grid 50 --repeat 3   # plan rows, 2,500 cases
    python tools/bench_campaign.py --fly-only --flights 16 --repeat 3

Each run is `ras-mav campaign` as a user runs it (a subprocess); its own summary gives the
campaign's wall time (from the spec's expansion to the last row, workers' start included).
`first row` is the time to the first row (the workers' start-up and one case); `steady` is
the rate after it (rows 2..n over the rest of the wall time), which is what a long campaign
runs at. `busy` is the share of the workers' wall time spent inside cases (the rows' own
wall_s over workers x campaign wall): the rest is the pool's start-up and IPC, its own
overhead. A case's wall time against its CPU time (`case wall ms` and `CPU ms` per case) is
the machine's sharing: on a machine shared with others a case waits for a core. The load
average (1 min) is taken before and after each run. Peak memory is the largest VmHWM of the
pool's worker processes (children of its forkserver), sampled every 0.2 s; a worker's CPU
counts its own and that of the SITL processes it has reaped (/proc stat utime + stime +
cutime + cstime), so in fly mode it is what a flight costs, planning, SITL and analysis
included. Ratios are against the 1-worker pool of the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAPER = (ROOT / "missions" / "paper.toml").as_posix()


def _spec(tmp: Path, name: str, body: str) -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(f'[campaign]\nname = "{name}"\nmissions = ["{PAPER}"]\n'
                    f'planners = ["route-lp"]\n{body}')
    return path


def _tree() -> dict[int, int]:
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    return parent


def _workers(pid: int) -> list[int]:
    parent = _tree()
    kids = [p for p, q in parent.items() if q == pid]
    return [p for p, q in parent.items() if q in kids]


def _hwm_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def _cpu_s(pid: int) -> float:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return sum(int(x) for x in f[11:15]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def run(spec: Path, out: Path, *args: str) -> dict:
    """One campaign; its summary plus the peak worker memory (MB) and the workers' CPU
    seconds (user + system, last sample before each worker ended)."""
    load0 = os.getloadavg()[0]
    proc = subprocess.Popen([sys.executable, "-m", "ras_mav", "campaign", str(spec), "--out",
                             str(out), "--json", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    peak: dict[int, float] = {}
    cpu: dict[int, float] = {}
    while proc.poll() is None:
        for w in _workers(proc.pid):
            peak[w] = max(peak.get(w, 0.0), _hwm_mb(w))
            cpu[w] = max(cpu.get(w, 0.0), _cpu_s(w))
        time.sleep(0.2)
    out_text = proc.stdout.read() if proc.stdout else ""
    summary = json.loads(out_text[out_text.index("{"):])
    summary["load"] = (load0, os.getloadavg()[0])
    import pyarrow.parquet as pq  # the rows' own wall times: how busy the workers were

    summary["case_wall_s"] = float(sum(pq.read_table(out / "results.parquet",
                                                     columns=["wall_s"])["wall_s"].to_pylist()))
    summary["peak_worker_mb"] = max(peak.values(), default=float("nan"))
    summary["worker_cpu_s"] = sum(cpu.values()) if cpu else float("nan")
    return summary


class Cluster:
    """`dask scheduler` + 2 `dask worker` (1 thread each) on 127.0.0.1, free port."""

    def __init__(self) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.address = f"tcp://127.0.0.1:{self.port}"
        dask = [sys.executable, "-m", "dask"]
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL,
                 "start_new_session": True}
        self.procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port",
                                        str(self.port), "--no-dashboard"], **quiet)]
        time.sleep(3)
        self.procs += [subprocess.Popen([*dask, "worker", self.address, "--nthreads", "1",
                                         "--no-nanny", "--no-dashboard", "--host",
                                         "127.0.0.1"], **quiet) for _ in range(2)]
        from distributed import Client

        with Client(self.address, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)


_CEILING = """
import json, multiprocessing as mp, sys, time
from ras_mav.campaign import expand, load_spec
from ras_mav.campaign.execute import run_case

def part(cases, q):
    t0, c0 = time.perf_counter(), time.process_time()
    for c in cases:
        run_case(c)
    q.put((time.perf_counter() - t0, time.process_time() - c0))

cases, n = expand(load_spec(sys.argv[1])), int(sys.argv[2])
for c in cases[:20]:  # imports and first-case costs, as a pool worker's first rows pay them
    run_case(c)
ctx, t0 = mp.get_context("fork"), time.perf_counter()
q = ctx.Queue()
procs = [ctx.Process(target=part, args=(cases[i::n], q)) for i in range(n)]
for p in procs:
    p.start()
out = [q.get() for _ in procs]
for p in procs:
    p.join()
print(json.dumps({"cases": len(cases), "wall_s": time.perf_counter() - t0,
                  "cpu_s": sum(c for _, c in out)}))
"""


def ceiling(spec: Path, n: int) -> dict:
    """The machine's own rate on these cases: n processes forked after a warm-up, each
    running its share of the cases with no pool, no IPC and no results (what a pool of n
    could reach at best on this machine, now)."""
    load0 = os.getloadavg()[0]
    out = subprocess.run([sys.executable, "-c", _CEILING, str(spec), str(n)], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    r = json.loads(out)
    r["load"] = (load0, os.getloadavg()[0])
    return r


def median_of(n: int, fn) -> dict:
    runs = [fn(i) for i in range(n)]
    runs.sort(key=lambda r: r["wall_s"])
    return runs[len(runs) // 2]


def _fly_rows(tmp: Path, flights: int, measure) -> dict[str, float]:
    """Fly flights/min, wall clock x10 and lockstep, 1 and 2 workers; their ratios."""
    # rows of 4 free starts at y = 0.5, 2.5: x = 0.5-2.0 (the first 8), then 0.25-1.75
    starts = ", ".join(f"[{0.5 - (i // 8 % 2) * 0.25 + (i % 4) * 0.5}, 0.0, "
                       f"{0.5 + (i // 4 % 2) * 2.0}, 0.0]" for i in range(flights))
    body = f'mode = "fly"\n{{}}\n[campaign.starts]\nlist = [{starts}]\n'
    wall = _spec(tmp, "fly-wall", body.format("lockstep = false\nspeed = 10.0"))
    lock = _spec(tmp, "fly-lockstep", body.format("lockstep = true"))
    rate = {}
    for n in (1, 2):  # the pair to compare side by side (the load changes)
        for name, spec in (("x10", wall), ("lockstep", lock)):
            label = f"fly {name}, pool {n} worker{'s' if n > 1 else ''}"
            rate[name, n] = measure(label, spec, "flights/min", "--workers", str(n),
                                    "--keep-logs", "none")["rate"]
        if n == 1:  # what pinning the worker to a core gives (the pool's default)
            rate["unpinned", 1] = measure("fly lockstep, pool 1 worker, --no-pin", lock,
                                          "flights/min", "--workers", "1", "--keep-logs",
                                          "none", "--no-pin")["rate"]
    return {"lockstep pinned / unpinned (fly, 1 worker)":
            rate["lockstep", 1] / rate["unpinned", 1],
            "lockstep / x10 (fly, 1 worker)": rate["lockstep", 1] / rate["x10", 1],
            "lockstep / x10 (fly, 2 workers)": rate["lockstep", 2] / rate["x10", 2],
            "pool 2 / 1 (fly x10)": rate["x10", 2] / rate["x10", 1],
            "pool 2 / 1 (fly lockstep)": rate["lockstep", 2] / rate["lockstep", 1]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer cases and flights")
    ap.add_argument("--repeat", type=int, default=1, help="runs per measurement (median)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fly-only", action="store_true", help="only the fly rows")
    ap.add_argument("--plan-only", action="store_true", help="only the plan rows")
    ap.add_argument("--grid", type=int, default=None,
                    help="plan grid side (default 20, 12 with --quick): the 1- and 2-worker "
                    "rows plan grid x grid starts, so a larger grid weighs start-up less")
    ap.add_argument("--flights", type=int, default=None,
                    help="fly cases per run (default 8, 4 with --quick)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="ras-mav-bench-campaign-"))
    n_grid = args.grid or (12 if args.quick else 20)
    flights = args.flights or (4 if args.quick else 8)
    grid = _spec(tmp, "grid", f"[campaign.starts]\ngrid = [{n_grid}, {n_grid}]\n")
    rows: list[dict] = []

    def measure(label: str, spec: Path, unit: str, *extra: str) -> dict:
        def once(i: int) -> dict:
            return run(spec, tmp / f"{label}-{i}".replace(" ", "_"), *extra)

        s = median_of(args.repeat, once)
        scale = 60.0 if unit == "flights/min" else 1.0
        rate = s["ran"] / s["wall_s"] * scale
        first = s.get("first_row_s") or 0.0
        steady = (s["ran"] - 1) / max(1e-9, s["wall_s"] - first) * scale
        workers = int(extra[extra.index("--workers") + 1]) if "--workers" in extra else 2
        busy = s["case_wall_s"] / (workers * max(1e-9, s["wall_s"]))
        row = {"run": label, "cases": s["ran"], "wall_s": s["wall_s"], unit: rate,
               "rate": rate, "steady": steady, "first_row_s": first, "unit": unit,
               "peak_worker_mb": s["peak_worker_mb"],
               "cpu_ms_per_case": 1e3 * s["worker_cpu_s"] / max(1, s["ran"]),
               "passed": s["passed"], "statuses": s["statuses"], "load": s["load"],
               "busy": busy, "case_wall_ms": 1e3 * s["case_wall_s"] / max(1, s["ran"])}
        rows.append(row)
        print(f"{label}: {s['ran']} in {s['wall_s']:.1f} s = {rate:.1f} {unit} (steady "
              f"{steady:.1f}, first row {first:.2f} s, load {s['load'][0]:.1f}-"
              f"{s['load'][1]:.1f})", file=sys.stderr)
        return row

    def ceiling_row(label: str, spec: Path, n: int) -> dict:
        runs = sorted((ceiling(spec, n) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
        r = runs[len(runs) // 2]
        rate = r["cases"] / r["wall_s"]
        row = {"run": label, "cases": r["cases"], "wall_s": r["wall_s"], "rate": rate,
               "steady": rate, "first_row_s": float("nan"), "unit": "cases/s",
               "peak_worker_mb": float("nan"), "cpu_ms_per_case": 1e3 * r["cpu_s"] / r["cases"],
               "passed": "-", "statuses": {}, "load": r["load"], "busy": 1.0,
               "case_wall_ms": 1e3 * r["wall_s"] * n / r["cases"]}
        rows.append(row)
        print(f"{label}: {r['cases']} in {r['wall_s']:.1f} s = {rate:.1f} cases/s", file=sys.stderr)
        return row

    ratios: dict[str, float] = {}
    per_case: list[float] = []
    if not args.fly_only:
        c1 = ceiling_row("plan, 1 process, no pool (machine)", grid, 1)
        p1 = measure("plan, pool 1 worker", grid, "cases/s", "--workers", "1")
        c2 = ceiling_row("plan, 2 processes, no pool (machine)", grid, 2)
        p2 = measure("plan, pool 2 workers", grid, "cases/s", "--workers", "2")
        cluster = Cluster()
        try:
            d2 = measure("plan, Dask 2 workers", grid, "cases/s", "--scheduler",
                         cluster.address)
        finally:
            cluster.close()
        growth = []
        for n in ((100, 400) if args.quick else (100, 400, 1600)):
            spec = _spec(tmp, f"random{n}", f"[campaign.starts]\nrandom = {n}\nseed = 1\n")
            growth.append(measure(f"plan, pool 2 workers, {n} random starts", spec,
                                  "cases/s", "--workers", "2"))
        ratios.update({"machine 2 / 1 (plan cases, no pool)": c2["rate"] / c1["rate"],
                       "pool 2 / 1 (plan)": p2["rate"] / p1["rate"],
                       "pool 2 / 1 (plan, steady)": p2["steady"] / p1["steady"],
                       "Dask 2 / pool 2 (plan)": d2["rate"] / p2["rate"],
                       "Dask 2 / pool 2 (plan, steady)": d2["steady"] / p2["steady"]})
        per_case = [g["wall_s"] / g["cases"] for g in growth]
        ratios.update({f"time per case, {g['cases']} vs {growth[0]['cases']} cases":
                       t / per_case[0] for g, t in zip(growth, per_case, strict=True)})
    if not args.plan_only:
        ratios.update(_fly_rows(tmp, flights, measure))
    if args.json:
        print(json.dumps({"rows": rows, "ratios": ratios}, indent=1))
        return 0
    print(f"load average at the end: {os.getloadavg()[0]:.1f} (2 cores)\n")
    print("| run | cases | wall s | rate | steady rate | first row s | busy | case wall ms | "
          "worker CPU ms per case (with its SITLs) | peak worker MB | passed | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['run']} | {r['cases']} | {r['wall_s']:.1f} | {r['rate']:.1f} {r['unit']} "
              f"| {r['steady']:.1f} | {r['first_row_s']:.2f} | {r['busy']:.0%} "
              f"| {r['case_wall_ms']:.0f} | {r['cpu_ms_per_case']:.0f} "
              f"| {r['peak_worker_mb']:.0f} | {r['passed']} "
              f"| {r['load'][0]:.1f}-{r['load'][1]:.1f} |")
    print()
    for k, v in ratios.items():
        print(f"- {k}: {v:.2f}")
    if per_case:
        print(f"- median wall s per plan case over the growth runs: "
              f"{statistics.median(per_case) * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
