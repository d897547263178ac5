"""`ras-mav plan MISSION`: plan, verify, write plan.json and the figures."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ras_mav.cli._common import TIME_LIMIT_S, hard_deadline, print_json
from ras_mav.cli._planning import add_planning_options, planning_choice
from ras_mav.fileio import check_output, check_output_dir
from ras_mav.mission import load_mission
from ras_mav.planning import solve_mission
from ras_mav.planning.contingency import contingency_fraction
from ras_mav.verify import verify


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan a mission, verify it, write plan.json and figures",
                       description="Plan a mission with its planner (or --planner), check the "
                       "plan with the independent verifier, write plan.json and the figures.")
    p.add_argument("mission", help="mission file (TOML), e.g. missions/paper.toml")
    add_planning_options(p)
    p.add_argument("--time-limit", type=TIME_LIMIT_S, metavar="S",
                   help="stop planning (TIMEOUT) after S seconds (default: the mission's "
                   "[planner] time_limit_s, else 60)")
    p.add_argument("--out", default="out/plan", help="output folder (default: out/plan)")
    p.add_argument("--no-figures", action="store_true", help="write plan.json only")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out = check_output_dir(args.out, "--out")
    check_output(out / "plan.json", "--out")
    mission = load_mission(args.mission)
    if args.time_limit is not None:
        mission = dataclasses.replace(mission, planner=dataclasses.replace(
            mission.planner, time_limit_s=args.time_limit))
    choice = planning_choice(args, mission)
    name, x0 = choice.name, choice.x0
    with hard_deadline(mission.planner.time_limit_s, "planning",
                       "raise it with --time-limit or [planner] time_limit_s"):
        result = solve_mission(mission, planner=name, params=choice.params, seed=args.seed,
                               x0=x0)
    problem = mission.problem if x0 is None else mission.problem.with_start(x0)
    robust = _robust_summary(mission, result, name, choice.params, args.seed, x0)
    verdict = verify(problem, result.plan) if result.plan is not None else None
    files: list[Path] = []
    if result.plan is not None and verdict is not None:
        result.plan.stats["verified"] = bool(verdict.ok)
        files.append(result.plan.write(out / "plan.json"))
    if not args.no_figures:
        from ras_mav.plots import plan_figures

        seed = args.seed if args.seed is not None else mission.planner.seed
        title = f"{mission.name}: {name}, seed {seed}"
        files += plan_figures(problem, result.plan, result.tree, out, title)
    ok = result.status.solved and verdict is not None and verdict.ok
    summary = {
        "mission": mission.name,
        "planner": name,
        "status": result.status.value,
        "message": result.message,
        "found": result.plan is not None,
        "verified": bool(verdict.ok) if verdict else False,
        "iterations": result.stats.get("iterations"),
        "tree_nodes": result.stats.get("tree_nodes"),
        "planning_time_s": result.stats.get("planning_time_s"),
        "flight_duration_s": result.plan.duration_s if result.plan else None,
        "reach_time_s": result.plan.reach_time_s if result.plan else None,
        "verdict": verdict.to_dict() if verdict else None,
        "contingency_fraction": (contingency_fraction(problem, result.plan)
                                 if result.plan is not None else None),
        "files": [str(f) for f in files],
        "robust": robust,
    }
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary, verdict)
    return 0 if ok else 1


def _robust_summary(mission, result, name, params, seed, x0) -> dict:
    """What the declared air made planning use, and the settle point's time cost against
    the plan to the target's edge (planned the same way)."""
    from ras_mav.planning.robust import budget_for
    from ras_mav.planning.settle import settle_depth

    budget = budget_for(mission)
    out: dict = {"lines": budget.lines(), "margin_field": budget.margin_field,
                 "headroom": budget.headroom, "settle_margin": mission.settle_margin}
    if not budget.feasible:
        out["lines"].append(f"cannot hold: {budget.why}")
    problem = mission.problem if x0 is None else mission.problem.with_start(x0)
    if result.plan is not None and mission.settle_margin > 0:
        edge = solve_mission(mission, planner=name, params=params, seed=seed, x0=x0,
                             settle=False)
        depth = settle_depth(problem, result.plan)
        line = f"settle: at rest {depth:.3f} field units inside the target"
        if edge.plan is not None:
            cost = result.plan.duration_s - edge.plan.duration_s
            out["settle_cost_s"] = cost
            line += (f" (settle margin {mission.settle_margin:g}); costs {cost:+.1f} s over "
                     f"the plan to the target's edge ({edge.plan.duration_s:.1f} s)")
        out["settle_depth"] = depth
        out["lines"].append(line)
    return out


def _print_summary(s: dict, verdict) -> None:
    found = "found" if s["found"] else f"not found ({s['status']}: {s['message']})"
    print(f"{s['mission']}: {s['planner']}: plan {found}")
    stats = [f"{k.replace('_', ' ')} {s[k]}" for k in ("iterations", "tree_nodes")
             if s[k] is not None]
    if s["planning_time_s"] is not None:
        stats.append(f"planning time {s['planning_time_s']:.3f} s")
    print("  " + ", ".join(stats))
    if s["found"]:
        print(f"  flight {s['flight_duration_s']:.1f} s (reach at {s['reach_time_s']:.1f} s, "
              f"then brake to rest in the target)")
        print(f"  failsafe stops: {s['contingency_fraction']:.0%} of states keep a clear stop "
              f"after a 1 s coast")
        print(f"  verifier: {'VERIFIED' if verdict.ok else 'FAILED'}")
        for line in verdict.summary_lines():
            print("  " + line)
    for line in s["robust"]["lines"]:
        print("  " + line)
    for f in s["files"]:
        print(f"  wrote {f}")
