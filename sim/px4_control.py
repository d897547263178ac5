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
from .tracking import Setpoint, Terms
from .vec import ZERO3, Vec3, norm2_le, norm_limited, norm_lt
from .vehicle import VehicleModel

GRAVITY_MPS2 = 9.80665


_tan_of_deg: dict[float, float] = {}  # tan of the tilt limits met (a parameter: a few)


def tilt_accel_limit_mps2(tilt_max_deg: float, acc_down_mps2: float) -> float:
    """Horizontal acceleration the tilt limit allows at vertical acceleration ``acc_down``."""
    tan = _tan_of_deg.get(tilt_max_deg)
    if tan is None:
        tan = math.tan(math.radians(tilt_max_deg))
        if len(_tan_of_deg) < 64:
            _tan_of_deg[tilt_max_deg] = tan
    return max(GRAVITY_MPS2 - acc_down_mps2, 0.0) * tan


def _constrain_xy(pn: float, pe: float, fn: float, fe: float, limit: float) -> tuple[float, float]:
    """PX4 ControlMath::constrainXY on (position part, feed-forward): keep the position
    part, fill with the feed-forward."""
    tn, te = pn + fn, pe + fe
    if norm2_le(limit, tn, te):
        return tn, te
    if not norm_lt(limit, pn, pe):
        return norm_limited(pn, pe, limit)
    # largest s in [0, 1] with |v_pos + s v_ff| = limit (the dot products as numpy's)
    v_pos, v_ff = np.array((pn, pe)), np.array((fn, fe))
    a = float(v_ff @ v_ff)
    b = 2.0 * float(v_pos @ v_ff)
    c = float(v_pos @ v_pos) - limit * limit
    s = (-b + math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
    return pn + s * fn, pe + s * fe


class Px4Vehicle(VehicleModel):
    """Point mass whose horizontal acceleration follows the command through the attitude lag.

    No speed clip in the physics: PX4 limits the velocity *setpoint*, not the airframe.
    """

    def __init__(self, start_ned_m: tuple[float, float, float], params: Params) -> None:
        super().__init__(start_ned_m, params.limits)
        self.params = params

    def clip3(self, acc: Vec3) -> Vec3:
        lim = self.limits
        d = min(max(acc[2], -lim.accel_max_up_mps2), lim.accel_max_down_mps2)
        n, e = norm_limited(acc[0], acc[1], tilt_accel_limit_mps2(lim.tilt_max_deg, d))
        return (n, e, d)

    def advance(self, acc: Vec3, dt_s: float, armed: bool) -> None:
        if not armed and self.on_ground:
            self.vel3 = self.acc3 = ZERO3
            return
        an, ae, ad = acc
        roll_p = self.params["MC_ROLL_P"]
        if roll_p > 0.0:
            alpha = 1.0 - math.exp(-dt_s * roll_p)
            pn, pe, _ = self.acc3
            an = pn + alpha * (an - pn)
            ae = pe + alpha * (ae - pe)
        if self.on_ground and ad > 0.0:
            ad = 0.0
        self._integrate(an, ae, ad, dt_s)


class Px4PositionController:
    """PositionControl.cpp's cascade; keeps the velocity integrator between steps.

    ``accel`` / ``brake_accel`` (floats) are what the physics tick calls; ``track``, ``brake``
    and ``velocity_setpoint`` are the same on numpy arrays.
    """

    def __init__(self, params: Params) -> None:
        self.params = params
        self._vel_int = [0.0, 0.0, 0.0]
        self._gains_at: tuple[int, tuple[float, ...]] | None = None

    def reset(self) -> None:
        self._vel_int = [0.0, 0.0, 0.0]

    def _gains(self) -> tuple[float, ...]:
        """(pos_p, vel_p, vel_i, vel_d), each horizontal then vertical, rebuilt only when a
        parameter changed."""
        p = self.params
        if self._gains_at is not None and self._gains_at[0] == p.revision:
            return self._gains_at[1]
        gains = tuple(p[name] for name in (
            "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_Z_VEL_P_ACC",
            "MPC_XY_VEL_I_ACC", "MPC_Z_VEL_I_ACC", "MPC_XY_VEL_D_ACC", "MPC_Z_VEL_D_ACC"))
        self._gains_at = (p.revision, gains)
        return gains

    def velocity_setpoint(self, sp: Setpoint, veh: VehicleModel, auto: bool) -> np.ndarray:
        """PositionControl::_positionControl: P on position + v_ff, limited (xy as a norm)."""
        return np.array(self._velocity_setpoint(sp.terms, veh, auto, self._gains()))

    def _velocity_setpoint(self, t: Terms, veh: VehicleModel, auto: bool,
                           gains: tuple[float, ...]) -> Vec3:
        lim = veh.limits
        xy_p, z_p = gains[0], gains[1]
        (sn, se, sd), (un, ue, ud) = t.pos, t.use_pos
        n, e, d = veh.pos3
        pn = (sn - n) * xy_p if un else 0.0
        pe = (se - e) * xy_p if ue else 0.0
        pd = (sd - d) * z_p if ud else 0.0
        (fn, fe, fd), (wn, we, wd) = t.vel, t.use_vel
        fn, fe, fd = (fn if wn else 0.0), (fe if we else 0.0), (fd if wd else 0.0)
        v_xy_max = lim.speed_max_xy_mps
        if auto:
            v_xy_max = min(v_xy_max, self.params["MPC_XY_CRUISE"])
        vn, ve = _constrain_xy(pn, pe, fn, fe, v_xy_max)
        return (vn, ve, min(max(pd + fd, -lim.speed_max_up_mps), lim.speed_max_down_mps))

    def track(self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False) -> np.ndarray:
        """Commanded acceleration (NED, m/s^2) for one physics step."""
        return np.array(self.accel(sp, veh, dt_s, auto))

    def accel(self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False) -> Vec3:
        """track() on floats: the velocity PID, its limits and anti-windup."""
        lim = veh.limits
        gains = self._gains()
        _, _, p_xy, p_z, i_xy, i_z, d_xy, d_z = gains
        t = sp.terms
        sn, se, sd = self._velocity_setpoint(t, veh, auto, gains)
        (qn, qe, qd), (wn, we, wd) = t.use_pos, t.use_vel
        hn, he, hd = qn or wn, qe or we, qd or wd  # PX4: velocity control on these axes
        vi = self._vel_int
        vi[2] = min(max(vi[2], -GRAVITY_MPS2), GRAVITY_MPS2)
        vn, ve, vd = veh.vel3
        en, ee, ed = (sn - vn if hn else 0.0), (se - ve if he else 0.0), (sd - vd if hd else 0.0)
        mn, me, md = veh.acc3
        (fn, fe, fd), (un, ue, ud) = t.acc, t.use_acc
        an = (fn if un else 0.0) + ((en * p_xy + vi[0] - mn * d_xy) if hn else 0.0)
        ae = (fe if ue else 0.0) + ((ee * p_xy + vi[1] - me * d_xy) if he else 0.0)
        ad = (fd if ud else 0.0) + ((ed * p_z + vi[2] - md * d_z) if hd else 0.0)
        # vertical: MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX; stop integrating into the saturation
        acc_z = min(max(ad, -lim.accel_max_up_mps2), lim.accel_max_down_mps2)
        if acc_z != ad and ed * (ad - acc_z) > 0.0:
            ed = 0.0
        a_xy_max = tilt_accel_limit_mps2(lim.tilt_max_deg, acc_z)
        if auto:
            a_xy_max = min(a_xy_max, lim.accel_max_xy_mps2)
        xn, xe = norm_limited(an, ae, a_xy_max)
        # PX4's tracking anti-windup on the horizontal integrator
        k = 2.0 / p_xy
        en -= k * (an - xn)
        ee -= k * (ae - xe)
        vi[0] += en * i_xy * dt_s if hn else 0.0
        vi[1] += ee * i_xy * dt_s if he else 0.0
        vi[2] += ed * i_z * dt_s if hd else 0.0
        return (xn, xe, acc_z)

    def brake(self, veh: VehicleModel, dt_s: float) -> np.ndarray:
        """Hold's entry: drive the velocity to zero within the auto-mode limits."""
        return np.array(self.brake_accel(veh, dt_s))

    def brake_accel(self, veh: VehicleModel, dt_s: float) -> Vec3:
        return self.accel(_BRAKE, veh, dt_s, auto=True)


_BRAKE = Setpoint(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3, bool), np.ones(3, bool),
                  np.zeros(3, bool))
