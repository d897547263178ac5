"""Issue 16 on real UDP: every airborne second planned and judged (the transit, checked on
the SITL's truth), a landed vehicle flown again, a velocity start flown with its lead-in,
and a flight that never happened claimed as nothing (a fake vehicle that refuses to arm).

Each flight runs the SITL at --speed 10 on 127.0.0.1 and a free port, bounded in time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from ras_mav.campaign.truth import airborne_clearance, read_truth
from ras_mav.link import _protocol as protocol
from ras_mav.mission import load_mission
from ras_mav.record import open_flight
from ras_mav.sitl_process import free_udp_port
from tests.conftest import MISSIONS, ROOT, run_cli

FRAMED = MISSIONS / "paper-framed.toml"


class Sitl:
    """`python -m sim` at a start (NED, m), sending to a free port, with its truth CSV."""

    def __init__(self, tmp: Path, start_ned: str) -> None:
        self.port, self.truth = free_udp_port(), tmp / "truth.csv"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sim", "--speed", "10", "--listen", "0", "--target",
             f"127.0.0.1:{self.port}", f"--start={start_ned}", "--truth-csv", str(self.truth),
             "--duration", "300"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True, cwd=ROOT, start_new_session=True)
        assert self.proc.stdout is not None
        assert self.proc.stdout.readline().startswith("sitl: ready")

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.port}"

    def stop(self) -> None:
        os.killpg(self.proc.pid, signal.SIGTERM)
        self.proc.wait(10)


@pytest.fixture
def sitl_in_target(tmp_path):
    s = Sitl(tmp_path, "4.5,4.5,0")  # paper-framed: x east, y north, so field (4.5, 4.5)
    yield s
    s.stop()


def fly(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return run_cli("fly", *args, "--speed", "10", timeout=timeout, cwd=ROOT)


def test_transit_from_the_target_is_planned_and_judged_then_the_landed_vehicle_flies_again(
        tmp_path, sitl_in_target):
    """The issue's case: the SITL starts in the target (4.5, 4.5), the plan at (0.5, 0.5).
    No airborne truth sample lies inside a box; the flown verdict covers the transit and
    analyze shows it; a second `fly` to the same (landed, in LAND) SITL arms and flies."""
    mission = load_mission(FRAMED)
    log = tmp_path / "a.mcap"
    r = fly(str(FRAMED), "--connect", sitl_in_target.url, "--log", str(log))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "transit: " in r.stdout and "verified" in r.stdout
    assert "flown verdict: SATISFIED" in r.stdout and "(airborne, from t = -" in r.stdout
    truth = airborne_clearance(sitl_in_target.truth, mission)
    assert truth.samples > 500 and truth.inside == 0, truth.inside_per_box
    assert truth.min_clearance > 0.05
    xy = truth.xy  # the truth really flew the transit: from the target to the start
    assert np.linalg.norm(xy[0] - [4.5, 4.5]) < 0.05 and np.min(np.linalg.norm(
        xy - [0.5, 0.5], axis=1)) < 0.1
    a = run_cli("analyze", str(log), "--json", cwd=ROOT)
    assert a.returncode == 0, a.stdout + a.stderr
    doc = json.loads(a.stdout)
    assert doc["ok"] and doc["flown"] and doc["completed"]
    assert doc["spec"]["checks"]["avoid_between"]["detail"].startswith("(airborne, from t = -")
    assert min(b["t_s"] for b in doc["spec"]["boxes"]) < 0  # clearance judged in the transit
    assert any(e["kind"] == "phase" and e["text"].startswith("transit")
               for e in doc["timeline"])
    md = run_cli("analyze", str(log), cwd=ROOT).stdout
    assert "phase land" in md and "mode OFFBOARD" in md  # the whole timeline is shown

    # the vehicle is now landed, disarmed, in LAND (where PX4 refuses to arm): fly again
    again = tmp_path / "b.mcap"
    r2 = fly(str(FRAMED), "--connect", sitl_in_target.url, "--log", str(again))
    assert r2.returncode == 0, r2.stdout + r2.stderr
    assert "mode LAND -> LOITER, a mode that allows arming" in r2.stdout
    assert "flown verdict: SATISFIED" in r2.stdout


def test_velocity_start_gets_a_lead_in_checked_on_the_truth(tmp_path):
    """A plan made with `plan --start` for a start with velocity, flown with `fly PLAN
    --start plan`: the truth passes the plan's start at (about) the plan's velocity."""
    start = "0.5,0.3,0.5,0.3"
    out = tmp_path / "plan"
    p = run_cli("plan", str(FRAMED), "--start", start, "--out", str(out), "--no-figures",
                cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr
    plan_file = str(out / "plan.json")
    refused = fly(plan_file, "--mission", str(FRAMED), "--sitl")
    assert refused.returncode == 2 and "x0" in refused.stderr  # not this mission's start
    s = Sitl(tmp_path, "0.5,0.5,0")
    try:
        log = tmp_path / "v.mcap"
        r = fly(plan_file, "--mission", str(FRAMED), "--start", "plan", "--connect", s.url,
                "--log", str(log))
    finally:
        s.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    flown = next(c for c in open_flight(log).checks if c.get("kind") == "flown")
    stretch = json.loads(open_flight(log).attachments["setpoints.json"])["stretch"]
    t = read_truth(s.truth)  # [t_s, n, e, vn, ve, armed]
    t0 = flown["t0_vehicle_s"]  # vehicle time of the plan's start (the SITL's clock)
    at = {k: float(np.interp(t0, t[:, 0], t[:, i])) for i, k in enumerate("n e vn ve".split(),
                                                                            start=1)}
    # paper-framed: x east, y north; the plan starts at (0.5, 0.5) with v = (0.3, 0.3)
    assert abs(at["e"] - 0.5) < 0.1 and abs(at["n"] - 0.5) < 0.1, at
    assert abs(at["ve"] - 0.3 / stretch) < 0.08 and abs(at["vn"] - 0.3 / stretch) < 0.08, at
    clear = airborne_clearance(s.truth, load_mission(FRAMED))
    assert clear.inside == 0 and clear.min_clearance > 0.05


# PX4's defaults for what preflight reads of the position loop and the tilt limit (robust
# flight builds its model from them); every other parameter answers 1.0
PX4_PARAMS = {"MPC_XY_P": 0.95, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4,
              "MPC_XY_VEL_D_ACC": 0.2, "MC_ROLL_P": 6.5, "MPC_TILTMAX_AIR": 45.0}


class RefusingVehicle:
    """A pymavlink vehicle on UDP: heartbeats (PX4, in LAND), positions at rest in the
    target, limits, mode switches accepted, and every arm refused (TEMPORARILY_REJECTED
    and a STATUSTEXT naming the reason), as PX4 does when it will not arm."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                               source_component=1, dialect="common")
        self.mode = protocol.PX4_MODES.custom_mode("LAND")
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.t0 = time.monotonic()

    def __enter__(self) -> RefusingVehicle:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(5)
        self.conn.close()

    def _run(self) -> None:
        mav = self.conn.mav
        while not self.stop.is_set():
            boot_ms = int((time.monotonic() - self.t0) * 1000)
            mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                               mavutil.mavlink.MAV_AUTOPILOT_PX4,
                               mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.mode,
                               mavutil.mavlink.MAV_STATE_STANDBY)
            mav.local_position_ned_send(boot_ms, 4.5, 4.5, 0.0, 0.0, 0.0, 0.0)
            while (msg := self.conn.recv_match(blocking=False)) is not None:
                self._answer(msg)
            time.sleep(0.025)  # 40 Hz positions: the ground needs >= 20 Hz to stream

    def _answer(self, msg) -> None:
        mav, kind = self.conn.mav, msg.get_type()
        if kind == "PARAM_REQUEST_READ":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            mav.param_value_send(name.encode(), PX4_PARAMS.get(name, 1.0),
                                 mavutil.mavlink.MAV_PARAM_TYPE_REAL32, 2, 0)
        elif kind == "COMMAND_LONG":
            result = mavutil.mavlink.MAV_RESULT_ACCEPTED
            if msg.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 1:
                result = mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                mav.statustext_send(mavutil.mavlink.MAV_SEVERITY_CRITICAL,
                                    b"Arming denied: test vehicle never arms")
            elif msg.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE:
                self.mode = (int(msg.param2) << 16) | (int(msg.param3) << 24)
            mav.command_ack_send(msg.command, result)


def test_a_vehicle_that_refuses_to_arm_is_not_flown(tmp_path):
    """exit 1, "not flown: <reason>", no verdict, `"flown": false`; analyze says the same
    with exit 1. The vehicle rests in the target: nothing may call that satisfied."""
    port = free_udp_port()
    log = tmp_path / "n.mcap"
    with RefusingVehicle(port):
        r = run_cli("fly", str(FRAMED), "--connect", f"udpin:127.0.0.1:{port}", "--speed",
                    "1", "--log", str(log), "--json", cwd=ROOT, timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr
    doc = json.loads(r.stdout[r.stdout.index("{"):])
    assert doc["flown"] is False and doc["ok"] is False and doc["verdict"] is None
    assert doc["sent_setpoints"] == 0 and "refused to arm" in doc["reason"]
    with RefusingVehicle(port):
        text = run_cli("fly", str(FRAMED), "--connect", f"udpin:127.0.0.1:{port}", "--speed",
                       "1", "--log", str(log), cwd=ROOT, timeout=60)
    assert text.returncode == 1
    assert "not flown: vehicle refused to arm" in text.stdout
    assert "SATISFIED" not in text.stdout and "setpoints sent at" not in text.stdout
    assert "mode LAND -> LOITER" in text.stdout
    a = run_cli("analyze", str(log), cwd=ROOT)
    assert a.returncode == 1, a.stdout + a.stderr
    assert a.stdout.startswith("not flown: vehicle refused to arm")
    assert "HELD" not in a.stdout and "SATISFIED" not in a.stdout


def test_verify_takes_the_start_a_plan_was_made_for(tmp_path):
    """A plan made with `plan --start` fails `verify` against its mission (exit 2, x0)
    unless --start says which start is meant: the same state, or 'plan'."""
    out = tmp_path / "p"
    assert run_cli("plan", str(FRAMED), "--start", "0.5,0.2,0.5,0.0", "--out", str(out),
                   "--no-figures", cwd=ROOT).returncode == 0
    plan = str(out / "plan.json")
    plain = run_cli("verify", plan, "--mission", str(FRAMED), cwd=ROOT)
    assert plain.returncode == 2 and "x0" in plain.stderr
    for start in ("0.5,0.2,0.5,0.0", "plan"):
        r = run_cli("verify", plan, "--mission", str(FRAMED), "--start", start, cwd=ROOT)
        assert r.returncode == 0 and "VERIFIED" in r.stdout, r.stdout + r.stderr
    other = run_cli("verify", plan, "--mission", str(FRAMED), "--start", "0.5,0,0.5,0",
                    cwd=ROOT)
    assert other.returncode == 2 and len(other.stderr.strip().splitlines()) == 1
    assert "--start: expected the start" in other.stderr
    boxed = run_cli("verify", plan, "--mission", str(FRAMED), "--start", "1.5,0,1.5,0",
                    cwd=ROOT)
    assert boxed.returncode == 2


INSIDE = "\n[[unsafe]]\nx = [3.8, 5.0]\ny = [3.8, 5.0]\n"  # box 4 covers the target
WALLED = ("\n[[unsafe]]\nx = [3.0, 3.4]\ny = [3.6, 5.0]\n\n[[unsafe]]\nx = [3.6, 5.0]\n"
          "y = [3.0, 3.4]\n\n[[unsafe]]\nx = [3.0, 3.7]\ny = [3.0, 3.7]\n")  # 4-6 wall it off


@pytest.mark.parametrize("boxes, reason", [
    (INSIDE, "infeasible: target inside box 4"),
    (WALLED, "infeasible: target not reachable: enclosed by boxes 3, 4, 5, 6"),
], ids=["inside", "walled"])
def test_impossible_missions_are_answered_with_the_reason(tmp_path, boxes, reason):
    """`plan` (exit 1, not found) and `fly` (exit 2, before any vehicle is touched) name
    the geometric reason at once instead of searching until the time limit."""
    mission = tmp_path / "m.toml"
    mission.write_text((MISSIONS / "paper.toml").read_text() + boxes)
    t0 = time.monotonic()
    p = run_cli("plan", str(mission), "--out", str(tmp_path / "o"), "--no-figures", cwd=ROOT)
    assert p.returncode == 1 and reason in p.stdout, p.stdout + p.stderr
    f = run_cli("fly", str(mission), "--sitl", "--speed", "10", "--log",
                str(tmp_path / "f.mcap"), cwd=ROOT)
    assert f.returncode == 2 and reason in f.stderr and "sitl: started" not in f.stdout
    assert len(f.stderr.strip().splitlines()) == 1
    assert time.monotonic() - t0 < 30  # both answers together, not a planner time-out
    assert not (tmp_path / "o" / "plan.json").exists()
