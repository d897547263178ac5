"""Offboard rules as PX4 (stream required, loss failsafe) and ArduPilot's GUIDED timeout."""

import time

import numpy as np
from pymavlink import mavutil

from sim.testing import command, drain, recv, sitl_with_gcs

MAV = mavutil.mavlink
VEL_MASK = 0x0DC7


def _setpoint(link, vn=0.0):
    link.mav.set_position_target_local_ned_send(
        0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, VEL_MASK, 0, 0, 0, vn, 0, 0, 0, 0, 0, 0, 0
    )


def _set_mode_ack(link, mode):
    drain(link)
    link.set_mode(mode)
    return recv(link, "COMMAND_ACK", 3, lambda m: m.command == MAV.MAV_CMD_DO_SET_MODE)


def test_offboard_refused_without_stream():
    """PX4: OFFBOARD needs a live stream (armed or not: disarmed with a stream is accepted)."""
    with sitl_with_gcs(speed=4.0, start_ned_m=(0, 0, -3)) as (srv, link):
        assert _set_mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_TEMPORARILY_REJECTED
        _setpoint(link)
        assert _set_mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        assert not srv.truth().armed and srv.truth().mode == "OFFBOARD"
        assert _set_mode_ack(link, "LOITER").result == MAV.MAV_RESULT_ACCEPTED
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        time.sleep(1.5 / 4.0 + 0.1)  # the one setpoint is now older than COM_OF_LOSS_T
        assert _set_mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_TEMPORARILY_REJECTED
        assert any("offboard rejected" in e.text for e in srv.events)
        _setpoint(link)
        assert _set_mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        assert srv.truth().mode == "OFFBOARD"


def test_setpoint_loss_failsafe_timing_and_braking():
    """Stream stops -> OFFBOARD left after COM_OF_LOSS_T (1.0-1.3 s), then brakes to rest."""
    with sitl_with_gcs(speed=1.0, start_ned_m=(0, 0, -3)) as (srv, link):
        command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        _setpoint(link, 1.0)
        assert _set_mode_ack(link, "OFFBOARD").result == MAV.MAV_RESULT_ACCEPTED
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            _setpoint(link, 1.0)
            last_sent = time.monotonic()
            time.sleep(0.05)
        v_before = float(srv.truth().vel_ned_mps[0])
        assert v_before > 0.9
        hb = recv(link, "HEARTBEAT", 3, lambda m: mavutil.mode_string_v10(m) != "OFFBOARD")
        delay_s = time.monotonic() - last_sent
        assert hb is not None and mavutil.mode_string_v10(hb) == "LOITER"
        assert 1.0 <= delay_s <= 1.3, delay_s
        # it kept its last velocity until the failsafe, then brakes at the accel limit
        ev = next(e for e in srv.events if e.text.startswith("failsafe"))
        assert 1.0 <= ev.t_s - srv.fc.setpoint_t_s <= 1.05
        assert srv.wait_for(lambda s: float(np.linalg.norm(s.vel_ned_mps)) < 0.02, 2.0)
        x_rest = srv.truth().pos_ned_m[0]
        time.sleep(0.5)
        assert abs(srv.truth().pos_ned_m[0] - x_rest) < 0.02
        assert recv(link, "STATUSTEXT", 1, lambda m: "failsafe" in m.text) is not None or any(
            "failsafe" in e.text for e in srv.events
        )


def test_ardupilot_guided_velocity_timeout():
    speed = 4.0
    with sitl_with_gcs(speed=speed, autopilot="ardupilot", start_ned_m=(0, 0, -3)) as (srv, link):
        hb = recv(link, "HEARTBEAT", 3)
        assert hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA and link.flightmode == "STABILIZE"
        _setpoint(link, 1.0)  # ignored outside GUIDED
        time.sleep(0.1)
        assert srv.counters.get("setpoint_ignored", 0) >= 1
        assert _set_mode_ack(link, "GUIDED").result == MAV.MAV_RESULT_ACCEPTED
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        _setpoint(link, 1.0)
        assert srv.wait_for(lambda s: s.vel_ned_mps[0] > 0.9, 3.0)
        assert srv.wait_for(lambda s: any("timed out" in e.text for e in srv.events), 5.0)
        ev = next(e for e in srv.events if "timed out" in e.text)
        assert 3.0 <= ev.t_s - srv.fc.setpoint_t_s <= 3.05
        assert srv.wait_for(lambda s: float(np.linalg.norm(s.vel_ned_mps)) < 0.02, 2.0)
        assert srv.truth().mode == "GUIDED"
        assert recv(link, "HEARTBEAT", 2).custom_mode == 4
        ack = _set_mode_ack(link, "BRAKE")
        assert ack is not None, (srv.events, srv.counters)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert recv(link, "HEARTBEAT", 2, lambda m: m.custom_mode == 17) is not None
