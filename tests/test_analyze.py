"""`ras-mav analyze` on real flight logs: a `fly --sitl` flight, a doctored plan flown on the
SITL (recorded by the real Recorder), cuts at seeded byte offsets, damaged files, exports.
"""

from __future__ import annotations

import base64
import csv
import json
import random
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink import mavutil

from ras_mav.analyze import export, report
from ras_mav.analyze.session import axis_plan, record_flight
from ras_mav.cli.main import main
from ras_mav.flight.verdict import position_tolerance
from ras_mav.mission import load_mission
from ras_mav.record import open_flight
from ras_mav.sitl_process import SitlOptions
from tests.conftest import ROOT, run_cli

sys.path.insert(0, str(ROOT / "tests" / "corpus" / "mcap"))
from damage import write_damaged  # noqa: E402

# Doctored: east along y = 1.3, straight through box 0 ([1,2]x[1,2]) and box 2.
CLIP_WAYPOINTS = [(0.5, 1.3), (4.5, 1.3), (4.5, 4.5)]


def cli(capsys, *args: str) -> tuple[int, str, str]:
    """The CLI in this process (same entry point as the console script), output captured."""
    capsys.readouterr()
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="session")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("flights")
    mission_path = ROOT / "missions" / "paper.toml"  # plans with its own 0.1 margin
    clean = d / "clean.mcap"
    r = run_cli("fly", str(mission_path), "--sitl", "--speed", "5", "--log", str(clean),
                timeout=90)
    assert r.returncode == 0, r.stdout + r.stderr
    mission = load_mission(mission_path)
    clip = d / "clip.mcap"
    truth = d / "clip.truth.csv"
    # the ideal vehicle flies the doctored bang-bang plan as planned, so avoid fails first
    # (PX4's controller overshoots its corners and fails u_bound before the box)
    record_flight(mission, axis_plan(mission, CLIP_WAYPOINTS), clip,
                  SitlOptions.for_mission(mission, 5.0, airborne=True, vehicle="ideal"),
                  stay_s=1.0, truth_csv=truth)
    return {"clean": clean, "clip": clip, "truth": truth, "dir": d}


def test_clean_fly_log_passes_with_report(logs, tmp_path):
    """a clean fly --sitl log: exit 0, every check ok, a self-contained HTML report."""
    html = tmp_path / "r.html"
    r = run_cli("analyze", str(logs["clean"]), "--report", str(html))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.startswith("# clean.mcap: SPEC HELD")
    for check in ("domain", "avoid_samples", "avoid_between", "u_bound", "v_bound", "reach",
                  "stay"):
        assert re.search(rf"\| {check} \| ok \|", r.stdout), check
    page = html.read_text()
    imgs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(imgs) == 4 and all(base64.b64decode(i)[:4] == b"\x89PNG" for i in imgs)
    assert "Spec held" in page and "<script" not in page and "http" not in page
    log = open_flight(logs["clean"])
    rep = report.analyze(log)
    assert rep.tracking.horizontal_max_m < 0.2
    assert 45 < rep.stream.rate_hz < 55
    assert all(b.min_distance > 0.05 for b in rep.spec.boxes)
    flown = next(c for c in log.checks if c["kind"] == "flown")
    assert flown["ok"] == rep.ok  # agrees with the executive's own verdict
    kinds = {e.kind for e in rep.events}
    assert {"mode", "arming", "phase"} <= kinds
    assert {c["name"] for c in rep.link.commands} >= {"ARM_DISARM", "DO_SET_MODE"}
    assert all(c["result"] == "ACCEPTED" for c in rep.link.commands)


def test_clipping_flight_fails_at_the_right_time(logs):
    """a flight through box 0: exit 1, avoid fails first when the true track enters it."""
    r = run_cli("analyze", str(logs["clip"]), "--json")
    assert r.returncode == 1, r.stderr
    out = json.loads(r.stdout)
    fv = out["spec"]["first_violation_state"]
    assert fv["check"] in ("avoid_samples", "avoid_between")
    rep = report.analyze(open_flight(logs["clip"]))
    rows = list(csv.DictReader(logs["truth"].open()))
    t0 = rep.timing.t0_vehicle_s
    enter = next(float(row["t_s"]) for row in rows
                 if 1.0 <= float(row["e"]) <= 2.0 and 1.0 <= float(row["n"]) <= 2.0)
    # the truth enters the box within one sample of the verdict (tau = 0.1 s); the verdict
    # errs on the safe side by the declared noise's tolerance (boxes inflated by it), so it
    # may flag the entry up to that distance over the speed limit earlier
    mission = load_mission(ROOT / "missions" / "paper.toml")
    early_s = position_tolerance(mission) / mission.problem.dynamics.v_max
    assert enter - t0 - 0.1 - 0.03 - early_s <= fv["t_s"] <= enter - t0 + 0.03
    assert abs(fv["x"][0] - 1.0) < 0.12 and abs(fv["x"][2] - 1.3) < 0.05
    box0 = out["spec"]["boxes"][0]
    assert box0["min_distance"] == 0.0 and 0.8 < box0["inside_s"] < 1.6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_truncated_at_random_offsets_gives_partial_analysis(logs, tmp_path, seed, capsys):
    """cut at seeded byte offsets: analysed up to the cut, with a truncation note; salvage
    writes an indexed file that the mcap library's seeking reader opens."""
    blob = logs["clean"].read_bytes()
    rng = random.Random(seed)
    cut = rng.randrange(int(0.45 * len(blob)), len(blob) - 200)
    short = tmp_path / "short.mcap"
    short.write_bytes(blob[:cut])
    fixed = tmp_path / "fixed.mcap"
    rc, stdout, err = cli(capsys, "analyze", str(short), "--json", "--salvage", str(fixed))
    assert rc in (0, 1), err
    out = json.loads(stdout)
    assert out["truncated"] and out["truncated_from_s"] is not None
    assert out["notes"][0].startswith("TRUNCATED")
    with fixed.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        n = sum(1 for _ in reader.iter_messages())
    log = open_flight(short)
    assert n == sum(len(v) for v in log.messages.values())
    again = open_flight(fixed)
    assert not again.truncated and len(again.frames) == len(log.frames)
    assert set(again.attachments) == set(log.attachments)


def test_damaged_files_exit_2_with_one_line(logs, tmp_path, capsys):
    """at least ten kinds of damage: exit 2, one line on stderr, no traceback (two of them
    also as a separate process, as a user runs it)."""
    paths = write_damaged(logs["clean"], tmp_path / "damaged", seed=5)
    paths += [tmp_path / "missing.mcap", tmp_path]
    assert len(paths) >= 10
    for p in paths:
        rc, out, err = cli(capsys, "analyze", str(p), "--report", str(tmp_path / "r.html"))
        assert rc == 2, (p.name, out, err)
        assert len(err.strip().splitlines()) == 1 and str(p) in err, (p.name, err)
        assert "Traceback" not in err and out == ""
    assert not (tmp_path / "r.html").exists()
    for p in (paths[0], paths[-3]):
        r = run_cli("analyze", str(p))
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "Traceback" not in r.stderr


def test_csv_and_merged_table_match_the_log(logs, tmp_path):
    out = tmp_path / "csv"
    r = run_cli("analyze", str(logs["clean"]), "--csv", str(out), "--rate", "10")
    assert r.returncode == 0, r.stderr
    log = open_flight(logs["clean"])
    for topic, msgs in log.messages.items():
        rows = list(csv.DictReader((out / export.topic_file(topic)).open()))
        assert len(rows) == len(msgs), topic
        assert [int(x["log_time_ns"]) for x in rows] == [m.log_time_ns for m in msgs]
    sp_rows = list(csv.DictReader((out / export.topic_file("/setpoint/compiled")).open()))
    got = np.array([[float(x[f"pos_ned_m[{i}]"]) for i in range(3)] for x in sp_rows])
    assert np.array_equal(got, log.setpoints.pos_ned_m)
    merged = list(csv.DictReader((out / "merged.csv").open()))
    rep = report.analyze(log)
    t = np.array([float(x["t_s"]) for x in merged])
    assert np.allclose(np.diff(t), 0.1)
    tv = t + rep.timing.t0_vehicle_s
    order = np.argsort(log.states.t_s)
    north = np.interp(tv, log.states.t_s[order], log.states.pos_ned_m[order, 0])
    assert np.allclose([float(x["north_m"]) for x in merged], north, atol=1e-6)
    # setpoints are held: the last one sent at or before each tick
    sent = rep.timing.clock.vehicle_s(log.setpoints.t_mono_ns) - rep.timing.t0_vehicle_s
    for x in merged[:: max(1, len(merged) // 25)]:
        k = np.nonzero(sent <= float(x["t_s"]))[0]
        if len(k):
            j = k[np.argmax(sent[k])]
            assert float(x["sp_north_m"]) == pytest.approx(log.setpoints.pos_ned_m[j, 0])
            assert x["phase"] == log.setpoints.phase[j]


def test_tlog_reads_back_with_pymavlink(logs, tmp_path):
    path = tmp_path / "flight.tlog"
    r = run_cli("analyze", str(logs["clean"]), "--tlog", str(path))
    assert r.returncode == 0, r.stderr
    log = open_flight(logs["clean"])
    expected = sum(1 for f in log.frames if f.crc_ok)
    conn = mavutil.mavlink_connection(str(path))
    count, last_t = 0, 0.0
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA":
            count += 1
            assert msg._timestamp >= last_t - 1e-6
            last_t = msg._timestamp
    conn.close()
    assert count == expected
    assert abs(last_t - (log.frames[-1].t_mono_ns + log.wall_minus_mono_ns) / 1e9) < 1e-3


def test_baseline_compares_and_overlays(logs, tmp_path):
    html = tmp_path / "cmp.html"
    r = run_cli("analyze", str(logs["clip"]), "--baseline", str(logs["clean"]), "--report",
                str(html))
    assert r.returncode == 1
    assert "| metric | this | baseline | diff |" in r.stdout
    assert "clearance_box0" in r.stdout
    assert "Against baseline clean.mcap" in html.read_text()


def test_usage_errors_are_one_line(logs, capsys):
    rc, _, err = cli(capsys, "analyze", str(logs["clean"]), "--rate", "0")
    assert rc == 2 and len(err.strip().splitlines()) == 1
    rc, _, err = cli(capsys, "analyze", str(logs["clean"]), "--salvage", str(logs["clean"]))
    assert rc == 2 and "must not overwrite" in err
    assert Path(logs["clean"]).stat().st_size > 0
