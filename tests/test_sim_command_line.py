"""MAVSDK-Python, MAVProxy and pymavlink fly `ras-mav sitl` started from the command line."""

import asyncio
import csv
import math
import tempfile

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action.action import ActionAsync
from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry.telemetry import FlightMode, TelemetryAsync
from pymavlink import mavutil
from test_sim_mavproxy import MavProxy
from test_sim_mavsdk import _until

from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port

SPEED = 2.0


@pytest.fixture
def cli_sitl(tmp_path):
    """`python -m ras_mav sitl ...` (what `ras-mav sitl` runs), airborne at 3 m."""
    port = free_udp_port()
    truth = tmp_path / "truth.csv"
    sitl = SitlProcess(SitlOptions(speed=SPEED, start_ned_m=(0.0, 0.0, -3.0)), port, truth,
                       command=("-m", "ras_mav", "sitl")).start()
    try:
        yield sitl, port, truth
    finally:
        sitl.stop()


def _last_truth(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return rows[-1]


def test_mavsdk_flies_ras_mav_sitl(cli_sitl):
    sitl, port, truth_csv = cli_sitl

    async def fly() -> None:
        conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(conf) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await mavsdk.first_autopilot(timeout_s=5.0)
            tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            assert await _until(tel.health_all_ok, bool, 5)
            await act.arm()
            await off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
            await off.start()
            assert await _until(tel.flight_mode, lambda m: m == FlightMode.OFFBOARD, 3)
            await asyncio.sleep(2.0 / SPEED)
            pv = await tel.position_velocity_ned()
            assert 1.0 < pv.position.north_m < 1.7  # 2 s from rest at 1 m/s², capped at 1 m/s
            await off.stop()
            assert await _until(tel.flight_mode, lambda m: m == FlightMode.HOLD, 3)
            await act.land()
            await _until(tel.armed, lambda a: not a, 20)

    asyncio.run(asyncio.wait_for(fly(), 60.0))
    assert sitl.wait_event("disarmed", 3.0) is not None
    events = sitl.events()
    assert "armed" in events and "mode OFFBOARD" in events and "landed" in events


def test_mavproxy_flies_ras_mav_sitl(cli_sitl):
    sitl, port, _ = cli_sitl
    with tempfile.TemporaryDirectory() as state:
        mp = MavProxy(port, state)
        try:
            mp.expect(r"Detected vehicle 1:1", 10)
            mp.send("arm throttle")
            mp.expect(r"ARMED", 5)
            mp.send("long DO_SET_MODE 1 4 6")  # PX4 AUTO.LAND
            mp.expect(r"Mode LAND", 5)
            mp.expect(r"DISARMED", 20)
        finally:
            mp.close()
    assert "landed" in sitl.events()


def test_pymavlink_flies_ras_mav_sitl(cli_sitl):
    sitl, port, truth_csv = cli_sitl
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                   source_component=190)
    try:
        assert m.wait_heartbeat(timeout=5) is not None
        m.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0
        for _ in range(10):  # prime the stream, then OFFBOARD, then 1.5 s east at 0.5 m/s
            m.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x0DC7, 0, 0, 0, 0, 0.5, 0,
                                                     0, 0, 0, 0, 0)
            m.recv_match(blocking=True, timeout=0.05)
        m.mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
        t_end = mavutil.time.time() + 1.5 / SPEED
        while mavutil.time.time() < t_end:
            m.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x0DC7, 0, 0, 0, 0, 0.5, 0,
                                                     0, 0, 0, 0, 0)
            m.recv_match(blocking=True, timeout=0.02)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert m.flightmode == "OFFBOARD", (hb, m.flightmode)
        m.mav.command_long_send(1, 1, 21, 0, 0, 0, 0, math.nan, 0, 0, 0)
        assert sitl.wait_event("disarmed", 20.0) is not None
    finally:
        m.close()
    last = _last_truth(truth_csv)
    assert float(last["e"]) > 0.3 and abs(float(last["n"])) < 1e-6
    assert np.isclose(float(last["d"]), 0.0)
