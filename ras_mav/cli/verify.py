"""`ras-mav verify PLAN --mission M`: the independent check of a plan file."""

from __future__ import annotations

import argparse

from ras_mav.cli._common import print_json
from ras_mav.mission import load_mission
from ras_mav.plan import Plan
from ras_mav.verify import verify


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="re-simulate a plan and check the spec, check by check",
                       description="Re-simulate plan.json's inputs from its x0 and check each "
                       "part of the spec against the mission: exit 0 all hold, 1 one fails.")
    p.add_argument("plan", help="plan file (plan.json)")
    p.add_argument("--mission", required=True, help="the mission file the plan is for")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission)
    plan = Plan.read(args.plan)
    verdict = verify(mission.problem, plan)
    note = None
    if plan.mission is not None and plan.mission != mission.name:
        note = f"plan was made for mission {plan.mission!r}, checked against {mission.name!r}"
    if args.json:
        print_json({**verdict.to_dict(), "plan": args.plan, "mission": mission.name,
                    "note": note})
    else:
        print(f"{args.plan} against {mission.name} (avoid = {verdict.avoid.value}): "
              f"{'VERIFIED' if verdict.ok else 'FAILED'}")
        if note:
            print(f"  note: {note}")
        for line in verdict.summary_lines():
            print(line)
        fv = verdict.first_violation
        if fv is not None and fv.first_step is not None:
            print(f"  first violation: {fv.name} at step {fv.first_step} "
                  f"(t = {fv.first_time_s:.2f} s)")
    return 0 if verdict.ok else 1
