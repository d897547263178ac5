"""A replanned flight for the README (issue 13): the paper's mission on the lockstep PX4-like
SITL in calm air but for a deterministic gust pulse, then `ras-mav analyze --figures`.

    python tools/air_replan_figure.py --out out/replan   # writes out/replan/flight.mcap,
                                                          # truth.csv and the figures

The pulse (`--gust-pulse T_S,DUR_S,N,E` of the SITL) pushes the vehicle beyond the declared
air's tube in the stream; the figure shows the replan spliced in from the drifted state.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from ras_mav.campaign.flight import AirSample, FlightRequest, fly
from ras_mav.campaign.truth import judge_truth
from ras_mav.mission import load_mission
from ras_mav.planning import solve_mission

MISSION = Path(__file__).resolve().parent.parent / "missions" / "paper-framed.toml"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--pulse", default="26,1.5,1.0,0", help="T_S,DUR_S,N,E (vehicle time)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    m = load_mission(MISSION)
    plan = solve_mission(m).plan
    if plan is None:
        print("no plan", file=sys.stderr)
        return 1
    req = FlightRequest(m, plan, AirSample(seed=2), (), 10.0, True, args.out / "flight.mcap",
                        args.out / "truth.csv", args.out / "pids",
                        ("--gust-pulse", args.pulse))
    out = fly(req)
    print(f"fly: {out.reason}; truth: {judge_truth(req.truth_csv, m)}")
    return subprocess.call([sys.executable, "-m", "ras_mav", "analyze", str(req.log),
                            "--figures", str(args.out / "figures")])


if __name__ == "__main__":
    sys.exit(main())
