"""The vehicle: a 3-axis double integrator in local NED under acceleration and speed limits.

No I/O and no modes here; the flight controller (autopilot.py) decides the commanded
acceleration and this module integrates it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .vec import ZERO3, Vec3, vec3

GROUND_D_M = 0.0  # the ground plane: down = 0 at home altitude


@dataclass
class Limits:
    """Envelope of the vehicle, per axis (the paper's box constraints |u| <= a, |v| <= v).

    Horizontal limits apply to north and east separately; vertical ones to down.
    """

    accel_max_xy_mps2: float = 1.0
    speed_max_xy_mps: float = 1.0
    accel_max_up_mps2: float = 2.0  # PX4 MPC_ACC_UP_MAX
    accel_max_down_mps2: float = 2.0  # PX4 MPC_ACC_DOWN_MAX
    speed_max_up_mps: float = 1.5
    speed_max_down_mps: float = 1.0
    tilt_max_deg: float = 45.0  # PX4 MPC_TILTMAX_AIR; only the px4 vehicle uses it

    def accel_bounds_mps2(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.accel_max_xy_mps2
        lo = np.array([-a, -a, -self.accel_max_up_mps2])
        hi = np.array([a, a, self.accel_max_down_mps2])
        return lo, hi

    def speed_bounds_mps(self) -> tuple[np.ndarray, np.ndarray]:
        v = self.speed_max_xy_mps
        lo = np.array([-v, -v, -self.speed_max_up_mps])
        hi = np.array([v, v, self.speed_max_down_mps])
        return lo, hi


def clamp(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float (the same result, the sign of a zero included)."""
    m = x if x > lo else lo
    return m if m < hi else hi


class _Vec3View:
    """A float-triple attribute seen as a (3,) numpy array: a read-only copy (a write into it
    could not reach the state, so it raises rather than vanish); assigning sets the triple."""

    def __init__(self, field: str) -> None:
        self.field = field

    def __get__(self, obj: object, owner: type | None = None) -> np.ndarray:
        view = np.array(getattr(obj, self.field))
        view.flags.writeable = False
        return view

    def __set__(self, obj: object, value: np.ndarray) -> None:
        setattr(obj, self.field, vec3(value))


class VehicleModel:
    """Exact zero-order-hold double integrator: p' = p + v dt + a dt^2 / 2, v' = v + a dt.

    The applied acceleration is held constant over a step, so sampling the model at the
    physics rate introduces no integration error. The speed envelope is enforced by
    shrinking that step's acceleration so the velocity lands inside it, which keeps the
    update exact. The ground (down >= 0) stops descent and, while disarmed, all motion.

    The state is three float triples (``pos3``, ``vel3``, ``acc3``: the physics tick runs on
    floats, see vec.py); ``pos_ned_m``, ``vel_ned_mps`` and ``acc_ned_mps2`` are read-only
    numpy copies of them (assigning one sets the state).
    """

    def __init__(self, start_ned_m: tuple[float, float, float], limits: Limits) -> None:
        self.limits = limits
        n, e, d = vec3(start_ned_m)
        self.pos3: Vec3 = (n, e, min(d, GROUND_D_M))
        self.vel3: Vec3 = ZERO3
        self.acc3: Vec3 = ZERO3

    pos_ned_m = _Vec3View("pos3")
    vel_ned_mps = _Vec3View("vel3")
    acc_ned_mps2 = _Vec3View("acc3")

    @property
    def on_ground(self) -> bool:
        return self.pos3[2] >= GROUND_D_M - 1e-3

    def clip_command(self, acc_cmd_mps2: np.ndarray) -> np.ndarray:
        """Commanded acceleration limited to the actuator envelope."""
        return np.array(self.clip3(vec3(acc_cmd_mps2)))

    def clip3(self, acc: Vec3) -> Vec3:
        """clip_command on floats (the physics tick's form)."""
        lim = self.limits
        a = lim.accel_max_xy_mps2
        return (clamp(acc[0], -a, a), clamp(acc[1], -a, a),
                clamp(acc[2], -lim.accel_max_up_mps2, lim.accel_max_down_mps2))

    def step(self, acc_mps2: np.ndarray, dt_s: float, armed: bool) -> None:
        """Advance by ``dt_s`` with acceleration ``acc_mps2`` held constant."""
        self.advance(vec3(acc_mps2), dt_s, armed)

    def advance(self, acc: Vec3, dt_s: float, armed: bool) -> None:
        """step() on floats (the physics tick's form)."""
        if not armed and self.on_ground:
            self.vel3 = self.acc3 = ZERO3
            return
        lim = self.limits
        vmax, up, down = lim.speed_max_xy_mps, lim.speed_max_up_mps, lim.speed_max_down_mps
        vn, ve, vd = self.vel3
        an = clamp(acc[0], (-vmax - vn) / dt_s, (vmax - vn) / dt_s)
        ae = clamp(acc[1], (-vmax - ve) / dt_s, (vmax - ve) / dt_s)
        ad = clamp(acc[2], (-up - vd) / dt_s, (down - vd) / dt_s)
        if self.on_ground and ad > 0.0:
            ad = 0.0
        self._integrate(an, ae, ad, dt_s)

    def _integrate(self, an: float, ae: float, ad: float, dt_s: float) -> None:
        """The exact zero-order-hold update, then the ground."""
        n, e, d = self.pos3
        vn, ve, vd = self.vel3
        n = n + vn * dt_s + 0.5 * an * dt_s * dt_s
        e = e + ve * dt_s + 0.5 * ae * dt_s * dt_s
        d = d + vd * dt_s + 0.5 * ad * dt_s * dt_s
        vn = vn + an * dt_s
        ve = ve + ae * dt_s
        vd = vd + ad * dt_s
        if d > GROUND_D_M:
            d = GROUND_D_M
            vd = min(vd, 0.0)
        self.pos3 = (n, e, d)
        self.vel3 = (vn, ve, vd)
        self.acc3 = (an, ae, ad)
