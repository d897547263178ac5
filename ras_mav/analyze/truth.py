"""The SITL's truth (its `--truth-csv`) against a mission's boxes, over the airborne time.

Judge flights by the truth where there is one: the ground's telemetry can be wrong, the
SITL's state is what happened. Used by the tests and tools/truth_clearance.py.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ras_mav.mission import Mission

AIRBORNE_D_M = -0.05  # above the ground by more than 5 cm (NED down < this)


@dataclass(frozen=True)
class TruthClearance:
    samples: int  # airborne truth rows
    duration_s: float  # vehicle time from the first to the last of them
    inside: int  # rows inside any unsafe box
    inside_per_box: dict[int, int]
    min_clearance: float  # field units, smallest distance to any box (0 inside)
    xy: np.ndarray  # (samples, 2) field positions


def read_truth(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a truth CSV: t_s, n, e, d, vn, ve, vd, armed as float arrays, mode."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[str, np.ndarray] = {k: np.array([float(r[k]) for r in rows])
                                  for k in ("t_s", "n", "e", "d", "vn", "ve", "vd", "armed")}
    out["mode"] = np.array([r["mode"] for r in rows])
    return out


def airborne_truth_clearance(mission: Mission, path: str | Path) -> TruthClearance:
    """Every airborne truth sample (armed, or above the ground) against every box."""
    t = read_truth(path)
    air = (t["armed"] > 0) | (t["d"] < AIRBORNE_D_M)
    xy = mission.frame.from_ned(np.column_stack([t["n"], t["e"]])[air])
    if not len(xy):
        return TruthClearance(0, 0.0, 0, {}, float("inf"), xy)
    d = np.vstack([b.distances(xy) for b in mission.problem.unsafe]) if \
        mission.problem.unsafe else np.full((1, len(xy)), np.inf)
    inside = d <= 0.0
    per_box = {i: int(n) for i, n in enumerate(inside.sum(axis=1)) if n}
    ts = t["t_s"][air]
    return TruthClearance(int(air.sum()), float(ts[-1] - ts[0]), int(inside.any(axis=0).sum()),
                          per_box, float(d.min()), xy)
