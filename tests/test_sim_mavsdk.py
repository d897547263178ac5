"""MAVSDK-Python (native binding) flies the SITL: connect, health, arm, offboard, hold, land."""

import asyncio
import math

import numpy as np
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action.action import ActionAsync
from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry.telemetry import FlightMode, TelemetryAsync

from sim import SitlConfig, SitlServer
from sim.testing import free_udp_port

SPEED = 2.0


def _bang_bang_m(t_s: float) -> float:
    """Distance from rest to 1 m/s at 1 m/s^2 (the double integrator at its limits)."""
    return 0.5 * t_s * t_s if t_s < 1.0 else t_s - 0.5


async def _until(coro_fn, pred, timeout_s):
    async def loop():
        while True:
            value = await coro_fn()
            if pred(value):
                return value
            await asyncio.sleep(0.05)

    return await asyncio.wait_for(loop(), timeout_s)


async def _fly(srv: SitlServer, port: int) -> None:
    conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(conf) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=5.0)
        assert system is not None
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        pv = await _until(tel.position_velocity_ned, lambda p: math.isfinite(p.position.down_m), 5)
        assert abs(pv.position.down_m + 3.0) < 0.01
        assert await _until(tel.health_all_ok, bool, 5)
        await act.arm()
        await _until(tel.armed, bool, 3)
        await off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        await off.start()
        assert await _until(tel.flight_mode, lambda m: m == FlightMode.OFFBOARD, 3)
        t_start = next(e.t_s for e in srv.events if e.text == "mode OFFBOARD")
        await asyncio.sleep(2.0 / SPEED)
        truth = srv.truth()
        dt_s = truth.t_s - t_start
        moved = truth.pos_ned_m[0]
        model = _bang_bang_m(dt_s)
        # the inner loop's velocity P term rounds off the corner: at most 0.0625 m behind
        assert model - 0.1 <= moved <= model + 0.01, (dt_s, moved, model)
        assert abs(truth.pos_ned_m[1]) < 1e-9 and abs(truth.pos_ned_m[2] + 3.0) < 1e-6
        assert np.all(np.abs(truth.vel_ned_mps[:2]) <= 1.0 + 1e-9)
        await off.stop()
        assert await _until(tel.flight_mode, lambda m: m == FlightMode.HOLD, 3)
        assert srv.wait_for(lambda s: float(np.linalg.norm(s.vel_ned_mps)) < 0.03, 3.0)
        await act.land()
        assert await _until(tel.flight_mode, lambda m: m == FlightMode.LAND, 3)
        await _until(tel.armed, lambda a: not a, 15)
        truth = srv.truth()
        assert truth.landed and truth.pos_ned_m[2] == 0.0 and not truth.armed


def test_mavsdk_offboard_velocity_flight():
    port = free_udp_port()
    cfg = SitlConfig(
        listen_port=0, targets=[("127.0.0.1", port)], speed=SPEED, start_ned_m=(0.0, 0.0, -3.0)
    )
    with SitlServer(cfg) as srv:
        asyncio.run(asyncio.wait_for(_fly(srv, port), 40.0))
    texts = [e.text for e in srv.events]
    assert "armed" in texts and "landed" in texts
    assert any(t.startswith("disarmed") for t in texts)
