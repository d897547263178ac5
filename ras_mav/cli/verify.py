"""`ras-mav verify PLAN --mission M`: the independent check of a plan file."""

from __future__ import annotations

import argparse
import time

from ras_mav.cli._common import TIME_LIMIT_S, print_json
from ras_mav.cli._planning import mission_for_plan_start
from ras_mav.compiler import check_plan_for_mission
from ras_mav.mission import load_mission
from ras_mav.plan import Plan
from ras_mav.verify import verify

DEFAULT_TIME_LIMIT_S = 60.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="re-simulate a plan and check the spec, check by check",
                       description="Re-simulate plan.json's inputs from its x0 and check each "
                       "part of the spec against the mission: exit 0 all hold, 1 one fails "
                       "(or the time limit passed), 2 the plan is not for this mission (its "
                       "name, tau or x0 differ) or a file is bad.")
    p.add_argument("plan", help="plan file (plan.json)")
    p.add_argument("--mission", required=True, help="the mission file the plan is for")
    p.add_argument("--time-limit", type=TIME_LIMIT_S, default=DEFAULT_TIME_LIMIT_S,
                   metavar="S", help=f"stop checking after S seconds, exit 1 (default "
                   f"{DEFAULT_TIME_LIMIT_S:g})")
    p.add_argument("--start", metavar="X,VX,Y,VY|plan",
                   help="check a plan made for another start (`plan --start`): the plan's "
                   "x0 as given, or 'plan' for the plan's own x0; the mission's geometry "
                   "otherwise (without it a plan whose x0 is not the mission's is refused)")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    plan = Plan.read(args.plan)
    mission = mission_for_plan_start(args.start, mission, plan.x0, args.plan)
    check_plan_for_mission(mission, plan, args.plan)
    verdict = verify(mission.problem, plan, deadline=time.monotonic() + args.time_limit)
    if args.json:
        print_json({**verdict.to_dict(), "plan": args.plan, "mission": mission.name})
    else:
        print(f"{args.plan} against {mission.name} (avoid = {verdict.avoid.value}): "
              f"{'VERIFIED' if verdict.ok else 'FAILED'}")
        for line in verdict.summary_lines():
            print(line)
        fv = verdict.first_violation
        if fv is not None and fv.first_step is not None:
            print(f"  first violation: {fv.name} at step {fv.first_step} "
                  f"(t = {fv.first_time_s:.2f} s)")
    return 0 if verdict.ok else 1
