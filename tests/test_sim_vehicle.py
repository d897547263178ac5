"""Unit checks of the SITL's model: exact ZOH, limits, tracking, type_mask decoding."""

import math

import numpy as np
import pytest

from sim.persona import ARDUPILOT, PX4
from sim.tracking import Setpoint, SetpointError, parse_local_ned, track
from sim.vehicle import Limits, VehicleModel

DT = 1.0 / 250.0


def test_zoh_is_exact_for_constant_accel():
    """p(t) = p0 + a t^2 / 2 with no integration error at 250 Hz."""
    veh = VehicleModel((0.0, 0.0, -10.0), Limits(speed_max_xy_mps=50.0))
    a = np.array([0.7, -0.3, 0.0])
    for _ in range(250):
        veh.step(a, DT, armed=True)
    assert np.allclose(veh.pos_ned_m[:2], 0.5 * a[:2], atol=1e-12)
    assert np.allclose(veh.vel_ned_mps[:2], a[:2], atol=1e-12)


def test_speed_and_accel_limits_hold():
    lim = Limits()
    veh = VehicleModel((0.0, 0.0, -10.0), lim)
    for _ in range(1000):
        veh.step(veh.clip_command(np.array([5.0, -5.0, 0.0])), DT, armed=True)
        assert np.all(np.abs(veh.vel_ned_mps[:2]) <= lim.speed_max_xy_mps + 1e-12)
        assert np.all(np.abs(veh.acc_ned_mps2[:2]) <= lim.accel_max_xy_mps2 + 1e-12)
    assert np.allclose(veh.vel_ned_mps[:2], [1.0, -1.0])


def test_ground_stops_descent_and_disarmed_vehicle():
    veh = VehicleModel((0.0, 0.0, 0.0), Limits())
    veh.step(np.array([1.0, 0.0, 1.0]), DT, armed=False)
    assert np.all(veh.pos_ned_m == 0.0)
    veh.step(np.array([0.0, 0.0, 1.0]), DT, armed=True)
    assert veh.pos_ned_m[2] == 0.0 and veh.on_ground


def test_vel_acc_feedforward_0x0c07_is_followed_exactly():
    """A setpoint consistent with the double integrator leaves no feedback term."""
    lim = Limits()
    veh = VehicleModel((0.0, 0.0, -5.0), lim)
    a_ff = np.array([0.5, -0.25, 0.0])
    for k in range(500):
        v_ref = a_ff * (k * DT)
        sp = parse_local_ned(0x0C07, 1, (0, 0, 0), tuple(v_ref), tuple(a_ff), 0.0)
        veh.step(veh.clip_command(track(sp, veh.pos_ned_m, veh.vel_ned_mps, lim)), DT, True)
    t = 500 * DT
    assert np.allclose(veh.pos_ned_m[:2], 0.5 * a_ff[:2] * t * t, atol=1e-9)


@pytest.mark.parametrize("mask", [0x0DF8, 0x0DC0, 0x0C00])
def test_position_setpoints_converge_without_overshoot_past_limits(mask):
    lim = Limits()
    veh = VehicleModel((0.0, 0.0, -5.0), lim)
    sp = parse_local_ned(mask, 1, (3.0, -2.0, -5.0), (0, 0, 0), (0, 0, 0), 0.0)
    for _ in range(250 * 15):
        veh.step(veh.clip_command(track(sp, veh.pos_ned_m, veh.vel_ned_mps, lim)), DT, True)
    assert np.allclose(veh.pos_ned_m, [3.0, -2.0, -5.0], atol=0.02)


def test_type_mask_bits_per_axis():
    sp = parse_local_ned(0x0DC7, 1, (9, 9, 9), (1, 2, 3), (0, 0, 0), 0.0)
    assert not sp.use_pos.any() and sp.use_vel.all() and not sp.use_acc.any()
    sp = parse_local_ned(0x0C3F, 1, (0, 0, 0), (0, 0, 0), (0.1, 0.2, 0.3), 0.0)
    assert sp.use_acc.all() and not sp.has_position


@pytest.mark.parametrize(
    "kwargs",
    [
        {"vel": (math.nan, 0, 0)},
        {"vel": (1e9, 0, 0)},
        {"frame": 12},
        {"mask": 0x0FFF},
        {"mask": 0x0DC7 | 0x200},
    ],
)
def test_bad_setpoints_raise(kwargs):
    args = {"mask": 0x0DC7, "frame": 1, "vel": (0.5, 0, 0)}
    args.update(kwargs)
    with pytest.raises(SetpointError):
        parse_local_ned(args["mask"], args["frame"], (0, 0, 0), args["vel"], (0, 0, 0), 0.0)


def test_nan_in_ignored_fields_is_fine():
    sp = parse_local_ned(0x0DC7, 1, (math.nan,) * 3, (0.5, 0, 0), (math.nan,) * 3, math.nan)
    assert sp.vel_ned_mps[0] == 0.5 and np.all(np.isfinite(sp.pos_ned_m))


def test_custom_mode_encoding():
    assert PX4.mode("OFFBOARD").custom_mode == 6 << 16
    assert PX4.mode("LOITER").custom_mode == 4 << 16 | 3 << 24
    assert PX4.mode("LAND").custom_mode == 4 << 16 | 6 << 24
    assert PX4.mode("TAKEOFF").custom_mode == 4 << 16 | 2 << 24
    assert PX4.mode_from_set_mode(1, 6, 0).name == "OFFBOARD"
    assert ARDUPILOT.mode_from_set_mode(1, 4, 0).name == "GUIDED"
    assert ARDUPILOT.mode("BRAKE").custom_mode == 17 and ARDUPILOT.mode("LAND").custom_mode == 9


def test_hold_setpoint_holds():
    lim = Limits()
    veh = VehicleModel((1.0, 2.0, -3.0), lim)
    sp = Setpoint.hold(veh.pos_ned_m.copy())
    veh.step(track(sp, veh.pos_ned_m, veh.vel_ned_mps, lim), DT, True)
    assert np.all(veh.pos_ned_m == [1.0, 2.0, -3.0])
