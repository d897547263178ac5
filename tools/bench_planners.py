"""Side-by-side planner benchmark on the paper's field (issues 2 and 6), Markdown out.

    python tools/bench_planners.py [--quick] [--random N] [--moving M] [--seed S]

Rows: every registered planner on the reference starts (and N seeded random free starts at
rest), OMPL's control planners when the `ompl` package (2.x) imports; columns: success,
verified success (`ras_mav.verify.verify`), planning time median and p90, flight duration
and its ratio to N* (`optimal`, measured here), minimum clearance, contingency fraction
(`contingency.contingency_fraction`). Then the fast planner on M seeded random starts with
velocity: solved and verified, proven infeasible, other. Ratios of planning time are
against `rrt-paper` measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import Counter

import numpy as np

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition, start_problem
from ras_mav.planning.contingency import contingency_fraction
from ras_mav.verify import verify

REFERENCE = [(0.5, 0.5), (0.5, 4.5), (2.5, 2.5), (4.5, 0.5), (0.2, 2.5)]
FAST = "multirate"


def paper_problem(x0) -> Problem:
    boxes = (Box(1, 2, 1, 2), Box(1, 2, 3, 5), Box(3, 4, 1, 2), Box(3, 4, 2.5, 3.5))
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0, 5, 0, 5), boxes,
                   Target(Box(4, 5, 4, 5), 0.1), np.array(x0, float))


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


def row(name, runs, n_star):
    """runs: list of (problem, result, seconds)."""
    ok = [r for r in runs if r[1].status is PlanStatus.EXACT_SOLUTION]
    good = {i for i, r in enumerate(runs)
            if r[1].status is PlanStatus.EXACT_SOLUTION and verify(r[0], r[1].plan).ok}
    verified = [runs[i] for i in sorted(good)]
    times = [r[2] for r in runs]
    dur = [r[1].plan.duration_s for r in verified]
    ratios = [runs[i][1].plan.n_steps / n_star[i] for i in sorted(good) if n_star.get(i)]
    clear = [verify(r[0], r[1].plan).min_clearance for r in verified]
    cont = [contingency_fraction(r[0], r[1].plan) for r in verified]
    med = statistics.median
    return {"planner": name, "success": f"{len(ok)}/{len(runs)}",
            "verified": f"{len(verified)}/{len(runs)}", "t_med_s": med(times),
            "t_p90_s": _pct(times, 90), "flight_s": med(dur) if dur else float("nan"),
            "ratio_to_N*": med(ratios) if ratios else float("nan"),
            "min_clear": min(clear) if clear else float("nan"),
            "contingency": med(cont) if cont else float("nan")}


def markdown(rows, baseline="rrt-paper"):
    base = next((r["t_med_s"] for r in rows if r["planner"] == baseline), None)
    cols = ["planner", "success", "verified", "t_med_s", "t_p90_s", "speed-up", "flight_s",
            "ratio_to_N*", "min_clear", "contingency"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        r = dict(r, **{"speed-up": base / r["t_med_s"] if base else float("nan")})
        cells = [f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few repeats, 100 moving starts")
    ap.add_argument("--random", type=int, default=None, help="random free starts at rest")
    ap.add_argument("--moving", type=int, default=None, help="random starts with velocity")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    n_rand = a.random if a.random is not None else (2 if a.quick else 10)
    n_moving = a.moving if a.moving is not None else (100 if a.quick else 1000)
    reps = 1 if a.quick else 3
    rng = np.random.default_rng(a.seed)
    starts = [np.array([x, 0.0, y, 0.0]) for x, y in REFERENCE]
    starts += random_starts(rng, n_rand, moving=False)
    problems = [paper_problem(s) for s in starts]
    print(f"# Planner benchmark (seed {a.seed}; {len(REFERENCE)} reference starts + {n_rand} "
          f"random at rest; {reps} seeds each for randomised planners)\n")
    n_star, rows = {}, []
    opt_runs = []
    for i, p in enumerate(problems):
        res, dt = run("optimal", p, 0, 600.0)
        opt_runs.append((p, res, dt))
        if res.plan is not None:
            n_star[i] = res.plan.reach_index
    print("N* per start: " + ", ".join(f"({s[0]:.2f}, {s[2]:.2f}) {n_star.get(i)}"
                                       for i, s in enumerate(starts)) + "\n")
    for name in ["rrt-paper", FAST]:
        runs, idx = [], {}
        for i, p in enumerate(problems):
            for seed in range(reps):
                res, dt = run(name, p, seed, 120.0)
                idx[len(runs)] = n_star.get(i)
                runs.append((p, res, dt))
        rows.append(row(name, runs, idx))
    rows.append(row("optimal", opt_runs, n_star))
    try:
        from bench_ompl import ompl_rows  # type: ignore[import-not-found]
        rows += ompl_rows(problems, n_star, reps, row)
        note = ""
    except ImportError as exc:
        note = (f"\nOMPL control planners skipped ({exc}): the adapter module "
                "tools/bench_ompl.py, with ompl_rows(problems, n_star, reps, row), is not "
                "written yet.\n")
    print(markdown(rows))
    print(note)
    print("N* from `optimal` in this run; ratio_to_N* = plan steps (incl. the braking step) / "
          "N*; speed-up = rrt-paper median / this median.\n")
    moving = random_starts(np.random.default_rng(a.seed + 1000), n_moving, moving=True)
    counts, times = Counter(), []
    for x0 in moving:
        p = paper_problem(x0)
        res, dt = run(FAST, p, 0, 60.0)
        times.append(dt)
        if res.status is PlanStatus.EXACT_SOLUTION:
            counts["solved, verified" if verify(p, res.plan).ok else "solved, NOT verified"] += 1
        elif res.status is PlanStatus.INFEASIBLE:
            counts[f"infeasible ({res.stats.get('feasibility')})"] += 1
        else:
            counts[res.status.value] += 1
    print(f"## `{FAST}` on {n_moving} seeded random starts with velocity\n")
    print("| outcome | count |\n|---|---|")
    for k, v in sorted(counts.items()):
        print(f"| {k} | {v} |")
    print(f"\nplanning time median {statistics.median(times):.3f} s, p90 "
          f"{_pct(times, 90):.3f} s, max {max(times):.3f} s")


if __name__ == "__main__":
    main()
