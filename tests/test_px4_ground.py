"""The ground against PX4's defaults (issue 15, ground side), through the real SITL over UDP:
stream rates asked for and checked, the takeoff floor, the stream-loss failsafe, the
offboard limits, PX4's bytewise integer parameters, the GCS heartbeat."""

import math
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT

from ras_mav.clock import WALL
from ras_mav.flight import preflight
from ras_mav.flight.topics import FlightTopics
from ras_mav.link import _protocol as protocol
from ras_mav.link.heartbeat import send_heartbeat
from ras_mav.link.params import Params, decode, encode
from ras_mav.link.telemetry import Telemetry
from ras_mav.link.transport import open_link
from ras_mav.mission import load_mission
from ras_mav.record.reader import open_flight
from ras_mav.record.writer import Recorder
from ras_mav.relay import Faults, Relay
from ras_mav.setpoints import VehicleLimits
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port
from sim import SitlConfig, SitlServer

MISSION = ROOT / "missions" / "paper-framed.toml"


def _fly(*args: str, timeout_s: float = 150) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ras_mav", "fly", str(MISSION), *args],
                          capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)


def _normal_link_sitl(up: Faults, speed: float):
    """A PX4-default SITL whose only ground link is a normal-mode one (PX4's radio table:
    LOCAL_POSITION_NED at 1 Hz), through a relay; returns (relay, sitl, ground port)."""
    gcs = free_udp_port()
    relay = Relay(("127.0.0.1", gcs), up=up, seed=1).start()
    opts = SitlOptions.for_mission(load_mission(MISSION), speed)  # under the mission's start
    sitl = SitlProcess(opts, free_udp_port(),  # the onboard-mode target: nobody listens
                       extra_args=("--gcs-target", f"127.0.0.1:{relay.vehicle_port}")).start()
    return relay, sitl, gcs


def _parse(raw: bytes):
    return protocol.MAVLINK.MAVLink(None).parse_char(raw)


def test_normal_link_rates_raised_takeoff_floor_lowered_failsafe_held_and_restored(tmp_path):
    relay, sitl, gcs = _normal_link_sitl(Faults(), speed=5)
    log = tmp_path / "f.mcap"
    try:
        r = _fly("--connect", f"udpin:127.0.0.1:{gcs}", "--speed", "5", "--log", str(log),
                 "--failsafe-hold")
    finally:
        sitl.stop()
        relay.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    flight = open_flight(log)
    sent = [_parse(f.raw) for f in flight.frames if f.direction == "tx"
            and f.name == "COMMAND_LONG"]
    by_id = {int(m.param1): m.param2 for m in sent
             if m.command == protocol.CMD_SET_MESSAGE_INTERVAL}
    assert by_id[protocol.MSG_LOCAL_POSITION_NED] == pytest.approx(1e6 / 30)
    assert protocol.MSG_EXTENDED_SYS_STATE in by_id
    assert "preflight: LOCAL_POSITION_NED at 30 Hz (asked 30 Hz)" in r.stdout
    # PX4's floor (2.5 m) lowered to the mission's 2 m and put back, as the SITL saw it
    params = [ln.split("param ", 1)[1] for _, ln in sitl.lines if " param " in ln]
    assert params == ["MIS_TAKEOFF_ALT=2", "COM_OBL_RC_ACT=5", "COM_OBL_RC_ACT=0",
                      "MIS_TAKEOFF_ALT=2.5"], params
    assert "MIS_TAKEOFF_ALT set to 2 m for this flight" in r.stdout
    assert "COM_OBL_RC_ACT set to 5 (Hold)" in r.stdout
    assert "MIS_TAKEOFF_ALT restored to 2.5" in r.stdout
    assert flight.checks[-1]["ok"]


def test_rate_that_stays_at_one_hz_is_refused_in_one_line(tmp_path):
    """Every ground -> vehicle datagram lost: the ask never lands, LOCAL_POSITION_NED stays
    at the normal link's 1 Hz, and the flight ends in preflight before any setpoint."""
    relay, sitl, gcs = _normal_link_sitl(Faults(loss=1.0), speed=4)
    log = tmp_path / "r.mcap"
    try:
        r = _fly("--connect", f"udpin:127.0.0.1:{gcs}", "--speed", "4", "--log", str(log))
    finally:
        sitl.stop()
        relay.stop()
    assert r.returncode == 1, r.stdout + r.stderr
    assert "preflight: LOCAL_POSITION_NED arrives at 1.0 Hz after asking for 30 Hz (need " \
           ">= 20 Hz to stream setpoints)" in r.stdout
    assert "Traceback" not in r.stderr
    tx = [f.name for f in open_flight(log).frames if f.direction == "tx"]
    assert "SET_POSITION_TARGET_LOCAL_NED" not in tx
    assert "armed" not in sitl.events()


@pytest.fixture
def px4_link(tmp_path):
    port = free_udp_port()
    cfg = SitlConfig(listen_port=0, targets=[("127.0.0.1", port)], speed=4.0, vehicle="px4",
                     takeoff_floor=True, link_rates="px4")
    with SitlServer(cfg) as srv:
        link = open_link(f"udpin:127.0.0.1:{port}")
        tel = Telemetry(link)
        rec = Recorder(tmp_path / "p.mcap").start()
        lines: list[str] = []
        try:
            ident = tel.wait_heartbeat(5.0)
            yield srv, Params(link, ident.sysid, ident.compid), FlightTopics(
                rec, WALL, lines.append), lines
        finally:
            rec.close()
            tel.close()
            link.close()


def test_stream_loss_failsafe_warned_and_held(px4_link):
    srv, params, topics, lines = px4_link
    guard = preflight.ParamGuard(params)
    preflight.stream_loss_failsafe(params, False, guard, topics)
    assert "COM_OBL_RC_ACT = 0 (Position) (without RC PX4 falls back to Return)" in lines[-1]
    assert "--failsafe-hold" in lines[-1] and not guard.changed
    preflight.stream_loss_failsafe(params, True, guard, topics)
    assert params.read("COM_OBL_RC_ACT").value == 5
    guard.restore(topics)
    assert params.read("COM_OBL_RC_ACT").value == 0
    assert lines[-1] == "COM_OBL_RC_ACT restored to 0"
    params.set("COM_OBL_RC_ACT", 4, protocol.PARAM_TYPE_REAL32)
    preflight.stream_loss_failsafe(params, False, guard, topics)
    assert lines[-1] == "preflight: stream-loss failsafe COM_OBL_RC_ACT = 4 (Land)"


def test_offboard_limits_are_norm_speed_and_tilt_acceleration(px4_link):
    srv, params, topics, lines = px4_link
    wide = VehicleLimits(20.0, 20.0)
    got = preflight.offboard_limits(params, wide, topics)
    assert got.accel_max_mps2 == pytest.approx(9.80665 / math.sqrt(2), rel=1e-3)  # 45°
    assert got.speed_max_mps == pytest.approx(12 / math.sqrt(2), rel=1e-4)
    assert params.set("MPC_TILTMAX_AIR", 20.0, protocol.PARAM_TYPE_REAL32).value == 20
    params.set("MPC_XY_VEL_MAX", 1.0, protocol.PARAM_TYPE_REAL32)
    got = preflight.offboard_limits(params, VehicleLimits(2.0, 1.0), topics)
    tilt = 9.80665 * math.tan(math.radians(20)) / math.sqrt(2)  # 2.52 per axis: envelope binds
    assert got.accel_max_mps2 == 2.0
    got = preflight.offboard_limits(params, wide, topics)
    assert got.accel_max_mps2 == pytest.approx(tilt, rel=1e-3)
    assert got.speed_max_mps == pytest.approx(1 / math.sqrt(2), rel=1e-4)
    assert "(g tan 20°) as norms" in lines[-1]


def test_takeoff_floor_kept_when_not_lowerable(px4_link):
    """A mission alt_m below the parameter's range: the floor stays, the takeoff climbs to it
    and says the go-to-start leg brings the vehicle down to alt_m."""
    srv, params, topics, lines = px4_link
    guard = preflight.ParamGuard(params)
    assert preflight.takeoff_height(params, 3.0, guard, topics) == 3.0  # above the floor
    got = preflight.takeoff_height(params, -1.0, guard, topics)  # refused by the vehicle
    assert got == pytest.approx(2.5) and not guard.changed
    assert "was not lowered: taking off to 2.5 m" in lines[-1]


def test_px4_integer_params_are_bytewise():
    wire = struct.unpack("<f", struct.pack("<i", 5))[0]  # what PX4 sends for INT32 5
    assert decode(wire, protocol.PARAM_TYPE_INT32) == 5
    assert encode(5, protocol.PARAM_TYPE_INT32) == wire
    assert decode(2.5, protocol.PARAM_TYPE_REAL32) == 2.5


def test_as_gcs_heartbeat_type():
    port = free_udp_port()
    with open_link(f"udpin:127.0.0.1:{port}") as link:
        assert send_heartbeat(link, as_gcs=True).msg.type == protocol.MAV_TYPE_GCS
        assert send_heartbeat(link).msg.type == protocol.MAV_TYPE_ONBOARD_CONTROLLER


def test_heights_are_from_home_position(tmp_path):
    """A PX4 whose home is not at the local origin (home z -0.5 m): the ground's states and
    setpoints are heights from home; the vehicle here is a raw pymavlink peer over UDP."""
    from pymavlink import mavutil

    from ras_mav.link.action import Action
    from ras_mav.link.offboard import Offboard

    port = free_udp_port()
    with open_link(f"udpin:127.0.0.1:{port}") as link:
        tel = Telemetry(link)
        peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                          source_component=1, dialect="common")
        try:
            peer.mav.heartbeat_send(protocol.MAVLINK.MAV_TYPE_QUADROTOR,
                                    protocol.MAV_AUTOPILOT_PX4, 0, 0, 0)
            tel.wait_heartbeat(3.0)
            peer.mav.home_position_send(473977420, 85455940, 488000, 1.0, 2.0, -0.5,
                                        [1, 0, 0, 0], 0, 0, 0)
            assert tel.wait(lambda t: t.home_ned_m is not None, 3.0)
            assert tel.use_home_height() == -0.5
            peer.mav.local_position_ned_send(1000, 1.0, 2.0, -2.5, 0, 0, 0)
            assert tel.wait(lambda t: t.state is not None, 3.0)
            assert tel.state.pos_ned_m[2] == pytest.approx(-2.0)  # 2 m above home
            off = Offboard(link, tel, Action(link, tel))
            off.send_setpoint(0, "test", 0.0, np.array([1.0, 2.0, -2.0]), np.zeros(3),
                              np.zeros(3), np.zeros(3), 0)
            got = peer.recv_match(type="SET_POSITION_TARGET_LOCAL_NED", blocking=True,
                                  timeout=3.0)
            assert got is not None and got.z == pytest.approx(-2.5)
        finally:
            tel.close()
            peer.close()


def test_temporarily_rejected_is_asked_again_then_reported():
    """PX4 answers a refused arm TEMPORARILY_REJECTED ("not now"): the ground asks again a
    bounded number of times, then reports it (here the SITL's LAND mode never allows it)."""
    from ras_mav.link.action import TEMPORARY_TRIES, Action

    port = free_udp_port()
    cfg = SitlConfig(listen_port=0, targets=[("127.0.0.1", port)], speed=4.0)
    with SitlServer(cfg), open_link(f"udpin:127.0.0.1:{port}") as link:
        tel = Telemetry(link)
        try:
            tel.wait_heartbeat(5.0)
            action = Action(link, tel)
            assert action.set_mode("LAND").ok
            arms: list[int] = []
            unsub = link.subscribe(lambda f: arms.append(1) if f.name == "COMMAND_ACK"
                                   and f.msg.command == protocol.CMD_COMPONENT_ARM_DISARM
                                   else None)  # one answer per time asked
            r = action.arm()
            unsub()
            assert r.result == "TEMPORARILY_REJECTED" and len(arms) == TEMPORARY_TRIES
        finally:
            tel.close()


def test_a_command_whose_effect_shows_is_not_resent():
    """Its ACK was lost, not the command: a takeoff whose climb telemetry already shows is
    not sent again (a vehicle that restarts the climb on each resend would hold wherever the
    wind had pushed it). The peer is a vehicle that never answers, with pymavlink."""
    import threading

    from pymavlink import mavutil

    from ras_mav.link.action import Action

    port = free_udp_port()
    with open_link(f"udpin:127.0.0.1:{port}") as link:
        peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                          source_component=1)
        got: list[int] = []
        stop = threading.Event()

        def vehicle() -> None:  # heartbeats and a climbing position; COMMAND_LONG unanswered
            t_ms = 0
            while not stop.is_set():
                peer.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                        mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
                peer.mav.local_position_ned_send(t_ms, 0.0, 0.0, -1.0, 0.0, 0.0, -0.5)
                t_ms += 20
                while (m := peer.recv_match(blocking=False)) is not None:
                    if m.get_type() == "COMMAND_LONG":
                        got.append(m.confirmation)
                time.sleep(0.02)

        th = threading.Thread(target=vehicle, daemon=True)
        tel = Telemetry(link)
        th.start()
        try:
            tel.wait_heartbeat(5.0)
            assert tel.wait(lambda t: t.state is not None, 5.0)
            action = Action(link, tel, timeout_s=0.3, retries=4)
            r = action.takeoff(2.0, seen=lambda t: t.state is not None
                               and t.state.pos_ned_m[2] < -0.1)
            assert r.result == "ACCEPTED" and r.seen_only
            time.sleep(0.1)
            assert got == [0]  # sent once, not resent
            got.clear()
            assert action.takeoff(2.0).result == "TIMEOUT"  # without `seen`: every resend
            time.sleep(0.1)
            assert got == [0, 1, 2, 3]
        finally:
            stop.set()
            th.join(2.0)
            tel.close()
            peer.close()
