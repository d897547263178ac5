"""Cost growth of every planner on the seeded map families (issue 14, item 6), in one run.

    python tools/bench_scale.py [--quick] [--seeds N] [--time-limit S] [--planners a,b]
                                [--out docs/bench_scale.md] [--figure docs/scaling.png]
    python tools/bench_scale.py --from-json a.json b.json   # table and figure from rows

Planners: the default (route-lp), rrt-paper, astar, prm, apf, and OMPL's control RRT when
`ompl` imports (tools/bench_ompl.py; judged by our verifier, like every other). Each run is
one subprocess (this file with --worker), so a planner that ignores its time limit is killed
at the limit plus a grace and counted as a time-out, and its peak memory is its own: the
growth of the process's peak RSS during planning (VmHWM after minus before the call).
Columns: runs, solved (the planner's status), verified (ras_mav.verify, continuous avoid),
median and p90 planning time over all runs (a failed run counts with the time it took),
peak memory (median MB), and the flight time of verified plans over the obstacle-free
per-axis lower bound (`maps.lower_bound_s`). PRM builds its roadmap once per map: its time
is build + first query; the build and the median of 5 further queries (seeded free starts
at rest on the same roadmap) are reported separately. Markdown on stdout and --out; a
log-log figure of planning time against box count and against field size per planner.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ras_mav.model import Problem
    from ras_mav.planning.registry import PlannerSpec

ROOT = Path(__file__).resolve().parent.parent
PLANNERS = ("route-lp", "rrt-paper", "astar", "prm", "apf", "ompl-RRT")
QUICK = [("random-boxes", 10, 15), ("random-boxes", 20, 100), ("random-boxes", 50, 300),
         ("forest", 20, 200), ("corridors", 10, -1), ("maze", 9, -1)]
FULL = [("random-boxes", 10, 15), ("random-boxes", 20, 40), ("random-boxes", 20, 100),
        ("random-boxes", 50, 150), ("random-boxes", 50, 300), ("large", 100, 1000),
        ("forest", 10, 50), ("forest", 20, 200), ("corridors", 10, -1),
        ("corridors", 20, -1), ("maze", 9, -1), ("maze", 15, -1)]
GRACE_S = 20.0


def _peak_mb() -> float:
    """This process's peak RSS (VmHWM: ru_maxrss would carry the parent's peak over exec)."""
    with open("/proc/self/status") as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM")) / 1024.0


def worker(family: str, size: float, count: int, seed: int, planner: str,
           limit_s: float) -> dict:
    """One planning run, in this process; a JSON-able row."""
    from ras_mav import maps
    from ras_mav.planning import registry
    from ras_mav.planning.base import StopCondition
    from ras_mav.verify import verify

    problem = maps.make_map(family, seed, size, count)
    lower = maps.lower_bound_s(problem)
    extra: dict = {}
    if planner == "ompl-RRT":
        sys.path.insert(0, str(ROOT / "tools"))
        from bench_ompl import plan_ompl  # type: ignore[import-not-found]

        before, t0 = _peak_mb(), time.perf_counter()
        plan, _, exact = plan_ompl(problem, "RRT", seed, limit_s)
        dt = time.perf_counter() - t0
        status, message = ("exact_solution" if exact else "timeout"), ""
    else:
        spec = registry.get(planner)  # imports every planner, outside the timing
        params = spec.make_params({})
        before, t0 = _peak_mb(), time.perf_counter()
        result = spec.solve(problem, params, np.random.default_rng(seed),
                            StopCondition(time_limit_s=limit_s))
        dt = time.perf_counter() - t0
        plan, status, message = result.plan, result.status.value, result.message
    mem = max(_peak_mb() - before, 0.0)
    if planner == "prm":
        extra = {"build_s": result.stats.get("build_time_s"),
                 "query_s": _prm_queries(problem, spec, seed)}
    row = {"status": status, "solved": status == "exact_solution", "verified": False,
           "time_s": dt, "mem_mb": mem, "ratio": None, "message": message[:120], **extra}
    if plan is not None:  # first the planner's row, in case verifying outlasts the limit
        print(json.dumps({**row, "message": "not verified within the limit"}), flush=True)
        t1 = time.perf_counter()
        ok = bool(verify(problem, plan).ok)
        row.update(verified=ok, verify_s=time.perf_counter() - t1,
                   ratio=plan.duration_s / lower if ok and lower > 0 else None)
    return row


def _prm_queries(problem: Problem, spec: PlannerSpec, seed: int) -> float | None:
    """Median time of 5 more queries on the cached roadmap, from seeded free rest starts."""
    from ras_mav.planning.base import StopCondition

    rng = np.random.default_rng(seed + 1000)
    f, times = problem.field, list[float]()
    while len(times) < 5:
        x0 = np.array([rng.uniform(f.x_lo, f.x_hi), 0.0, rng.uniform(f.y_lo, f.y_hi), 0.0])
        if not problem.state_valid(x0):
            continue
        r = spec.solve(problem.with_start(x0), spec.make_params({}), rng, StopCondition())
        times.append(r.stats.get("query_time_s", float("nan")))
    return statistics.median(times)


def run_one(family: str, size: float, count: int, seed: int, planner: str,
            limit_s: float, verify_s: float = 0.0) -> dict:
    """The worker in a subprocess, killed at the limit plus a grace plus `verify_s` (time
    for the verifier); a plan found in time but not verified by then counts unverified."""
    cmd = [sys.executable, __file__, "--worker", family, str(size), str(count), str(seed),
           planner, str(limit_s)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")])}
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, env=env,
                             timeout=limit_s + GRACE_S + verify_s)
    except subprocess.TimeoutExpired as exc:
        partial = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
        if partial.strip():  # planned in time; the verifier did not finish
            return dict(json.loads(partial.strip().splitlines()[-1]))
        return {"status": "killed", "solved": False, "verified": False,
                "time_s": time.perf_counter() - t0, "mem_mb": None, "ratio": None,
                "message": f"killed after {limit_s + GRACE_S:g} s"}
    if out.returncode != 0 or not out.stdout.strip():
        tail = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return {"status": "error", "solved": False, "verified": False,
                "time_s": time.perf_counter() - t0, "mem_mb": None, "ratio": None,
                "message": tail[:120]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _fmt(v: float | None, spec: str = ".2f") -> str:
    return "–" if v is None or v != v else format(v, spec)


_FIXED_COUNT = ("random-boxes", "large", "forest")  # families whose box count is the argument


def _group(r: dict) -> tuple[str, float, int]:
    """A map configuration: family, size and (where it is an argument) the box count."""
    return (r["family"], r["size"], r["boxes"] if r["family"] in _FIXED_COUNT else -1)


def _boxes(rs: list[dict]) -> str:
    lo, hi = min(r["boxes"] for r in rs), max(r["boxes"] for r in rs)
    return str(lo) if lo == hi else f"{lo}-{hi}"


def table(rows: list[dict]) -> str:
    """Markdown: one line per (family, field size, planner), over the seeds."""
    head = ("| map | field | boxes | planner | runs | solved | verified | median s | p90 s "
            "| peak MB | T / T_lb |\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    keys = sorted({(*_group(r), r["planner"]) for r in rows},
                  key=lambda k: (k[0], k[1], k[2], PLANNERS.index(k[3])))
    for fam, size, count, planner in keys:
        rs = [r for r in rows if (*_group(r), r["planner"]) == (fam, size, count, planner)]
        t = [r["time_s"] for r in rs]
        mem = [r["mem_mb"] for r in rs if r["mem_mb"] is not None]
        ratio = [r["ratio"] for r in rs if r["ratio"] is not None]
        lines.append(
            f"| {fam} | {size:g}×{size:g} | {_boxes(rs)} | {planner} | {len(rs)} "
            f"| {sum(r['solved'] for r in rs)} | {sum(r['verified'] for r in rs)} "
            f"| {_fmt(statistics.median(t))} | {_fmt(_pct(t, 90))} "
            f"| {_fmt(statistics.median(mem) if mem else None, '.1f')} "
            f"| {_fmt(statistics.median(ratio) if ratio else None)} |")
    return head + "\n".join(lines) + "\n"


def prm_table(rows: list[dict]) -> str:
    rs = [r for r in rows if r["planner"] == "prm" and r.get("build_s") is not None]
    out = ("| map | field | boxes | roadmap build s (median) | query ms (median) |\n"
           "|---|---|---|---|---|\n")
    for key in sorted({_group(r) for r in rs}):
        sel = [r for r in rs if _group(r) == key]
        q = [r["query_s"] for r in sel if r.get("query_s") is not None]
        out += (f"| {key[0]} | {key[1]:g}×{key[1]:g} | {_boxes(sel)} "
                f"| {_fmt(statistics.median(r['build_s'] for r in sel))} "
                f"| {_fmt(1e3 * statistics.median(q) if q else None, '.1f')} |\n")
    return out


def figure(rows: list[dict], path: Path) -> None:
    """Log-log: median planning time against box count and against field size (the
    random-box families), one line per planner; hollow markers: under half verified."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    groups = (("random-boxes", "large"), ("forest",))
    for planner in PLANNERS:
        color = None
        for fams, style in zip(groups, ("-o", "--s")):
            pts = _medians(rows, planner, fams)
            for ax, xi in ((axes[0], 0), (axes[1], 1)):
                if not pts or (xi == 1 and fams == ("forest",)):
                    continue
                series = sorted(pts, key=lambda p: (p[xi], p[2]))
                if xi == 1:  # per field size, the densest map (10/15, 20/100, 50/300, ...)
                    series = [max((q for q in pts if q[1] == p[1]), key=lambda q: q[0])
                              for p in series]
                    series = sorted(set(series), key=lambda p: p[1])
                (line,) = ax.plot([p[xi] for p in series], [p[2] for p in series], style,
                                  color=color, alpha=0.85, mfc="white",
                                  label=planner if fams == groups[0] else None)
                color = line.get_color()
                ok = [p for p in series if p[3]]
                ax.plot([p[xi] for p in ok], [p[2] for p in ok], style[-1], color=color)
    for ax, label in ((axes[0], "boxes (random-boxes, large; dashed squares: forest)"),
                      (axes[1], "field side (units = m), the densest map of each size")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("planning time (s), median over seeds")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle("Planning time growth per planner (hollow: fewer than half the runs "
                 "verified; a failed run counts with the time it took)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _medians(rows: list[dict], planner: str,
             families: tuple[str, ...]) -> list[tuple[int, float, float, bool]]:
    """(boxes, field side, median time, at least half verified) per map of these families."""
    out = []
    for key in sorted({_group(r) for r in rows
                       if r["planner"] == planner and r["family"] in families}):
        sel = [r for r in rows if r["planner"] == planner and _group(r) == key]
        size = key[1]
        out.append((int(statistics.median(r["boxes"] for r in sel)), size,
                    statistics.median(r["time_s"] for r in sel),
                    sum(r["verified"] for r in sel) * 2 >= len(sel)))
    return out


def _ompl_ok() -> str:
    probe = subprocess.run([sys.executable, "-c", "import ompl"], capture_output=True,
                           text=True, timeout=60)
    return "" if probe.returncode == 0 else (probe.stderr.strip().splitlines() or ["?"])[-1]


def _load_rows(paths: list[str]) -> list[dict]:
    """Rows of earlier runs; a later file's row replaces an earlier one for the same run."""
    keyed: dict[tuple, dict] = {}
    for path in paths:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        for r in data["rows"] if isinstance(data, dict) else data:
            keyed[(*_group(r), r["seed"], r["planner"])] = r
    return list(keyed.values())


def report(rows: list[dict], header: str) -> str:
    return (header + "\n\n" + table(rows) + "\nPRM, roadmap built once per map:\n\n"
            + prm_table(rows))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 maps, 1 seed, 10 s limit")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--time-limit", type=float, default=None, help="per run (s)")
    ap.add_argument("--verify-time", type=float, default=60.0,
                    help="extra seconds a run may take to verify its plan")
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--families", default="", help="only these families (comma-separated)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "bench_scale.md"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "scaling.png"))
    ap.add_argument("--from-json", nargs="+", help="table and figure from earlier runs' rows")
    ap.add_argument("--worker", nargs=6, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        fam, size, count, seed, planner, limit = a.worker
        print(json.dumps(worker(fam, float(size), int(count), int(seed), planner,
                                float(limit))))
        return 0
    if a.from_json:
        rows = _load_rows(a.from_json)
        _write(report(rows, "# Planning cost growth (`tools/bench_scale.py`), merged from "
                      + ", ".join(Path(p).name for p in a.from_json)), rows, a)
        return 0
    maps_ = [m for m in (QUICK if a.quick else FULL)
             if not a.families or m[0] in a.families.split(",")]
    seeds = a.seeds or (1 if a.quick else 3)
    limit = a.time_limit or (10.0 if a.quick else 30.0)
    planners = [p for p in a.planners.split(",") if p]
    bad = [p for p in planners if p not in PLANNERS]
    if bad:
        print(f"bench_scale: --planners: unknown {bad}; expected some of {list(PLANNERS)}",
              file=sys.stderr)
        return 2
    note = ""
    why = _ompl_ok() if "ompl-RRT" in planners else ""
    if why:
        planners.remove("ompl-RRT")
        note = f"OMPL's control RRT left out: `import ompl` fails ({why}).\n"
    rows = _run_all(maps_, seeds, planners, limit, a.verify_time)
    header = (f"# Planning cost growth (`tools/bench_scale.py{' --quick' if a.quick else ''}`)"
              f"\n\n{seeds} seed(s) per map, {limit:g} s time limit per run (a planner that "
              f"ignores it is killed at +{GRACE_S:g} s; the verifier gets {a.verify_time:g} s "
              f"more), one subprocess per run, {os.cpu_count()} cores. Times include failed "
              "runs. T / T_lb: flight time of verified plans over the obstacle-free per-axis "
              "bound.\n" + note)
    _write(report(rows, header), rows, a)
    return 0


def _run_all(maps_: list[tuple[str, int, int]], seeds: int, planners: list[str],
             limit: float, verify_s: float) -> list[dict]:
    from ras_mav import maps

    rows = []
    for fam, size, count in maps_:
        for seed in range(1, seeds + 1):
            boxes = len(maps.make_map(fam, seed, size, count).unsafe)
            for planner in planners:
                r = run_one(fam, size, count, seed, planner, limit, verify_s)
                r.update(family=fam, size=size, boxes=boxes, seed=seed, planner=planner)
                rows.append(r)
                print(f"  {fam} {size:g} {boxes} s{seed} {planner}: {r['status']} "
                      f"verified={r['verified']} {r['time_s']:.2f}s {r['message'][:60]}",
                      file=sys.stderr, flush=True)
    return rows


def _write(md: str, rows: list[dict], a: argparse.Namespace) -> None:
    print(md)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(md, encoding="utf-8")
    out.with_suffix(".json").write_text(json.dumps({"rows": rows}, indent=1),
                                        encoding="utf-8")
    figure(rows, Path(a.figure))


if __name__ == "__main__":
    sys.exit(main())
