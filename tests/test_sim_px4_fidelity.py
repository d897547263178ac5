"""PX4 fidelity of the SITL (issue 15), each behaviour checked through pymavlink over UDP.

Sources: navigator takeoff.cpp (takeoff floor), mavlink_main.cpp (per-link stream tables),
mc_pos_control PositionControl.cpp (norm speed limit, tilt), commander failsafe.cpp /
framework.cpp (COM_OBL_RC_ACT and its fall-back), commander (TEMPORARILY_REJECTED answers).
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager

import numpy as np
import pytest
from pymavlink import mavutil

from sim import SitlConfig, SitlServer
from sim.failsafe import offboard_loss_action
from sim.params import Params
from sim.px4_control import Px4Vehicle
from sim.testing import command, drain, free_udp_port, recv, sitl_with_gcs

MAV = mavutil.mavlink
VEL_MASK = 0x0DC7
ACC_MASK = 0x0C3F
HOME_ALT_M = 488.0


def _setpoint(link, vel=(0.0, 0.0, 0.0), mask=VEL_MASK, frame=None, acc=(0.0, 0.0, 0.0)):
    link.mav.set_position_target_local_ned_send(
        0, 1, 1, MAV.MAV_FRAME_LOCAL_NED if frame is None else frame, mask,
        0, 0, 0, *vel, *acc, 0, 0,
    )


def _mode_ack(link, mode):
    drain(link)
    link.set_mode(mode)
    return recv(link, "COMMAND_ACK", 3, lambda m: m.command == MAV.MAV_CMD_DO_SET_MODE)


def _stream(link, seconds, **kw):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        _setpoint(link, **kw)
        time.sleep(0.02)


def _command_texts(link, cmd, *params):
    """COMMAND_LONG, then its ACK and the STATUSTEXTs that came with it (before or after)."""
    p = list(params) + [0.0] * (7 - len(params))
    drain(link)
    link.mav.command_long_send(1, 1, cmd, 0, *p)
    ack, texts = None, []
    end = time.monotonic() + 3.0
    while time.monotonic() < end and (ack is None or time.monotonic() < end - 2.5):
        m = link.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.1)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif m.command == cmd:
            ack = m
            end = min(end, time.monotonic() + 0.3)
    return ack, texts


def _set_param(link, name, value):
    link.param_set_send(name, float(value))
    pv = recv(link, "PARAM_VALUE", 3, lambda m: m.param_id == name)
    assert pv is not None and pv.param_value == pytest.approx(value)


# ----- 1. takeoff floor (takeoff.cpp: MIS_TAKEOFF_ALT is the minimum; param 7 AMSL)
def test_takeoff_raised_to_mis_takeoff_alt_with_statustext():
    with sitl_with_gcs(speed=5.0, takeoff_floor=True) as (srv, link):
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        ack, texts = _command_texts(link, MAV.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6,
                                    HOME_ALT_M + 1.0)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert "Using minimum takeoff altitude: 2.50 m" in texts
        assert srv.wait_for(lambda s: s.mode == "LOITER", 10)
        assert srv.truth().pos_ned_m[2] == pytest.approx(-2.5, abs=0.12)
        # above the floor, param 7 is AMSL: home + 4 m is 4 m up
        ack = command(link, MAV.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, HOME_ALT_M + 4.0)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert srv.wait_for(lambda s: s.mode == "LOITER" and s.pos_ned_m[2] < -3.85, 10)


def test_takeoff_floor_off_keeps_the_asked_height():
    with sitl_with_gcs(speed=5.0) as (srv, link):
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        command(link, MAV.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, HOME_ALT_M + 1.0)
        assert srv.wait_for(lambda s: s.mode == "LOITER", 10)
        assert srv.truth().pos_ned_m[2] == pytest.approx(-1.0, abs=0.12)
        assert not any("minimum takeoff" in e.text for e in srv.events)


# ----- 2. per-link stream rates (mavlink_main.cpp configure_streams_to_default)
@contextmanager
def _two_links(speed):
    onboard_port, normal_port = free_udp_port(), free_udp_port()
    links = [
        mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=255)
        for p in (onboard_port, normal_port)
    ]
    cfg = SitlConfig(
        listen_port=0,
        speed=speed,
        targets=[("127.0.0.1", onboard_port)],
        gcs_targets=[("127.0.0.1", normal_port)],
        link_rates="px4",
    )
    srv = SitlServer(cfg)
    try:
        srv.start()
        for link in links:
            assert link.wait_heartbeat(timeout=5) is not None
        yield srv, links[0], links[1]
    finally:
        srv.stop()
        for link in links:
            link.close()


def _rates_hz(link, names, window_s):
    """Per-message rate in vehicle time over a wall window (time_boot_ms where present)."""
    stamps: dict[str, list[float]] = {n: [] for n in names}
    drain(link)
    end = time.monotonic() + window_s
    while time.monotonic() < end:
        m = link.recv_match(type=list(names), blocking=True, timeout=0.2)
        if m is not None:
            stamps[m.get_type()].append(m.time_boot_ms / 1000.0)
    out = {}
    for n, s in stamps.items():
        assert len(s) >= 3, (n, len(s))
        out[n] = (len(s) - 1) / (s[-1] - s[0])
    return out


def test_per_link_rates_and_set_message_interval_per_link():
    names = ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT")
    with _two_links(speed=2.0) as (srv, onboard, normal):
        # the tables as the vehicle reports them (exact), then as measured (the SITL skips
        # a beat rather than bursting when a loaded machine delays it: tolerances 15 %)
        for link, table in ((onboard, {"ATTITUDE": 100, "LOCAL_POSITION_NED": 30}),
                            (normal, {"ATTITUDE": 15, "LOCAL_POSITION_NED": 1})):
            for name, hz in table.items():
                drain(link)
                msgid = getattr(MAV, f"MAVLINK_MSG_ID_{name}")
                link.mav.command_long_send(1, 1, MAV.MAV_CMD_GET_MESSAGE_INTERVAL, 0, msgid,
                                           0, 0, 0, 0, 0, 0)
                mi = recv(link, "MESSAGE_INTERVAL", 3, lambda m, i=msgid: m.message_id == i)
                assert mi is not None and mi.interval_us == round(1e6 / hz)
        on = _rates_hz(onboard, names, 1.5)
        assert on["LOCAL_POSITION_NED"] == pytest.approx(30, rel=0.15)
        assert on["ATTITUDE"] == pytest.approx(100, rel=0.15)
        assert on["GLOBAL_POSITION_INT"] == pytest.approx(50, rel=0.15)
        low = _rates_hz(normal, names, 3.5)
        assert low["LOCAL_POSITION_NED"] == pytest.approx(1, rel=0.15)
        assert low["ATTITUDE"] == pytest.approx(15, rel=0.1)
        assert low["GLOBAL_POSITION_INT"] == pytest.approx(5, rel=0.1)
        # messages without time_boot_ms: count them over vehicle time
        for link, want in ((onboard, {"SYS_STATUS": 5, "EXTENDED_SYS_STATE": 5, "HEARTBEAT": 1}),
                           (normal, {"SYS_STATUS": 1, "EXTENDED_SYS_STATE": 1, "HEARTBEAT": 1})):
            counts = dict.fromkeys(want, 0)
            drain(link)
            t0 = srv.time_s
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                m = link.recv_match(type=list(want), blocking=True, timeout=0.2)
                if m is not None and (m.get_type() != "HEARTBEAT" or m.get_srcSystem() == 1):
                    counts[m.get_type()] += 1
            span = srv.time_s - t0
            for n, hz in want.items():
                assert counts[n] / span == pytest.approx(hz, rel=0.25, abs=0.2), (n, counts)
        # SET_MESSAGE_INTERVAL changes the rate on the link it came from only
        ack = command(normal, MAV.MAV_CMD_SET_MESSAGE_INTERVAL,
                      MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert _rates_hz(normal, ("LOCAL_POSITION_NED",), 1.0)["LOCAL_POSITION_NED"] == \
            pytest.approx(20, rel=0.15)
        assert _rates_hz(onboard, ("LOCAL_POSITION_NED",), 1.0)["LOCAL_POSITION_NED"] == \
            pytest.approx(30, rel=0.15)
        drain(normal)
        normal.mav.command_long_send(1, 1, MAV.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                     MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0, 0, 0, 0, 0, 0)
        mi = recv(normal, "MESSAGE_INTERVAL", 3)
        assert mi is not None and mi.interval_us == 50_000


# ----- 3. limits (PositionControl.cpp): speed as a norm, acceleration by the tilt limit
def test_diagonalvelocity_setpoint_is_limited_in_norm():
    with sitl_with_gcs(speed=2.0, vehicle="px4", start_ned_m=(0, 0, -5),
                       params={"MPC_XY_VEL_MAX": 1.0}) as (srv, link):
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _setpoint(link, vel=(2.0, 2.0, 0.0))
        assert _mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        _stream(link, 2.5, vel=(2.0, 2.0, 0.0))
        assert srv.truth().mode == "OFFBOARD"
        v = srv.truth().vel_ned_mps
        # per axis it would be 1.41 m/s; PX4's velocity PID overshoots a step by ~10 % and
        # its integrator bleeds that off over seconds (P/I = 4.5 s)
        assert 0.97 <= float(np.linalg.norm(v[:2])) <= 1.12
        assert v[0] == pytest.approx(v[1], abs=0.03)  # direction kept: 0.71 each, not 1, 1
        ctl = srv.fc.ctl
        v_sp = ctl.velocity_setpoint(srv.fc.setpoint, srv.vehicle, auto=False)
        assert float(np.linalg.norm(v_sp[:2])) == pytest.approx(1.0)


def test_tilt_limits_horizontal_acceleration():
    params = Params(px4_vehicle=True)
    veh = Px4Vehicle((0.0, 0.0, -5.0), params)
    a = veh.clip_command(np.array([30.0, 0.0, 0.0]))
    assert a[0] == pytest.approx(9.80665 * math.tan(math.radians(45.0)))
    params.set("MPC_TILTMAX_AIR", 20.0)
    a = veh.clip_command(np.array([3.0, 3.0, 0.0]))
    assert float(np.linalg.norm(a[:2])) == pytest.approx(9.80665 * math.tan(math.radians(20)))
    a = veh.clip_command(np.array([0.0, 0.0, -10.0]))
    assert a[2] == -params["MPC_ACC_UP_MAX"]
    assert {"MPC_ACC_UP_MAX", "MPC_ACC_DOWN_MAX"} <= set(params.names)
    assert "MPC_ACC_VERT" not in params.names


# ----- 4. offboard loss by COM_OBL_RC_ACT (failsafe.cpp numbering and fall-back)
@pytest.mark.parametrize(
    ("value", "rc", "mode"),
    [(0, False, "RTL"), (1, False, "RTL"), (2, False, "RTL"), (3, False, "RTL"),
     (4, False, "LAND"), (5, False, "LOITER"), (6, False, None), (7, False, None),
     (0, True, "POSCTL"), (1, True, "ALTCTL"), (2, True, "STABILIZED")],
)
def test_offboard_loss_action_table(value, rc, mode):
    assert offboard_loss_action(value, rc).mode == mode


@pytest.mark.parametrize(("value", "rc", "mode"),
                         [(0, False, "RTL"), (5, False, "LOITER"), (0, True, "POSCTL"),
                          (7, False, None)])
def test_stream_loss_failsafe_by_com_obl_rc_act(value, rc, mode):
    with sitl_with_gcs(speed=4.0, start_ned_m=(3, 0, -2), rc_present=rc) as (srv, link):
        _set_param(link, "COM_OBL_RC_ACT", value)
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _setpoint(link)
        assert _mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        _stream(link, 0.5)
        if mode is None:
            assert srv.wait_for(lambda s: not s.armed, 3)
            assert any("Disarm" in e.text for e in srv.events if e.text.startswith("failsafe"))
            assert srv.wait_for(lambda s: s.pos_ned_m[2] == 0.0, 5)  # motors off: it falls
            return
        hb = recv(link, "HEARTBEAT", 3, lambda m: mavutil.mode_string_v10(m) != "OFFBOARD")
        assert hb is not None and mavutil.mode_string_v10(hb) == mode
        ev = next(e for e in srv.events if e.text.startswith("failsafe"))
        assert ("needs RC" in ev.text) == (value == 0 and not rc)


def test_return_climbs_to_rtl_return_alt_then_flies_home_and_lands(tmp_path):
    with sitl_with_gcs(speed=8.0, start_ned_m=(3, 1, -2),
                       params={"COM_OBL_RC_ACT": 3, "RTL_RETURN_ALT": 4.0}) as (srv, link):
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _setpoint(link)
        assert _mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        _stream(link, 0.3)
        assert srv.wait_for(lambda s: s.mode == "RTL", 2)
        top, far = 0.0, 0.0
        end = time.monotonic() + 12
        while time.monotonic() < end and srv.truth().armed:
            t = srv.truth()
            top = min(top, float(t.pos_ned_m[2]))
            if t.pos_ned_m[2] > -3.8:  # below the return altitude: not yet flying home
                far = max(far, float(np.linalg.norm(t.pos_ned_m[:2])))
            time.sleep(0.01)
        t = srv.truth()
        assert not t.armed and t.landed and float(np.linalg.norm(t.pos_ned_m[:2])) < 0.25
        assert top == pytest.approx(-4.0, abs=0.3)
        assert far >= 3.0  # it climbed over its start before moving home


# ----- 6. answers as PX4 gives them, and a landed vehicle flown again
def test_refused_arm_is_temporarily_rejected_and_landed_vehicle_reflies():
    with sitl_with_gcs(speed=5.0, start_ned_m=(0, 0, -1)) as (srv, link):
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert _mode_ack(link, "LAND").result == MAV.MAV_RESULT_ACCEPTED
        assert srv.wait_for(lambda s: not s.armed and s.landed, 10)
        ack, texts = _command_texts(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == MAV.MAV_RESULT_TEMPORARILY_REJECTED
        assert any(t.startswith("Arming denied") and "LAND" in t for t in texts), texts
        # as a PX4 user would: Hold (or Position) when landed, then arm and fly again
        assert _mode_ack(link, "LOITER").result == MAV.MAV_RESULT_ACCEPTED
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        ack = command(link, MAV.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, HOME_ALT_M + 1.5)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert srv.wait_for(lambda s: s.pos_ned_m[2] < -1.4, 10)
        assert _mode_ack(link, "POSCTL").result == MAV.MAV_RESULT_ACCEPTED


def test_offboard_without_stream_rejected_with_reason():
    with sitl_with_gcs(speed=4.0) as (srv, link):
        ack, texts = _command_texts(link, MAV.MAV_CMD_DO_SET_MODE,
                                    MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        assert ack.result == MAV.MAV_RESULT_TEMPORARILY_REJECTED
        assert "offboard rejected: no setpoint stream" in texts


def test_body_ned_velocity_and_force_free_acceleration_setpoints():
    with sitl_with_gcs(speed=2.0, start_ned_m=(0, 0, -3)) as (srv, link):
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _setpoint(link, vel=(0.5, 0, 0), frame=MAV.MAV_FRAME_BODY_NED)
        assert _mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        _stream(link, 1.5, vel=(0.5, 0, 0), frame=MAV.MAV_FRAME_BODY_NED)
        assert srv.truth().vel_ned_mps[0] == pytest.approx(0.5, abs=0.02)  # yaw 0: body = NED
        _stream(link, 1.0, mask=ACC_MASK, acc=(0.0, 0.4, 0.0))
        assert srv.truth().mode == "OFFBOARD" and srv.truth().vel_ned_mps[1] > 0.6
        assert srv.counters.get("bad_setpoint", 0) == 0


def test_heartbeat_at_one_hz():
    with sitl_with_gcs(speed=1.0) as (srv, link):
        drain(link)
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < 3.2:
            if link.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2) is not None:
                n += 1
        assert 3 <= n <= 4
