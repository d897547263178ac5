"""The right vehicle: a second autopilot (system 42, a small pymavlink process) on the link.

Real UDP on 127.0.0.1: system 42 heartbeats to the ground's port before the vehicle (the
SITL, system 1) starts. `fly --connect` refuses in one line naming both (exit 2); with
`--target-system 1` the flight completes while system 42 keeps sending another mode,
armed, a position 100 m away, STATUSTEXT and a DENIED COMMAND_ACK to every arm, and none
of it reaches the ground's view; every one of its frames is counted in the log.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from ras_mav.record import open_flight
from ras_mav.sitl_process import free_udp_port
from tests.conftest import ROOT, run_cli
from tests.test_fly import _mission, run_fly

FOREIGN_TEXT = "system 42 says hello"

# System 42: an armed PX4 quadrotor in POSCTL at N 100 E 100, 40 Hz, to udpout:127.0.0.1:PORT.
_FOREIGN = textwrap.dedent("""
    import sys, time
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as m
    port, sysid = int(sys.argv[1]), int(sys.argv[2])
    north_m = float(sys.argv[4]) if len(sys.argv) > 4 else 100.0
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                   source_component=1, dialect="common")
    mav = m.MAVLink(c, sysid, 1)
    posctl = 3 << 16
    flags = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
    t0 = time.monotonic()
    k = 0
    while True:
        t_ms = int((time.monotonic() - t0) * 1000) + 500_000
        mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, flags, posctl,
                           m.MAV_STATE_ACTIVE)
        mav.local_position_ned_send(t_ms, north_m, 100.0, -50.0, 3.0, 3.0, 0.0)
        mav.extended_sys_state_send(0, m.MAV_LANDED_STATE_IN_AIR)
        mav.command_ack_send(m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_DENIED, 0, 0, 245, 191)
        if k % 10 == 0:
            mav.statustext_send(m.MAV_SEVERITY_CRITICAL, b"%s" % sys.argv[3].encode())
        if k == 0:
            print("foreign: sending", flush=True)
        k += 1
        time.sleep(0.025)
""")


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=ROOT, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    proc.wait(10)


@pytest.fixture()
def two_vehicles():
    """(port, sitl process): system 42 sending to the ground's port, then the SITL (system 1)."""
    port = free_udp_port()
    foreign = _start([sys.executable, "-c", _FOREIGN, str(port), "42", FOREIGN_TEXT])
    sim = None
    try:
        assert foreign.stdout.readline().startswith("foreign: sending")
        sim = _start([sys.executable, "-m", "sim", "--speed", "10", "--listen", "0",
                      "--target", f"127.0.0.1:{port}", "--start", "0.5,0.5,0"])
        assert sim.stdout.readline().startswith("sitl: ready")
        yield port, sim
    finally:
        if sim is not None:
            _stop(sim)
        _stop(foreign)


def _framed(tmp_path):
    return _mission(tmp_path, """
        [frame]
        m_per_unit = 1.0
        origin_ned_m = [0.0, 0.0]
        alt_m = 2.0
    """, "framed.toml")


def test_two_autopilots_refused_then_target_system_flies(tmp_path, two_vehicles):
    port, _ = two_vehicles
    mission = _framed(tmp_path)
    url = f"udpin:127.0.0.1:{port}"

    refused = tmp_path / "refused.mcap"
    r = run_fly(str(mission), "--connect", url, "--speed", "10", "--log", str(refused))
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in r.stderr
    assert "systems 1, 42" in err[0] and "--target-system" in err[0], err
    sent = {f.name for f in open_flight(refused).frames if f.direction == "tx"}
    assert sent <= {"HEARTBEAT"}, sent  # nothing was commanded to anybody

    missing = tmp_path / "missing.mcap"
    r = run_fly(str(mission), "--connect", url, "--speed", "10", "--timeout", "1",
                "--target-system", "7", "--log", str(missing))
    assert r.returncode == 2 and "no heartbeat from target system 7" in r.stderr
    assert "heard systems 1, 42" in r.stderr

    log_path = tmp_path / "t.mcap"
    r = run_fly(str(mission), "--connect", url, "--speed", "10", "--target-system", "1",
                "--json", "--log", str(log_path))
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout[r.stdout.index("{"):])
    assert out["ok"] and out["foreign_frames"]["42"] > 100

    log = open_flight(log_path)
    from42 = [f for f in log.frames if f.direction == "rx" and f.sysid == 42 and f.crc_ok]
    assert {f.name for f in from42} >= {"HEARTBEAT", "LOCAL_POSITION_NED", "STATUSTEXT",
                                        "COMMAND_ACK"}
    lock = log.metadata["lock"]
    assert lock["vehicle_sysid"] == "1" and lock["target_system"] == "1"
    assert lock["candidates"] == "1,42"
    # the flight counts until it ends, the log holds every frame until the link closes
    assert 100 < int(lock["foreign_frames"]) <= out["foreign_frames"]["42"] <= len(from42)
    assert lock["foreign_by_system"] == f"42:{lock['foreign_frames']}"
    # the ground's view: positions, modes, arming, STATUSTEXT, ACKs are system 1's alone
    st = log.states
    assert len(st.t_s) > 100 and float(np.abs(st.pos_ned_m[:, :2]).max()) < 10.0
    assert "POSCTL" not in set(st.mode)
    vehicle_text = [str(m.get("message")) for m in log.logs if m.get("name") == "vehicle"]
    assert not any(FOREIGN_TEXT in t for t in vehicle_text)
    assert any("ignoring system 42" in str(m.get("message")) for m in log.logs)
    assert log.checks[-1]["ok"]

    a = run_cli("analyze", str(log_path), "--json", cwd=ROOT)
    assert a.returncode == 0, a.stderr
    link = json.loads(a.stdout)["link"]
    assert link["vehicle_sysid"] == 1 and link["foreign_by_system"] == {"42": len(from42)}
    events = json.loads(a.stdout)["timeline"]
    assert not any(e["kind"] == "mode" and e["text"] == "POSCTL" for e in events)
    _replay_locks_too(url, log_path, tmp_path)


def _replay_locks_too(url: str, log_path, tmp_path) -> None:
    """`replay --to` locks as fly does, and refuses a vehicle its frames do not address."""
    r = run_cli("replay", str(log_path), "--to", url, "--log", str(tmp_path / "r0.mcap"),
                cwd=ROOT, timeout=60)
    assert r.returncode == 2 and "systems 1, 42" in r.stderr, r.stdout + r.stderr
    r = run_cli("replay", str(log_path), "--to", url, "--target-system", "42", "--log",
                str(tmp_path / "r42.mcap"), cwd=ROOT, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "the vehicle is system 42" in r.stderr and "addresses system 1" in r.stderr
    new = tmp_path / "r1.mcap"
    r = run_cli("replay", str(log_path), "--to", url, "--target-system", "1", "--speed", "2",
                "--log", str(new), "--json", cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    again = open_flight(new)
    assert again.metadata["lock"]["vehicle_sysid"] == "1"
    assert int(again.metadata["lock"]["foreign_frames"]) > 50
    assert float(np.abs(again.states.pos_ned_m[:, :2]).max()) < 10.0


def test_another_systems_chatter_does_not_keep_a_lost_vehicle_alive():
    """Telemetry over real UDP: system 1 (a second copy of the pymavlink script, at N 1 m)
    is locked, then dies while system 42 keeps sending. The vehicle's silence grows (what
    the watchdog's link-lost check reads) although the link itself never goes quiet, and
    the position stays system 1's."""
    from ras_mav.link.telemetry import Telemetry
    from ras_mav.link.transport import open_link

    port = free_udp_port()
    link = open_link(f"udpin:127.0.0.1:{port}")
    foreign = _start([sys.executable, "-c", _FOREIGN, str(port), "42", FOREIGN_TEXT])
    vehicle = _start([sys.executable, "-c", _FOREIGN, str(port), "1", "vehicle", "1.0"])
    tel = Telemetry(link, target_system=1)
    try:
        assert tel.wait_heartbeat(10.0).sysid == 1
        assert tel.wait(lambda t: t.state is not None, 5.0)
        assert tel.silent_for_s() < 0.5
        _stop(vehicle)
        time.sleep(1.0)
        assert tel.silent_for_s() > 0.9 and link.silent_for_s() < 0.3
        assert tel.state is not None and tel.state.pos_ned_m[0] == 1.0
        assert tel.lock.foreign()[42] > 10
    finally:
        tel.close()
        link.close()
        _stop(vehicle)
        _stop(foreign)


def _frame(sysid: int, name: str = "HEARTBEAT", gcs: bool = False, t_ns: int = 0):
    from pymavlink.dialects.v20 import common as m

    from ras_mav.link.transport import MavFrame

    if name == "HEARTBEAT":
        kind = (m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID) if gcs else \
            (m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4)
        msg = m.MAVLink_heartbeat_message(*kind, 0, 0, m.MAV_STATE_ACTIVE, 3)
    else:
        msg = m.MAVLink_local_position_ned_message(0, 100.0, 0, 0, 0, 0, 0)
    raw = bytes(msg.pack(m.MAVLink(None, sysid, 1)))
    return MavFrame(t_ns, "rx", raw, sysid, 1, 0, msg.get_msgId(), name, False, True, 0, msg)


def test_the_lock_decision():
    """Candidates are autopilots only; several refuse naming each; a target picks one;
    every frame of another system is counted, before the lock and after."""
    from ras_mav.errors import LinkError
    from ras_mav.link.lock import VehicleLock, VehiclesError

    lock = VehicleLock()
    assert not lock.observe(_frame(255, gcs=True)) and not lock.ready
    lock.observe(_frame(42, t_ns=5))
    lock.observe(_frame(1, t_ns=9))
    assert lock.ready and lock.first_candidate_mono_ns == 5
    with pytest.raises(VehiclesError, match=r"systems 1, 42\); choose one with --target"):
        lock.decide("udpin:x:1")

    lock = VehicleLock(target_system=1)
    assert not lock.observe(_frame(42)) and not lock.ready
    with pytest.raises(LinkError, match="no heartbeat from target system 1 .heard systems 42"):
        lock.decide("u")
    assert lock.observe(_frame(1)) and lock.ready and lock.decide("u").sysid == 1
    assert not lock.observe(_frame(42, "LOCAL_POSITION_NED"))
    assert lock.observe(_frame(1, "LOCAL_POSITION_NED"))
    assert lock.foreign() == {42: 2}
    s = lock.summary()
    assert s["vehicle_sysid"] == "1" and s["foreign_frames"] == "2" and s["candidates"] == "1,42"

    lock = VehicleLock()
    lock.observe(_frame(7))
    assert lock.decide("u").sysid == 7  # the only autopilot
