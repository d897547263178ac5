"""Judge a flight by the SITL's own truth (its --truth-csv), never by telemetry.

The truth is in local NED metres; it is mapped into field units through the mission's frame
(so a frame with 2 m per unit or a rotated axis map is judged in the field the plan was made
in), and distances are reported back in metres.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ras_mav.mission import Mission


@dataclass(frozen=True)
class TruthSummary:
    rows: int
    min_clearance_m: float  # smallest distance of the true position to any unsafe box
    reached: bool  # some true state in Xt (position in the target box, |v| <= v_tol per
    #                axis) from the mission's start on
    stayed: bool  # reached, and every later true position in the target box up to the
    #               touchdown (the first row on the ground after the last one in the air)
    settle_depth_m: float  # depth inside the target box (< 0: outside) of the last true
    #                        position in the air (above AIRBORNE_D_M; the last row if none)


AIRBORNE_D_M = -0.05  # a true down position above this (0 is the ground) is in the air
# Rows after the touchdown are not judged for reach and stay: the SITL's armed vehicle on
# the ground keeps PX4's wind-holding velocity integral without the wind (sim/ applies the
# air only in the air) and slides, which no real landing gear does.


def read_truth(path: Path) -> np.ndarray:
    """(T, 7) [t_s, n, e, vn, ve, armed, d] from a truth CSV (d NaN where the file has no
    down column); a cut last line is skipped."""
    out = []
    with path.open(newline="") as fh:
        for rec in csv.DictReader(fh):
            try:
                out.append([float(rec["t_s"]), float(rec["n"]), float(rec["e"]),
                            float(rec["vn"]), float(rec["ve"]), float(rec["armed"]),
                            float(rec.get("d") or "nan")])
            except (KeyError, TypeError, ValueError):
                continue
    return np.array(out, float).reshape(-1, 7)


def judge_truth(path: Path, mission: Mission, from_vehicle_s: float | None = None
                ) -> TruthSummary:
    """The truth against the spec. Avoid covers every row; reach and stay are judged from
    `from_vehicle_s` on (the plan's start, t = 0 of the mission, as the flown verdict judges
    them; None: from the first row). Before it the vehicle takes off, hovers and flies to
    the plan's start, and a start next to the target can drift through the target's corner
    on the way, which is not the mission leaving the target."""
    truth = read_truth(path) if path.exists() else np.zeros((0, 7))
    if len(truth) == 0:
        return TruthSummary(0, math.nan, False, False, math.nan)
    frame, problem = mission.frame, mission.problem
    m = frame.m_per_unit
    xy = frame.from_ned(truth[:, 1:3])
    vxy = frame.vec_from_ned(truth[:, 3:5])
    clear = min((float(np.min(b.distances(xy))) for b in problem.unsafe), default=math.inf)
    tb, v_tol = problem.target.box, problem.target.v_tol
    in_box = ((xy[:, 0] >= tb.x_lo) & (xy[:, 0] <= tb.x_hi)
              & (xy[:, 1] >= tb.y_lo) & (xy[:, 1] <= tb.y_hi))
    in_xt = in_box & (np.abs(vxy[:, 0]) <= v_tol) & (np.abs(vxy[:, 1]) <= v_tol)
    up = np.nonzero(truth[:, 6] < AIRBORNE_D_M)[0]
    end = min(int(up[-1]) + 2, len(truth)) if len(up) else len(truth)  # through touchdown
    begin = 0 if from_vehicle_s is None else int(np.searchsorted(truth[:, 0],
                                                                 from_vehicle_s - 1e-9))
    reached = bool(in_xt[begin:end].any())
    stayed = reached and bool(in_box[begin + int(np.argmax(in_xt[begin:end])):end].all())
    x, y = xy[up[-1] if len(up) else -1]
    depth = min(x - tb.x_lo, tb.x_hi - x, y - tb.y_lo, tb.y_hi - y)
    return TruthSummary(len(truth), clear * m, reached, stayed, float(depth) * m)


@dataclass(frozen=True)
class AirborneClearance:
    """The armed (airborne) part of a truth CSV against the mission's unsafe boxes."""

    samples: int  # armed truth rows
    duration_s: float  # vehicle time from the first to the last of them
    inside: int  # rows inside any unsafe box
    inside_per_box: dict[int, int]
    min_clearance: float  # field units, smallest distance to any box (0 inside)
    xy: np.ndarray  # (samples, 2) field positions


def airborne_clearance(path: Path, mission: Mission) -> AirborneClearance:
    """Every armed truth sample (takeoff to disarm: transit and landing included) against
    every box, in field units (the SITL's truth at 50 Hz, not telemetry)."""
    truth = read_truth(path)
    air = truth[truth[:, 5] > 0]
    xy = mission.frame.from_ned(air[:, 1:3])
    if not len(xy) or not mission.problem.unsafe:
        return AirborneClearance(len(xy), 0.0, 0, {}, math.inf, xy)
    d = np.vstack([b.distances(xy) for b in mission.problem.unsafe])
    inside = d <= 0.0
    per_box = {i: int(n) for i, n in enumerate(inside.sum(axis=1)) if n}
    return AirborneClearance(len(xy), float(air[-1, 0] - air[0, 0]),
                             int(inside.any(axis=0).sum()), per_box, float(d.min()), xy)
