"""Fly mode: short SITL flights (lockstep by default, wall clock at speed 10 with
`lockstep = false`), each on its own SITL and ports, judged by the SITL's truth CSV; logs
kept per --keep-logs; air seeds turn the wind; relay faults (in lockstep too)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from conftest import MISSIONS, run_cli

from ras_mav.campaign.truth import AIRBORNE_D_M, read_truth
from ras_mav.mission import load_mission
from ras_mav.record.reader import open_flight

PAPER = (MISSIONS / "paper.toml").as_posix()


def _sitl_processes_of(path: Path) -> list[str]:
    out = []
    for d in Path("/proc").iterdir():
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if "-m sim" in cmd and str(path) in cmd:
            out.append(cmd)
    return out


def test_two_flights_in_parallel_judged_by_their_truth(tmp_path):
    spec = tmp_path / "fly.toml"
    spec.write_text(f"""
[campaign]
name = "fly2"
mode = "fly"
missions = ["{PAPER}"]
planners = ["route-lp"]
lockstep = false
[campaign.starts]
list = [[0.5, 0.0, 0.5, 0.0], [2.5, 0.0, 2.5, 0.0]]
""")
    out = tmp_path / "out"
    r = run_cli("campaign", str(spec), "--out", str(out), "--workers", "2", "--keep-logs",
                "all", "--json", timeout=300)
    assert r.returncode in (0, 1), r.stderr
    assert json.loads(r.stdout)["ran"] == 2
    rows = pq.read_table(out / "results.parquet").to_pylist()
    mission = load_mission(MISSIONS / "paper.toml")
    ports = set()
    for row in rows:
        assert row["status"] == "solved" and row["clock"] == "wall x10" and row["air"] == "calm"
        assert row["flown_ok"] == (row["fly_exit"] == 0) and row["fly_reason"]
        log = out / row["log_path"]
        flight = open_flight(log)
        assert not flight.truncated and row["analysis_ok"] is not None
        ports.add(json.dumps(flight.metadata.get("run", {}).get("endpoint", "")))
        # the truth columns are the SITL's truth CSV, mapped through the mission's frame
        truth = read_truth(log.parent / "truth.csv")
        assert len(truth) > 100
        xy = mission.frame.from_ned(truth[:, 1:3])
        clear = min(float(np.min(b.distances(xy))) for b in mission.problem.unsafe)
        assert math.isclose(row["truth_min_clearance_m"], clear, abs_tol=1e-9)
        tb = mission.problem.target.box
        x, y = xy[np.nonzero(truth[:, 6] < AIRBORNE_D_M)[0][-1]]  # the last one in the air
        assert math.isclose(row["settle_depth_m"],
                            min(x - tb.x_lo, tb.x_hi - x, y - tb.y_lo, tb.y_hi - y), abs_tol=1e-9)
        assert row["passed"] == bool(row["flown_ok"] and clear > 0 and row["truth_reached"]
                                     and row["truth_stayed"])
        assert abs(xy[0][0] - row["start_x"]) < 0.05 and abs(xy[0][1] - row["start_y"]) < 0.05
    assert len(ports) == 2  # each flight had its own endpoint
    assert not _sitl_processes_of(out)
    assert (out / "report.html").read_text().count("data:image/png;base64,") == 3


def test_air_seeds_turn_the_wind_and_faults_go_through_the_relay(tmp_path):
    spec = tmp_path / "air.toml"
    spec.write_text(f"""
[campaign]
name = "air"
mode = "fly"
missions = ["{PAPER}"]
[campaign.starts]
list = [[2.5, 0.0, 2.5, 0.0]]
[[campaign.air]]
name = "breeze"
wind_ne_mps2 = [0.1, 0.05]
seeds = 2
[[campaign.faults]]
name = "loss10"
relay = ["both:loss=0.1"]
""")
    out = tmp_path / "out"
    r = run_cli("campaign", str(spec), "--out", str(out), "--workers", "2", "--keep-logs",
                "none", "--json", timeout=300)
    assert r.returncode in (0, 1), r.stderr
    rows = sorted(pq.read_table(out / "results.parquet").to_pylist(), key=lambda r: r["seed"])
    assert [r["seed"] for r in rows] == [0, 1]
    assert (rows[0]["wind_n_mps2"], rows[0]["wind_e_mps2"]) == (0.1, 0.05)
    assert (rows[1]["wind_n_mps2"], rows[1]["wind_e_mps2"]) == (-0.1, -0.05)  # turned 180°
    for row in rows:
        assert row["fault"] == "loss10" and row["log_path"] is None
        assert row["clock"] == "lockstep"
        assert row["truth_min_clearance_m"] is not None and row["fly_exit"] is not None
        assert row["link_lost"] is None or row["link_lost"] >= 0
    assert not (out / "logs").exists() or not any((out / "logs").iterdir())
