"""Setpoints and the inner loop that tracks them.

A SET_POSITION_TARGET_LOCAL_NED type_mask is decoded per axis (PX4 honours the bits per
axis): position, velocity and acceleration feed-forward may be combined, e.g. 0x0DF8
position, 0x0DC7 velocity, 0x0C3F acceleration, 0x0DC0 position+velocity, 0x0C00
position+velocity+acceleration, 0x0C07 velocity+acceleration. The controller is a cascaded
P (position) / P (velocity) loop plus feed-forward; when the setpoint is consistent with a
double integrator within the limits, the feedback terms are zero and the vehicle follows
the feed-forward exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from .vec import Mask3, Vec3, vec3
from .vehicle import Limits, VehicleModel

FORCE_SET = mav2.POSITION_TARGET_TYPEMASK_FORCE_SET
IGNORE_YAW = mav2.POSITION_TARGET_TYPEMASK_YAW_IGNORE

FRAME_LOCAL_NED = mav2.MAV_FRAME_LOCAL_NED
# PX4 mavlink_receiver.cpp takes MAV_FRAME_BODY_NED velocity/acceleration and rotates it by
# the vehicle's yaw; this vehicle's yaw is always 0, so the rotation is the identity.
FRAME_BODY_NED = mav2.MAV_FRAME_BODY_NED
POS_LIMIT_M = 1.0e5
VEL_LIMIT_MPS = 100.0
ACC_LIMIT_MPS2 = 100.0

KP_POS_PER_S = 1.0
KV_VEL_PER_S = 4.0  # 4 * KP: the cascade is critically damped
BRAKE_FRACTION = 0.8  # of the accel limit, when planning to stop at a position target


class Terms(NamedTuple):
    """A setpoint's terms as floats and bools (what the physics tick reads)."""

    pos: Vec3
    vel: Vec3
    acc: Vec3
    use_pos: Mask3
    use_vel: Mask3
    use_acc: Mask3


def _mask3(values: np.ndarray) -> Mask3:
    x, y, z = np.asarray(values, dtype=bool).tolist()
    return (x, y, z)


class SetpointError(ValueError):
    """A setpoint that must not move the vehicle (NaN, out of range, unsupported)."""


@dataclass(frozen=True)
class Setpoint:
    """Per-axis targets; a mask entry is True where that term is used."""

    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    acc_ned_mps2: np.ndarray
    use_pos: np.ndarray
    use_vel: np.ndarray
    use_acc: np.ndarray
    yaw_rad: float | None = None

    @property
    def has_position(self) -> bool:
        return any(self.terms.use_pos)

    @cached_property
    def terms(self) -> Terms:
        """The terms as floats, read once (a setpoint's arrays are never changed in place)."""
        return Terms(vec3(self.pos_ned_m), vec3(self.vel_ned_mps), vec3(self.acc_ned_mps2),
                     _mask3(self.use_pos), _mask3(self.use_vel), _mask3(self.use_acc))

    @classmethod
    def hold(cls, pos_ned_m: np.ndarray) -> Setpoint:
        """A position-only setpoint, used for hold modes."""
        z = np.zeros(3)
        on, off = np.ones(3, bool), np.zeros(3, bool)
        return cls(np.array(pos_ned_m, float), z, z, on, off, off)


def _bits(type_mask: int, shift: int) -> Mask3:
    x, y, z = (not (type_mask >> (shift + i)) & 1 for i in range(3))
    return (x, y, z)


_MASK_BITS = 0x1FF  # the position, velocity and acceleration bits of a type_mask
_Uses = tuple[tuple[Mask3, Mask3, Mask3], tuple[np.ndarray, np.ndarray, np.ndarray]]
_masks: dict[int, _Uses] = {}


def _uses(type_mask: int) -> _Uses:
    """(use_pos, use_vel, use_acc) of a type_mask as bools and as (read-only) arrays,
    decoded once per mask (at most 512)."""
    key = type_mask & _MASK_BITS
    out = _masks.get(key)
    if out is None:
        bits = (_bits(key, 0), _bits(key, 3), _bits(key, 6))
        arrays = (np.array(bits[0]), np.array(bits[1]), np.array(bits[2]))
        for a in arrays:
            a.setflags(write=False)  # shared by every setpoint of this mask
        out = _masks[key] = bits, arrays
    return out


def _checked(name: str, values: tuple[float, float, float], used: Mask3, limit: float) -> Vec3:
    """The used values (finite, within ``limit``), zeros for the others."""
    out = [0.0, 0.0, 0.0]
    for i in range(3):
        if used[i]:
            v = float(values[i])
            if not (math.isfinite(v) and abs(v) <= limit):
                raise SetpointError(f"{name} field NaN or out of range")
            out[i] = v
    return (out[0], out[1], out[2])


def parse_local_ned(
    type_mask: int,
    frame: int,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw_rad: float,
) -> Setpoint:
    """Decode SET_POSITION_TARGET_LOCAL_NED fields; raise SetpointError if unusable."""
    if frame not in (FRAME_LOCAL_NED, FRAME_BODY_NED):
        raise SetpointError(f"frame {frame} unsupported (LOCAL_NED, BODY_NED)")
    if type_mask & FORCE_SET:
        raise SetpointError("force setpoints unsupported")
    (use_pos, use_vel, use_acc), use_arrays = _uses(type_mask)
    if not (any(use_pos) or any(use_vel) or any(use_acc)):
        raise SetpointError(f"type_mask 0x{type_mask:04X} uses no field")
    if frame == FRAME_BODY_NED and any(use_pos):
        raise SetpointError("BODY_NED position unsupported (velocity/acceleration only)")
    p = _checked("position", pos, use_pos, POS_LIMIT_M)
    v = _checked("velocity", vel, use_vel, VEL_LIMIT_MPS)
    a = _checked("acceleration", acc, use_acc, ACC_LIMIT_MPS2)
    yaw = None
    if not type_mask & IGNORE_YAW and math.isfinite(yaw_rad):
        yaw = float(yaw_rad)
    up, uv, ua = use_arrays
    sp = Setpoint(np.array(p), np.array(v), np.array(a), up, uv, ua, yaw)
    sp.__dict__["terms"] = Terms(p, v, a, use_pos, use_vel, use_acc)  # the cached property's
    return sp


def track(
    sp: Setpoint, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray, limits: Limits
) -> np.ndarray:
    """Commanded acceleration (before actuator limits) for one setpoint."""
    a_lo, a_hi = limits.accel_bounds_mps2()
    v_lo, v_hi = limits.speed_bounds_mps()
    err = np.where(sp.use_pos, sp.pos_ned_m - pos_ned_m, 0.0)
    # stop-able approach speed: never faster than braking at BRAKE_FRACTION of the limit
    a_brake = np.minimum(-a_lo, a_hi)
    approach = np.minimum(
        KP_POS_PER_S * np.abs(err), np.sqrt(2.0 * BRAKE_FRACTION * a_brake * np.abs(err))
    )
    v_des = np.where(sp.use_vel, sp.vel_ned_mps, 0.0) + np.sign(err) * approach
    v_des = np.clip(v_des, v_lo, v_hi)
    has_v = sp.use_pos | sp.use_vel
    acc = np.where(sp.use_acc, sp.acc_ned_mps2, 0.0)
    acc = acc + np.where(has_v, KV_VEL_PER_S * (v_des - vel_ned_mps), 0.0)
    return np.clip(acc, a_lo, a_hi)


def brake(vel_ned_mps: np.ndarray, limits: Limits, dt_s: float) -> np.ndarray:
    """Maximum deceleration to rest, ending exactly at zero velocity."""
    a_lo, a_hi = limits.accel_bounds_mps2()
    return np.clip(-vel_ned_mps / dt_s, a_lo, a_hi)


class IdealController:
    """Today's stiff per-axis tracker (``--vehicle ideal``): stateless, exact on a feasible plan."""

    def reset(self) -> None:
        """Nothing to reset: the ideal tracker keeps no state."""

    def track(self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False) -> np.ndarray:
        return track(sp, veh.pos_ned_m, veh.vel_ned_mps, veh.limits)

    def brake(self, veh: VehicleModel, dt_s: float) -> np.ndarray:
        return brake(veh.vel_ned_mps, veh.limits, dt_s)

    def accel(self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False) -> Vec3:
        return vec3(self.track(sp, veh, dt_s, auto))

    def brake_accel(self, veh: VehicleModel, dt_s: float) -> Vec3:
        return vec3(self.brake(veh, dt_s))
