"""The truth judge's window: avoid over every row, reach and stay from the plan's start.

Found by the 228-flight campaign (missions/campaigns/paper-fly200.toml): from (3.5, 4.5), in
moderate air through a relay dropping 20 % of the datagrams, the vehicle drifted 0.5 m
during the takeoff, through the target's corner, and back out on the transit to the plan's
start; the plan then reached the target and stayed. Judged from the first row, the truth
said "left the target" while the flown verdict (which judges the mission from the plan's
start) said held: the two judged different windows. Now both judge the mission part."""

from __future__ import annotations

import pytest
from conftest import MISSIONS

from ras_mav.campaign.truth import judge_truth
from ras_mav.mission import load_mission

HEADER = "t_s,n,e,d,vn,ve,vd,armed,mode"


def _truth(tmp_path, rows: list[tuple[float, float, float, float]]):
    """rows of (t_s, n, e, d) at rest, armed; written as the SITL writes its truth CSV."""
    path = tmp_path / "truth.csv"
    path.write_text("\n".join([HEADER] + [f"{t:.2f},{n:.3f},{e:.3f},{d:.3f},0,0,0,1,OFFBOARD"
                                          for t, n, e, d in rows]) + "\n")
    return path


def _flight(box_in_takeoff: bool, box_in_plan: bool = False):
    """Takeoff drift (t < 2) through the target's corner (e = 4.05) or beside it, the transit
    back to the start (e = 3.5), t0 = 3 s, the plan into the target (4.25, 4.25), the stay,
    the landing; optionally the plan crosses a box (the paper's [3, 4] x [2.5, 3.5])."""
    rows = []
    for k in range(300):
        t = 0.02 * k
        if t < 2.0:
            n, e = 4.5, 4.05 if (box_in_takeoff and 1.0 < t < 1.5) else 3.6
        elif t < 3.0:
            n, e = 4.5, 3.5
        else:
            n, e = (3.0, 3.5) if (box_in_plan and t < 3.2) else (4.25, 4.25)
        d = -2.0 if k < 290 else 0.0
        rows.append((t, n, e, d))
    return rows


@pytest.fixture(scope="module")
def mission():
    return load_mission(MISSIONS / "paper.toml")


def test_reach_and_stay_are_judged_from_the_plan_s_start(tmp_path, mission):
    path = _truth(tmp_path, _flight(box_in_takeoff=True))
    whole = judge_truth(path, mission)  # from the first row: the takeoff's corner counts
    assert whole.reached and not whole.stayed
    s = judge_truth(path, mission, from_vehicle_s=3.0)
    assert s.reached and s.stayed and s.settle_depth_m == pytest.approx(0.25)
    clean = judge_truth(_truth(tmp_path, _flight(box_in_takeoff=False)), mission)
    assert clean.reached and clean.stayed  # no corner: both windows agree


def test_avoid_still_covers_the_whole_flight(tmp_path, mission):
    """A box touched before the plan's start is still a box touched."""
    rows = _flight(box_in_takeoff=False)
    rows[60] = (rows[60][0], 3.0, 3.5, -2.0)  # t = 1.2 s, in the takeoff: inside a box
    s = judge_truth(_truth(tmp_path, rows), mission, from_vehicle_s=3.0)
    assert s.min_clearance_m == 0.0 and s.stayed
    late = judge_truth(_truth(tmp_path, _flight(False, box_in_plan=True)), mission, 3.0)
    assert late.min_clearance_m == 0.0
