"""Clearance of a SITL truth CSV (`--truth-csv`) to a mission's unsafe boxes, airborne only.

    python tools/truth_clearance.py MISSION.toml TRUTH.csv

Airborne: armed (takeoff to disarm, the transit and the landing included). Prints the number of
airborne samples, how many lie inside a box (per box), and the smallest distance to any box
in field units; exit 1 if any sample is inside a box.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ras_mav.campaign.truth import airborne_clearance
from ras_mav.mission import load_mission


def main(argv: list[str]) -> int:
    mission = load_mission(argv[0])
    c = airborne_clearance(Path(argv[1]), mission)
    print(f"{c.samples} airborne truth samples over {c.duration_s:.1f} s, inside a box: "
          f"{c.inside} {c.inside_per_box}, min clearance {c.min_clearance:.4f} (field units)")
    return 1 if c.inside else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
