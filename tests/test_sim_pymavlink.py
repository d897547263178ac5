"""pymavlink's mavutil against the SITL: heartbeat, modes, acks, stream rates, params."""

import math
import time

from pymavlink import mavutil

from sim.testing import command, recv, sitl_with_gcs

MAV = mavutil.mavlink


def _setpoint(link, vn=0.0, ve=0.0, vd=0.0):
    link.mav.set_position_target_local_ned_send(
        0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 0x0DC7, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0
    )


def _wait_mode(link, name, timeout_s=3.0):
    return recv(link, "HEARTBEAT", timeout_s, lambda m: mavutil.mode_string_v10(m) == name)


def test_heartbeat_and_px4_flightmode_names():
    with sitl_with_gcs(speed=4.0, start_ned_m=(0.0, 0.0, -3.0)) as (srv, link):
        hb = recv(link, "HEARTBEAT", 3)
        assert hb.type == MAV.MAV_TYPE_QUADROTOR and hb.autopilot == MAV.MAV_AUTOPILOT_PX4
        assert hb.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert link.flightmode == "LOITER"
        ack = command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert ack.target_system == 255 and ack.target_component == 190
        hb = recv(link, "HEARTBEAT", 3, lambda m: m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None and link.motors_armed()
        for _ in range(5):
            _setpoint(link)
        link.set_mode("OFFBOARD")
        ack = recv(link, "COMMAND_ACK", 3, lambda m: m.command == MAV.MAV_CMD_DO_SET_MODE)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert _wait_mode(link, "OFFBOARD") is not None
        link.set_mode("LAND")
        assert _wait_mode(link, "LAND") is not None
        assert link.flightmode == "LAND"


def test_unknown_command_is_unsupported_and_nan_tolerated():
    with sitl_with_gcs(speed=2.0) as (srv, link):
        assert command(link, 31999).result == MAV.MAV_RESULT_UNSUPPORTED
        nan = math.nan
        ack = command(link, MAV.MAV_CMD_NAV_LAND, nan, nan, nan, nan, nan, nan, nan)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        ack = command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, nan, nan)
        assert ack is not None and not srv.fc.armed


def test_request_message_autopilot_version_and_home():
    with sitl_with_gcs(speed=2.0) as (srv, link):
        ack = command(link, MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        av = recv(link, "AUTOPILOT_VERSION", 3)
        assert av.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        ack = command(link, MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_HOME_POSITION)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        home = recv(link, "HOME_POSITION", 3)
        assert abs(home.latitude * 1e-7 - srv.config.home_lat_deg) < 1e-6
        assert command(link, MAV.MAV_CMD_REQUEST_MESSAGE, 9999).result == MAV.MAV_RESULT_DENIED


def _rate_hz(link, name, window_s):
    """Rate of a message in vehicle time, from its time_boot_ms stamps."""
    stamps = []
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        m = link.recv_match(type=name, blocking=True, timeout=0.2)
        if m is not None:
            stamps.append(m.time_boot_ms)
    assert len(stamps) > 3
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


def test_set_message_interval_changes_measured_rate():
    # the old single table (ATTITUDE 20 Hz); PX4's per-link tables: test_sim_px4_fidelity.py
    with sitl_with_gcs(speed=2.0, link_rates="compat") as (srv, link):
        base = _rate_hz(link, "ATTITUDE", 1.0)
        assert 15.0 < base < 25.0
        ack = command(link, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ATTITUDE, 200_000)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        recv(link, "ATTITUDE", 1)
        slow = _rate_hz(link, "ATTITUDE", 2.5)
        assert 4.0 < slow < 6.0
        command(link, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ATTITUDE, 0)
        assert 15.0 < _rate_hz(link, "ATTITUDE", 1.0) < 25.0
        lp = _rate_hz(link, "LOCAL_POSITION_NED", 1.0)
        assert 25.0 < lp < 35.0


def test_param_list_and_set_change_vehicle_limits():
    with sitl_with_gcs(speed=2.0) as (srv, link):
        link.mav.param_request_list_send(1, 1)
        names = {}
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline:
            m = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if m is not None:
                names[m.param_id] = m.param_value
                if len(names) == m.param_count:
                    break
        assert {"MPC_ACC_HOR", "MPC_XY_VEL_MAX", "COM_OF_LOSS_T"} <= set(names)
        assert names["MPC_XY_VEL_MAX"] == 1.0
        link.param_set_send("MPC_XY_VEL_MAX", 0.5)
        pv = recv(link, "PARAM_VALUE", 3, lambda m: m.param_id == "MPC_XY_VEL_MAX")
        assert abs(pv.param_value - 0.5) < 1e-6 and srv.vehicle.limits.speed_max_xy_mps == 0.5
        link.param_set_send("MPC_XY_VEL_MAX", float("nan"))
        pv = recv(link, "PARAM_VALUE", 3, lambda m: m.param_id == "MPC_XY_VEL_MAX")
        assert abs(pv.param_value - 0.5) < 1e-6
        link.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
        pv = recv(link, "PARAM_VALUE", 3, lambda m: m.param_id == "COM_OF_LOSS_T")
        assert pv.param_value == 1.0


def test_time_boot_ms_follows_vehicle_clock():
    def fresh():
        """The next LOCAL_POSITION_NED sent after now (what queued up before is stale: a
        stale first sample made the ratio read 6.8 on a loaded machine)."""
        while link.recv_match(blocking=False) is not None:
            pass
        return recv(link, "LOCAL_POSITION_NED", 2), time.monotonic()

    with sitl_with_gcs(speed=5.0) as (srv, link):
        a, t0 = fresh()
        time.sleep(1.0)
        b, t1 = fresh()
        wall = t1 - t0
        ratio = (b.time_boot_ms - a.time_boot_ms) / 1000.0 / wall
        assert 3.5 < ratio < 6.0


def test_a_resent_takeoff_does_not_restart_the_climb():
    """A resend during the climb (its first ACK lost) is ACCEPTED and keeps the climb's hold
    point, as MAVLink asks of commands that may be resent. (Restarting it held the vehicle
    wherever the wind had pushed it: over four resends, 0.5 m in moderate air, into a box
    0.5 m away; the 228-flight campaign at 20 % loss.) A takeoff from a hover is a new climb,
    as on PX4 (tests/test_sim_px4_fidelity.py)."""
    from sim.disturbances import DisturbanceConfig

    air = DisturbanceConfig(wind_ne_mps2=(0.0, 0.4))
    with sitl_with_gcs(speed=4.0, disturbances=air) as (srv, link):
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == MAV.MAV_RESULT_ACCEPTED
        nan = math.nan
        takeoff = (MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)
        assert command(link, *takeoff).result == MAV.MAV_RESULT_ACCEPTED
        first = srv.fc.auto.hold.pos_ned_m.copy()
        for _ in range(3):  # resends while the wind pushes the climbing vehicle east
            assert recv(link, "LOCAL_POSITION_NED", 3, lambda m: m.z < -0.3) is not None
            assert command(link, *takeoff).result == MAV.MAV_RESULT_ACCEPTED
        assert srv.vehicle.pos_ned_m[1] > first[1] + 0.02  # it did drift meanwhile
        assert (srv.fc.auto.hold.pos_ned_m == first).all()  # and the hold point stayed
