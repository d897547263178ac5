"""`ras-mav fly` end to end against the real SITL (subprocess or in-process) on 127.0.0.1.

Speed factor 10 keeps each flight to a few seconds of wall time. The fly command is run
through its own module (`ras_mav.cli.fly`) in a child process, exactly as a user runs it.
"""

from __future__ import annotations

import base64
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from ras_mav.record import open_flight, schemas
from tests.conftest import ROOT

_RUNNER = textwrap.dedent("""
    import argparse, sys
    from ras_mav.cli import fly
    from ras_mav.errors import RasMavError
    p = argparse.ArgumentParser(prog="ras-mav")
    fly.add_parser(p.add_subparsers())
    a = p.parse_args(["fly", *sys.argv[1:]])
    try:
        sys.exit(a.run(a))
    except RasMavError as exc:
        print(f"ras-mav fly: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_status)
""")


def fly_cmd(*args: str) -> list[str]:
    return [sys.executable, "-c", _RUNNER, *args]


def run_fly(*args: str, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run(fly_cmd(*args), capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def _mission(tmp_path, extra: str, name: str = "m.toml"):
    text = (ROOT / "missions" / "paper.toml").read_text().replace("margin = 0.0", "margin = 0.1")
    path = tmp_path / name
    path.write_text(text + "\n" + textwrap.dedent(extra))
    return path


def _paper_with_margin(tmp_path, extra: str = "", name: str = "paperm.toml"):
    """The paper's mission planned with 0.1 clearance: a flown track deviates by centimetres,
    and at margin 0 the paper's plans pass 1 cm from a box (the flown avoid check is exact)."""
    text = (ROOT / "missions" / "paper.toml").read_text().replace("margin = 0.0", "margin = 0.1")
    path = tmp_path / name
    path.write_text(text + "\n" + textwrap.dedent(extra))
    return path


def test_fly_sitl_paper_mission(tmp_path):
    """fly --sitl --speed 10: exit 0, an MCAP whose raw frames re-parse into the decoded ones."""
    log_path = tmp_path / "f.mcap"
    r = run_fly(str(_paper_with_margin(tmp_path)), "--sitl", "--speed", "10", "--log",
                str(log_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "flown verdict: SATISFIED" in r.stdout
    with open(log_path, "rb") as fh:  # the mcap library's own reader
        summary = make_reader(fh).get_summary()
        assert summary is not None and summary.statistics.message_count > 1000
    log = open_flight(log_path)
    assert not log.truncated
    decoded = {(f.direction, f.index): f for f in log.frames}
    by_topic = {}
    for topic, rows in log.messages.items():
        if topic.startswith("/mavlink/rx/") or topic.startswith("/mavlink/tx/"):
            direction = topic.split("/")[2]
            for m in rows:
                by_topic[(direction, m.data["index"])] = m.data
    parser = mavlink2.MAVLink(None, 0, 0)
    n = 0
    for f in log.frames:
        assert f.crc_ok
        msg = parser.parse_char(f.raw)
        assert msg is not None and msg.get_type() == f.name
        fields = msg.to_dict()
        fields.pop("mavpackettype")
        logged = by_topic[(f.direction, f.index)]
        for k, v in fields.items():
            if isinstance(v, float) and v != v:
                assert logged[k] is None
            else:
                assert logged[k] == pytest.approx(v), (f.name, k)
        n += 1
    assert n == len(decoded) and n > 500
    assert {f.name for f in log.frames if f.direction == "tx"} >= {
        "HEARTBEAT", "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"}
    # each setpoint as sent is tied to its tx frame
    tx = {f.index: f for f in log.frames if f.direction == "tx"}
    sp = log.setpoints
    assert len(sp.t_s) > 400
    for k in range(0, len(sp.t_s), 37):
        frame = tx[int(sp.tx_index[k])]
        assert frame.name == "SET_POSITION_TARGET_LOCAL_NED"
        assert frame.t_mono_ns == sp.t_mono_ns[k]
    flown = [c for c in log.checks if c["kind"] == "flown"]
    assert flown and flown[0]["ok"]
    assert log.plan is not None and log.mission_text and "margin = 0.1" in log.mission_text
    assert log.metadata["run"]["endpoint"].startswith("udpin:")
    assert any(p == "land" for _, p, _ in log.phases)
    assert len(log.topic(schemas.FIELD)[0]["entities"]) == 5
    assert any(entry["name"] == "vehicle" for entry in log.logs)  # STATUSTEXT kept
    # one flown verdict: `ras-mav analyze` on this log says what the log's flown check says
    a = subprocess.run([sys.executable, "-m", "ras_mav", "analyze", str(log_path), "--json"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert a.returncode == 0, a.stderr
    spec = json.loads(a.stdout)["spec"]
    assert spec["ok"] == flown[0]["ok"] and spec["required"] == flown[0]["required"]
    assert spec["checks"] == flown[0]["checks"]
    for key in ("samples", "t0_vehicle_s", "end_vehicle_s", "step_s", "min_clearance"):
        assert spec[key] == pytest.approx(flown[0][key]), key


def test_fly_sitl_with_wind_closes_the_loop(tmp_path):
    """a moderate wind: the feedback still satisfies the spec, or the flight aborts and says why."""
    mission = _paper_with_margin(tmp_path, """
        [flight.disturbances]
        wind_ne_mps2 = [0.15, -0.1]
        seed = 3
    """, "windy.toml")
    log_path = tmp_path / "w.mcap"
    r = run_fly(str(mission), "--sitl", "--speed", "10", "--log", str(log_path))
    assert r.returncode in (0, 1), r.stderr
    log = open_flight(log_path)
    if r.returncode == 0:
        assert "SATISFIED" in r.stdout
    else:
        assert "abort:" in r.stdout or "fails the spec" in r.stdout
    assert not log.truncated and log.frames


def test_connect_to_a_separately_started_sitl(tmp_path):
    """--connect udpin:... against `python -m sim`, with an explicit frame in the mission."""
    port = _free_port()
    mission = _mission(tmp_path, """
        [frame]
        m_per_unit = 1.0
        origin_ned_m = [0.0, 0.0]
        alt_m = 2.0
    """, "framed.toml")
    sim = subprocess.Popen([sys.executable, "-m", "sim", "--speed", "10", "--listen", "0",
                            "--target", f"127.0.0.1:{port}", "--start", "0.5,0.5,0"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                           cwd=ROOT, start_new_session=True)
    try:
        assert sim.stdout.readline().startswith("sitl: ready")
        log_path = tmp_path / "c.mcap"
        r = run_fly(str(mission), "--connect", f"udpin:127.0.0.1:{port}", "--speed", "10",
                    "--log", str(log_path))
        assert r.returncode == 0, r.stdout + r.stderr
        assert open_flight(log_path).checks[-1]["ok"]
    finally:
        os.killpg(sim.pid, signal.SIGTERM)
        sim.wait(10)


def test_sigkill_mid_flight_leaves_a_readable_log(tmp_path):
    """SIGKILL during the stream: the log reads back to within a second of the kill."""
    log_path = tmp_path / "k.mcap"
    proc = subprocess.Popen(fly_cmd("missions/paper.toml", "--sitl", "--speed", "2", "--log",
                                    str(log_path)), stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, cwd=ROOT,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        for line in proc.stdout:
            if line.startswith("vehicle limits") or time.monotonic() > deadline:
                break
        time.sleep(4.0)  # into takeoff / goto / stream
        killed = time.monotonic_ns()
        os.killpg(proc.pid, signal.SIGKILL)  # the fly process and its SITL child
    finally:
        proc.wait(10)
    log = open_flight(log_path)
    assert log.truncated and log.frames
    last = max(f.t_mono_ns for f in log.frames)
    assert (killed - last) / 1e9 < 1.0
    assert log.plan is not None and log.mission_text


def test_unreachable_endpoint_is_one_line_and_a_complete_log(tmp_path):
    mission = _mission(tmp_path, """
        [frame]
        m_per_unit = 1.0
        origin_ned_m = [0.0, 0.0]
        alt_m = 2.0
    """, "framed.toml")
    log_path = tmp_path / "u.mcap"
    r = run_fly(str(mission), "--connect", f"udpout:127.0.0.1:{_free_port()}", "--timeout",
                "1", "--log", str(log_path))
    assert r.returncode == 1  # no vehicle: the flight failed, the input was fine
    assert len(r.stderr.strip().splitlines()) == 1 and "no heartbeat" in r.stderr
    log = open_flight(log_path)
    assert not log.truncated and log.mission_text


def test_bad_inputs_are_one_line_exit_2(tmp_path):
    """connect without a frame, a plan for another mission, a bad speed: one line, exit 2."""
    other = tmp_path / "maze_plan.json"
    plan_path = tmp_path / "p.json"
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(f"""
        from ras_mav.mission import load_mission
        from ras_mav.planning import solve_mission
        plan = solve_mission(load_mission("missions/paper.toml")).plan
        plan.write({str(plan_path)!r})
        plan.mission = "maze"
        plan.write({str(other)!r})
    """)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    cases = [
        ("missions/paper.toml", "--connect", "udpin:127.0.0.1:14999"),
        (str(other), "--mission", "missions/paper.toml", "--sitl"),
        (str(plan_path), "--sitl"),
        ("missions/paper.toml", "--sitl", "--speed", "-1"),
        ("missions/nope.toml", "--sitl"),
    ]
    for args in cases:
        r = run_fly(*args, "--log", str(tmp_path / "x.mcap"))
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, args
    assert not (tmp_path / "x.mcap").exists()


def test_vehicle_refusing_offboard_and_silent_link(tmp_path):
    """in-process SITL: a vehicle that drops offboard mid-stream, then one that goes silent."""
    from ras_mav.executive import fly
    from ras_mav.link.transport import open_link
    from ras_mav.mission import load_mission
    from ras_mav.planning import solve_mission
    from ras_mav.record import Recorder
    from sim import SitlConfig, SitlServer

    mission = load_mission(ROOT / "missions" / "paper.toml")
    plan = solve_mission(mission).plan
    for case in ("mode", "silent"):
        port = _free_port()
        cfg = SitlConfig(speed=10.0, listen_port=0, targets=[("127.0.0.1", port)],
                         start_ned_m=(0.5, 0.5, 0.0))
        server = SitlServer(cfg).start()
        log_path = tmp_path / f"{case}.mcap"
        rec = Recorder(log_path).start()
        link = open_link(f"udpin:127.0.0.1:{port}", tap=rec.frame)
        lines: list[str] = []

        def progress(line: str, server=server, case=case, lines=lines) -> None:
            lines.append(line)
            if line.startswith("[ stream]") and server.running:
                if case == "silent":
                    server.stop()
                else:  # an operator takes over: the mode changes to POSCTL
                    server.operator_mode("POSCTL")

        try:
            result = fly(mission, plan, link, rec, speed=10.0, progress=progress)
        finally:
            link.close()
            rec.close()
            server.stop()
        assert not result.ok and not result.completed
        want = "left OFFBOARD" if case == "mode" else "link lost"
        assert want in result.reason and "\n" not in result.reason, result.reason
        log = open_flight(log_path)
        assert not log.truncated and any("abort" in e["message"] for e in log.logs)


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_raw_frames_are_base64_of_wire_bytes(tmp_path):
    """the /mavlink/tx raw field is exactly the packed bytes (base64)."""
    from ras_mav.link.heartbeat import send_heartbeat
    from ras_mav.link.transport import open_link
    from ras_mav.record import Recorder

    port = _free_port()
    path = tmp_path / "t.mcap"
    with Recorder(path) as rec:
        link = open_link(f"udpout:127.0.0.1:{port}", tap=rec.frame)
        sent = send_heartbeat(link)
        link.close()
    log = open_flight(path)
    raw = log.topic(schemas.MAVLINK_TX)[0]["raw_b64"]
    assert base64.b64decode(raw) == sent.raw and sent.raw[0] == 0xFD  # MAVLink 2 magic
