"""Clearance of a SITL truth CSV (`--truth-csv`) to a mission's unsafe boxes, airborne only.

    python tools/truth_clearance.py MISSION.toml TRUTH.csv

Airborne: armed, or more than 5 cm above the ground (D < -0.05 m). Prints the number of
airborne samples, how many lie inside a box (per box), and the smallest distance to any box
in field units; exit 1 if any sample is inside a box.
"""

from __future__ import annotations

import sys

import numpy as np

from ras_mav.analyze.truth import airborne_truth_clearance
from ras_mav.mission import load_mission


def main(argv: list[str]) -> int:
    mission = load_mission(argv[0])
    c = airborne_truth_clearance(mission, argv[1])
    print(f"{c.samples} airborne truth samples over {c.duration_s:.1f} s, inside a box: "
          f"{c.inside} {c.inside_per_box}, min clearance {c.min_clearance:.4f} (field units)")
    return 1 if c.inside else 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main(sys.argv[1:]))
