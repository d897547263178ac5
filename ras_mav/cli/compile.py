"""`ras-mav compile PLAN --mission M`: the plan as a setpoint stream in local NED (CSV/JSON)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ras_mav.cli._common import number, print_json
from ras_mav.compiler import check_plan_for_mission, compile_plan, stretch_factor
from ras_mav.errors import UsageError
from ras_mav.fileio import check_output
from ras_mav.mission import load_mission
from ras_mav.plan import Plan
from ras_mav.setpoints import VehicleLimits


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compile", help="compile a plan into a MAVLink setpoint stream",
                       description="Resample a plan exactly at the setpoint rate in the "
                       "vehicle's local NED frame (the mission's [frame]), with position, "
                       "velocity and acceleration feed-forward; stretch time if the vehicle's "
                       "limits are lower than the plan needs.")
    p.add_argument("plan", help="plan.json from `ras-mav plan`")
    p.add_argument("--mission", required=True, help="the mission file the plan was made for")
    p.add_argument("--rate", type=number(1, 1000, "Hz"),
                   help="setpoint rate in Hz, 1-1000 (default: the mission's)")
    p.add_argument("--out", help="output file, .csv or .json (default: out/setpoints.csv and "
                   "out/setpoints.json)")
    p.add_argument("--accel-max", type=number(0.01, 100, "m/s²"), metavar="MPS2",
                   help="vehicle acceleration limit per horizontal axis (m/s²)")
    p.add_argument("--speed-max", type=number(0.01, 100, "m/s"), metavar="MPS",
                   help="vehicle speed limit per horizontal axis (m/s)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(run=run)


MAX_SETPOINTS = 200_000  # 66 min at 50 Hz; its JSON output peaks near 500 MB (README)


def run(args: argparse.Namespace) -> int:
    outs = [Path(args.out)] if args.out else [Path("out/setpoints.csv"),
                                              Path("out/setpoints.json")]
    if args.out and outs[0].suffix.lower() not in (".csv", ".json"):
        raise UsageError("--out", "a file name ending in .csv or .json", args.out)
    for out in outs:
        check_output(out, "--out")
    mission = load_mission(args.mission)
    plan = Plan.read(args.plan)
    check_plan_for_mission(mission, plan, args.plan)
    rate, accel, speed = args.rate, args.accel_max, args.speed_max
    limits = None
    if accel is not None or speed is not None:
        limits = VehicleLimits(accel or math.inf, speed or math.inf)
    count = plan.duration_s * stretch_factor(plan, mission.frame, limits) * (
        rate or mission.frame.rate_hz)
    if count > MAX_SETPOINTS:
        raise UsageError("--rate" if rate else args.plan, f"a stream of at most {MAX_SETPOINTS} "
                         "setpoints (plan duration x time stretch x rate)", f"{count:.0f}")
    stream = compile_plan(plan, mission.frame, limits, rate_hz=rate)
    if args.out:
        files = [stream.write(outs[0])]
    else:
        files = [stream.write_csv("out/setpoints.csv"), stream.write_json("out/setpoints.json")]
    summary = {
        "mission": mission.name, "setpoints": len(stream), "rate_hz": stream.rate_hz,
        "duration_s": stream.duration_s, "stretch": stream.stretch,
        "type_mask": f"0x{stream.type_mask:04X}", "frame": "MAV_FRAME_LOCAL_NED",
        "notes": stream.notes, "files": [str(f) for f in files],
    }
    if args.json:
        print_json(summary)
    else:
        print(f"{mission.name}: {len(stream)} setpoints at {stream.rate_hz:g} Hz over "
              f"{stream.duration_s:.2f} s, type_mask 0x{stream.type_mask:04X} "
              "(position+velocity+acceleration), MAV_FRAME_LOCAL_NED")
        for note in stream.notes:
            print(f"  {note}")
        for f in files:
            print(f"  wrote {f}")
    return 0
