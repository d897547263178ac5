"""``--vehicle px4``: PX4's multicopter position controller over a vehicle with tilt dynamics.

The controller follows PX4's mc_pos_control ``PositionControl.cpp`` (v1.14-v1.16):
position P (``MPC_XY_P``, ``MPC_Z_P``) plus the feed-forward velocity; the horizontal velocity
setpoint limited as a *norm* by ``MPC_XY_VEL_MAX`` (position part first, as
``ControlMath::constrainXY``), the vertical one by ``MPC_Z_VEL_MAX_UP/DN``; a velocity PID
(``MPC_XY_VEL_P/I/D_ACC``, ``MPC_Z_VEL_P/I/D_ACC``, D on the measured acceleration) plus the
feed-forward acceleration; the tilt limit ``MPC_TILTMAX_AIR`` (horizontal acceleration at
most (g - a_up) tan(tilt)) with PX4's tracking anti-windup (gain 2 / MPC_XY_VEL_P_ACC) and the
vertical integrator clamp. In auto modes (hold, takeoff, land, return) the horizontal speed
is also held to ``MPC_XY_CRUISE`` and the acceleration to ``MPC_ACC_HOR``, standing in for
the flight tasks' trajectory generator. The vehicle answers the commanded horizontal
acceleration through a first-order attitude response with time constant 1 / ``MC_ROLL_P``
(mc_att_control); thrust (vertical) is immediate.
"""

from __future__ import annotations

import math

import numpy as np

from .params import Params
from .tracking import Setpoint
from .vehicle import GROUND_D_M, VehicleModel

GRAVITY_MPS2 = 9.80665


def _norm_limited(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit or n == 0.0 else v * (limit / n)


def _constrain_xy(v_pos: np.ndarray, v_ff: np.ndarray, limit: float) -> np.ndarray:
    """PX4 ControlMath::constrainXY: keep the position part, fill with the feed-forward."""
    total = v_pos + v_ff
    if float(np.linalg.norm(total)) <= limit:
        return total
    if float(np.linalg.norm(v_pos)) >= limit:
        return _norm_limited(v_pos, limit)
    # largest s in [0, 1] with |v_pos + s v_ff| = limit
    a = float(v_ff @ v_ff)
    b = 2.0 * float(v_pos @ v_ff)
    c = float(v_pos @ v_pos) - limit * limit
    s = (-b + math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
    return v_pos + s * v_ff


def tilt_accel_limit_mps2(tilt_max_deg: float, acc_down_mps2: float) -> float:
    """Horizontal acceleration the tilt limit allows at vertical acceleration ``acc_down``."""
    return max(GRAVITY_MPS2 - acc_down_mps2, 0.0) * math.tan(math.radians(tilt_max_deg))


class Px4Vehicle(VehicleModel):
    """Point mass whose horizontal acceleration follows the command through the attitude lag.

    No speed clip in the physics: PX4 limits the velocity *setpoint*, not the airframe.
    """

    def __init__(self, start_ned_m: tuple[float, float, float], params: Params) -> None:
        super().__init__(start_ned_m, params.limits)
        self.params = params

    def clip_command(self, acc_cmd_mps2: np.ndarray) -> np.ndarray:
        lim = self.limits
        out = np.array(acc_cmd_mps2, dtype=float)
        out[2] = min(max(out[2], -lim.accel_max_up_mps2), lim.accel_max_down_mps2)
        out[:2] = _norm_limited(out[:2], tilt_accel_limit_mps2(lim.tilt_max_deg, out[2]))
        return out

    def step(self, acc_mps2: np.ndarray, dt_s: float, armed: bool) -> None:
        if not armed and self.on_ground:
            self.vel_ned_mps[:] = 0.0
            self.acc_ned_mps2[:] = 0.0
            return
        a = np.array(acc_mps2, dtype=float)
        roll_p = self.params["MC_ROLL_P"]
        if roll_p > 0.0:
            alpha = 1.0 - math.exp(-dt_s * roll_p)
            a[:2] = self.acc_ned_mps2[:2] + alpha * (a[:2] - self.acc_ned_mps2[:2])
        if self.on_ground and a[2] > 0.0:
            a[2] = 0.0
        v = self.vel_ned_mps
        self.pos_ned_m = self.pos_ned_m + v * dt_s + 0.5 * a * dt_s * dt_s
        self.vel_ned_mps = v + a * dt_s
        self.acc_ned_mps2 = a
        if self.pos_ned_m[2] > GROUND_D_M:
            self.pos_ned_m[2] = GROUND_D_M
            self.vel_ned_mps[2] = min(self.vel_ned_mps[2], 0.0)


class Px4PositionController:
    """PositionControl.cpp's cascade; keeps the velocity integrator between steps."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self._vel_int = np.zeros(3)
        self._gains_at: tuple[int, tuple[np.ndarray, ...]] | None = None

    def reset(self) -> None:
        self._vel_int = np.zeros(3)

    def _gains(self) -> tuple[np.ndarray, ...]:
        """(pos_p, vel_p, vel_i, vel_d) per axis, rebuilt only when a parameter changed (they
        are read twice per physics step; never modified in place)."""
        p = self.params
        if self._gains_at is not None and self._gains_at[0] == p.revision:
            return self._gains_at[1]
        pos_p = np.array([p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"]])
        vel_p = np.array([p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"]])
        vel_i = np.array([p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"]])
        vel_d = np.array([p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"]])
        self._gains_at = (p.revision, (pos_p, vel_p, vel_i, vel_d))
        return self._gains_at[1]

    def velocity_setpoint(self, sp: Setpoint, veh: VehicleModel, auto: bool) -> np.ndarray:
        """PositionControl::_positionControl: P on position + v_ff, limited (xy as a norm)."""
        lim = veh.limits
        pos_p = self._gains()[0]
        v_pos = np.where(sp.use_pos, (sp.pos_ned_m - veh.pos_ned_m) * pos_p, 0.0)
        v_ff = np.where(sp.use_vel, sp.vel_ned_mps, 0.0)
        v_xy_max = lim.speed_max_xy_mps
        if auto:
            v_xy_max = min(v_xy_max, self.params["MPC_XY_CRUISE"])
        v_sp = np.empty(3)
        v_sp[:2] = _constrain_xy(v_pos[:2], v_ff[:2], v_xy_max)
        v_sp[2] = min(max(v_pos[2] + v_ff[2], -lim.speed_max_up_mps), lim.speed_max_down_mps)
        return v_sp

    def track(self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False) -> np.ndarray:
        """Commanded acceleration (NED, m/s^2) for one physics step."""
        lim = veh.limits
        _, vel_p, vel_i, vel_d = self._gains()
        has_v = sp.use_pos | sp.use_vel
        v_sp = self.velocity_setpoint(sp, veh, auto)
        self._vel_int[2] = min(max(self._vel_int[2], -GRAVITY_MPS2), GRAVITY_MPS2)
        vel_err = np.where(has_v, v_sp - veh.vel_ned_mps, 0.0)
        acc_pid = vel_err * vel_p + self._vel_int - veh.acc_ned_mps2 * vel_d
        acc = np.where(sp.use_acc, sp.acc_ned_mps2, 0.0) + np.where(has_v, acc_pid, 0.0)
        # vertical: MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX; stop integrating into the saturation
        acc_z = min(max(acc[2], -lim.accel_max_up_mps2), lim.accel_max_down_mps2)
        if acc_z != acc[2] and vel_err[2] * (acc[2] - acc_z) > 0.0:
            vel_err[2] = 0.0
        acc[2] = acc_z
        a_xy_max = tilt_accel_limit_mps2(lim.tilt_max_deg, acc_z)
        if auto:
            a_xy_max = min(a_xy_max, lim.accel_max_xy_mps2)
        acc_xy = _norm_limited(acc[:2], a_xy_max)
        # PX4's tracking anti-windup on the horizontal integrator
        vel_err[:2] -= (2.0 / vel_p[0]) * (acc[:2] - acc_xy)
        acc[:2] = acc_xy
        self._vel_int += np.where(has_v, vel_err * vel_i * dt_s, 0.0)
        return acc

    def brake(self, veh: VehicleModel, dt_s: float) -> np.ndarray:
        """Hold's entry: drive the velocity to zero within the auto-mode limits."""
        z = np.zeros(3)
        off, on = np.zeros(3, bool), np.ones(3, bool)
        return self.track(Setpoint(z, z, z, off, on, off), veh, dt_s, auto=True)
