"""Side-by-side planner benchmark on the paper's field (issues 2 and 6), Markdown out.

    python tools/bench_planners.py [--quick] [--random N] [--moving M] [--seed S]

1. Side by side on the reference starts: `rrt-paper`, the default (`route-lp`),
   `multirate`, `optimal`, and OMPL's control planners when the `ompl` package (2.x)
   imports (`tools/bench_ompl.py`); columns: success, verified success
   (`ras_mav.verify.verify`), planning time median and p90, speed-up against `rrt-paper`
   measured in the same run, flight duration, reach sample / N* (`optimal`, measured
   here), minimum clearance, contingency fraction (`contingency.contingency_fraction`).
2. Issue 2's table: the reference starts plus N seeded random free starts at rest.
3. The default on M seeded random starts with velocity: solved and verified, reported
   infeasible (by which test), other; planning time median, p90 and max.
4. `--scale`: the default on seeded map families (`ras_mav.maps`: 20x20 with 100 boxes,
   50x50 with 300, 100x100 with 1000, forest, corridors, maze) and on walled-in targets:
   success, verified, preferred margin kept, planning time median / p90 / max, verifier
   time, and the plan's time against two lower bounds: the obstacle-free per-axis minimum
   (`model.profile.interval_time`) and the margin-0 route's L-infinity length / v_max.

    python tools/bench_planners.py --scale-only [--scale-seeds K]    # the scale part alone
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections import Counter
from pathlib import Path

import numpy as np

from ras_mav.mission import load_mission
from ras_mav.model import Problem
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition, start_problem
from ras_mav.planning.contingency import contingency_fraction
from ras_mav.verify import verify

REFERENCE = [(0.5, 0.5), (0.5, 4.5), (2.5, 2.5), (4.5, 0.5), (0.2, 2.5)]
FAST = "route-lp"  # the default planner
RANDOMISED = {"rrt-paper"}  # planners whose seed changes the plan


_PAPER = load_mission(Path(__file__).resolve().parent.parent / "missions" / "paper.toml")


def paper_problem(x0) -> Problem:
    """The paper's field from missions/paper.toml, at the paper's zero margin, from x0."""
    return _PAPER.problem.with_margin(0.0).with_start(np.array(x0, float))


def random_starts(rng: np.random.Generator, n: int, moving: bool) -> list[np.ndarray]:
    out = []
    while len(out) < n:
        v = rng.uniform(-1, 1, 2) if moving else np.zeros(2)
        x0 = np.array([rng.uniform(0, 5), v[0], rng.uniform(0, 5), v[1]])
        p = paper_problem(x0)
        if start_problem(p) is None and not p.in_target(x0):
            out.append(x0)
    return out


def run(name: str, problem: Problem, seed: int, time_limit_s: float):
    spec = registry.get(name)
    t0 = time.perf_counter()
    result = spec.solve(problem, spec.make_params({}), np.random.default_rng(seed),
                        StopCondition(time_limit_s=time_limit_s))
    return result, time.perf_counter() - t0


def _pct(xs, q):
    return float(np.percentile(xs, q)) if xs else float("nan")


def row(name, runs, n_star, contingency=True):
    """runs: list of (problem, result, seconds); n_star: run index -> N* (or None)."""
    ok = [r for r in runs if r[1].status is PlanStatus.EXACT_SOLUTION]
    verdicts = {i: verify(r[0], r[1].plan) for i, r in enumerate(runs)
                if r[1].status is PlanStatus.EXACT_SOLUTION}
    good = sorted(i for i, v in verdicts.items() if v.ok)
    verified = [runs[i] for i in good]
    times = [r[2] for r in runs]
    dur = [r[1].plan.duration_s for r in verified]
    ratios = [runs[i][1].plan.reach_index / n_star[i] for i in good if n_star.get(i)]
    clear = [verdicts[i].min_clearance for i in good]
    cont = [contingency_fraction(r[0], r[1].plan) for r in verified] if contingency else []
    med = statistics.median
    return {"planner": name, "success": f"{len(ok)}/{len(runs)}",
            "verified": f"{len(verified)}/{len(runs)}", "t_med_s": med(times),
            "t_p90_s": _pct(times, 90), "flight_s": med(dur) if dur else float("nan"),
            "ratio_to_N*": med(ratios) if ratios else float("nan"),
            "worst_ratio": max(ratios) if ratios else float("nan"),
            "min_clear": min(clear) if clear else float("nan"),
            "contingency": med(cont) if cont else float("nan")}


def markdown(rows, cols=None, baseline="rrt-paper"):
    base = next((r["t_med_s"] for r in rows if r.get("planner") == baseline), None)
    cols = cols or ["planner", "success", "verified", "t_med_s", "t_p90_s", "speed-up",
                    "flight_s", "ratio_to_N*", "worst_ratio", "min_clear", "contingency"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        r = dict(r, **{"speed-up": base / r["t_med_s"] if base else float("nan")})
        cells = [f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def runs_of(name, problems, n_star, reps, time_limit_s=120.0):
    """Every (problem, seed) run of one planner, and the run index -> N* map."""
    runs, idx = [], {}
    for i, p in enumerate(problems):
        for seed in range(reps if name in RANDOMISED else 1):
            res, dt = run(name, p, seed, time_limit_s)
            idx[len(runs)] = n_star.get(i)
            runs.append((p, res, dt))
    return runs, idx


SCALE = [("random-boxes", 20, 100), ("random-boxes", 50, 300), ("large", 100, 1000),
         ("forest", 20, -1), ("corridors", 20, -1), ("maze", 0, -1)]


def scale_rows(seeds: int) -> list[dict]:
    """One row per map family and size: the default planner on `seeds` seeded maps."""
    from ras_mav.maps import make_map
    from ras_mav.model.profile import interval_time
    from ras_mav.planning import route

    rows = []
    for family, size, count in SCALE:
        times, cpus, vtimes, lb_axis, lb_route = [], [], [], [], []
        ok = kept = solved = 0
        for seed in range(seeds):
            p = make_map(family, seed=seed, size=size, count=count)
            c0 = time.process_time()
            res, dt = run(FAST, p, 0, 300.0)
            cpus.append(time.process_time() - c0)  # this process's CPU: load-independent
            times.append(dt)
            if res.plan is None:
                continue
            solved += 1
            t0 = time.perf_counter()
            ok += verify(p, res.plan).ok
            vtimes.append(time.perf_counter() - t0)
            kept += res.stats.get("margin_used") == p.margin
            d, tb, x0 = p.dynamics, p.target.box, p.x0
            t_free = max(interval_time(float(x0[0]), float(x0[1]), tb.x_lo, tb.x_hi, d.u_max,
                                       d.v_max),
                         interval_time(float(x0[2]), float(x0[3]), tb.y_lo, tb.y_hi, d.u_max,
                                       d.v_max))
            path = route.route(route.geometry(p.with_margin(0.0)), x0[[0, 2]])
            length = float(np.sum(np.max(np.abs(np.diff(path, axis=0)), axis=1)))
            flight = res.plan.reach_index * d.tau_s
            lb_axis.append(flight / t_free)
            lb_route.append(flight / (length / d.v_max))
        n_box = len(make_map(family, seed=0, size=size, count=count).unsafe)
        rows.append({"map": f"{family} {size or 'default'}", "boxes": n_box,
                     "solved": f"{solved}/{seeds}", "verified": f"{ok}/{seeds}",
                     "margin kept": f"{kept}/{solved}", "t_med_s": statistics.median(times),
                     "t_p90_s": _pct(times, 90), "t_max_s": max(times),
                     "cpu_med_s": statistics.median(cpus), "cpu_p90_s": _pct(cpus, 90),
                     "verify_max_s": max(vtimes) if vtimes else float("nan"),
                     "reach / free bound": statistics.median(lb_axis) if lb_axis else
                     float("nan"),
                     "reach / (route / v_max)": statistics.median(lb_route) if lb_route else
                     float("nan")})
    return rows


def walled_rows() -> list[dict]:
    """Walled-in targets on the big maps: reported infeasible, with the reason, how fast."""
    from ras_mav.maps import make_map
    from ras_mav.model import Box

    rows = []
    for family, size, count in SCALE[:3]:
        p = make_map(family, seed=0, size=size, count=count)
        s = float(size)
        wall = (Box(s - 1.3, s - 1.15, s - 1.3, s), Box(s - 1.3, s, s - 1.3, s - 1.15))
        p = Problem(p.dynamics, p.field, p.unsafe + wall, p.target, p.x0, p.avoid, p.margin)
        c0 = time.process_time()
        res, dt = run(FAST, p, 0, 300.0)
        rows.append({"map": f"{family} {size}", "status": res.status.value,
                     "time_s": dt, "cpu_s": time.process_time() - c0,
                     "reason": res.message.split(" and the")[0][:60]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="1 seed per randomised planner, 20 random starts at rest, 100 moving")
    ap.add_argument("--random", type=int, default=None, help="random free starts at rest")
    ap.add_argument("--moving", type=int, default=None, help="random starts with velocity")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ompl-time", type=float, default=10.0, help="OMPL time limit per run (s)")
    ap.add_argument("--scale", action="store_true", help="also the map families (section 4)")
    ap.add_argument("--scale-only", action="store_true", help="only the map families")
    ap.add_argument("--scale-seeds", type=int, default=10, help="seeded maps per family")
    a = ap.parse_args()
    if a.scale_only:
        print_scale(a.scale_seeds)
        return
    n_rand = a.random if a.random is not None else (20 if a.quick else 200)
    n_moving = a.moving if a.moving is not None else (100 if a.quick else 1000)
    reps = 1 if a.quick else 3
    ref = [paper_problem([x, 0.0, y, 0.0]) for x, y in REFERENCE]
    rng = np.random.default_rng(a.seed)
    rand = [paper_problem(s) for s in random_starts(rng, n_rand, moving=False)]
    print(f"# Planner benchmark (seed {a.seed}; {len(REFERENCE)} reference starts, {n_rand} "
          f"random at rest, {n_moving} random moving; {reps} seeds for randomised planners)\n")
    run(FAST, ref[0], 0, 60.0)  # warm-up: imports SciPy and builds the route geometry
    n_star, opt_runs = {}, []
    for i, p in enumerate(ref):
        res, dt = run("optimal", p, 0, 600.0)
        opt_runs.append((p, res, dt))
        if res.plan is not None:
            n_star[i] = res.plan.reach_index
    print("N* (`optimal`, this run): " + ", ".join(
        f"({x:g}, {y:g}) {n_star.get(i)}" for i, (x, y) in enumerate(REFERENCE)) + "\n")
    print("## Side by side on the reference starts (issue 6)\n")
    rows = []
    for name in ["rrt-paper", FAST, "multirate"]:
        runs, idx = runs_of(name, ref, n_star, reps)
        rows.append(row(name, runs, idx))
    rows.append(row("optimal", opt_runs, n_star))
    note = ""
    try:
        from bench_ompl import ompl_rows  # type: ignore[import-not-found]
    except ImportError as exc:
        note = f"\nOMPL control planners skipped: `ompl` does not import ({exc}).\n"
    else:
        ompl_out, note = ompl_rows(ref, n_star, reps, row, a.ompl_time)
        rows += ompl_out
    print(markdown(rows))
    print(note)
    print("N* from `optimal` in this run; ratio_to_N* = reach sample / N* (median; worst_ratio "
          "the largest); flight_s = plan length incl. the braking stay; speed-up = rrt-paper "
          "median / this median; min_clear = smallest verified distance to a box, samples "
          "and between; contingency = median fraction of plan states whose 1 s coast + full "
          "braking stop is clear.\n")
    print(f"## Reference + {n_rand} random free starts at rest (issue 2's table)\n")
    starts = ref + rand
    rows2 = []
    for name in ["rrt-paper", FAST, "multirate"]:
        runs, idx = runs_of(name, starts, {}, reps)
        rows2.append(row(name, runs, idx, contingency=False))
    print(markdown(rows2, ["planner", "success", "verified", "t_med_s", "t_p90_s", "speed-up",
                           "flight_s", "min_clear"]))
    print()
    moving = random_starts(np.random.default_rng(a.seed + 1000), n_moving, moving=True)
    counts, reasons, methods, times = Counter(), Counter(), Counter(), []
    for x0 in moving:
        p = paper_problem(x0)
        res, dt = run(FAST, p, 0, 60.0)
        times.append(dt)
        if res.status is PlanStatus.EXACT_SOLUTION:
            counts["solved, verified" if verify(p, res.plan).ok else "solved, NOT verified"] += 1
            methods[res.stats.get("method", "?")] += 1
        elif res.status is PlanStatus.INFEASIBLE:
            counts["reported infeasible"] += 1
            reasons[res.stats.get("feasibility", "?")] += 1
        else:
            counts[f"other: {res.status.value}"] += 1
    print(f"## `{FAST}` on {n_moving} seeded random starts with velocity (seed {a.seed + 1000})\n")
    print("| outcome | count |\n|---|---|")
    for k, v in sorted(counts.items()):
        print(f"| {k} | {v} |")
    print("\nsolved by: " + ", ".join(f"{k} {v}" for k, v in sorted(methods.items()))
          + "; infeasible proven by test: "
          + ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())))
    if times:
        print(f"\nplanning time median {statistics.median(times) * 1e3:.2f} ms, p90 "
              f"{_pct(times, 90) * 1e3:.2f} ms, max {max(times) * 1e3:.1f} ms")
    if a.scale:
        print()
        print_scale(a.scale_seeds)


def print_scale(seeds: int) -> None:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"## `{FAST}` on the map families ({seeds} seeds each; load average {load:.1f} "
          f"at the start)\n")
    run(FAST, paper_problem([0.5, 0.0, 0.5, 0.0]), 0, 60.0)  # warm-up: imports
    print(markdown(scale_rows(seeds), ["map", "boxes", "solved", "verified", "margin kept",
                                       "t_med_s", "t_p90_s", "t_max_s", "cpu_med_s",
                                       "cpu_p90_s", "verify_max_s",
                                       "reach / free bound", "reach / (route / v_max)"],
                   baseline=""))
    print("\nWalled-in targets (two thin boxes close the target corner):\n")
    print(markdown(walled_rows(), ["map", "status", "time_s", "cpu_s", "reason"], baseline=""))


if __name__ == "__main__":
    main()
