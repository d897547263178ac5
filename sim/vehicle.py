"""The vehicle: a 3-axis double integrator in local NED under acceleration and speed limits.

No I/O and no modes here; the flight controller (autopilot.py) decides the commanded
acceleration and this module integrates it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


class VehicleModel:
    """Exact zero-order-hold double integrator: p' = p + v dt + a dt^2 / 2, v' = v + a dt.

    The applied acceleration is held constant over a step, so sampling the model at the
    physics rate introduces no integration error. The speed envelope is enforced by
    shrinking that step's acceleration so the velocity lands inside it, which keeps the
    update exact. The ground (down >= 0) stops descent and, while disarmed, all motion.
    """

    def __init__(self, start_ned_m: tuple[float, float, float], limits: Limits) -> None:
        self.limits = limits
        self.pos_ned_m = np.array(start_ned_m, dtype=float)
        self.pos_ned_m[2] = min(self.pos_ned_m[2], GROUND_D_M)
        self.vel_ned_mps = np.zeros(3)
        self.acc_ned_mps2 = np.zeros(3)

    @property
    def on_ground(self) -> bool:
        return bool(self.pos_ned_m[2] >= GROUND_D_M - 1e-3)

    def clip_command(self, acc_cmd_mps2: np.ndarray) -> np.ndarray:
        """Commanded acceleration limited to the actuator envelope."""
        lo, hi = self.limits.accel_bounds_mps2()
        return np.clip(acc_cmd_mps2, lo, hi)

    def step(self, acc_mps2: np.ndarray, dt_s: float, armed: bool) -> None:
        """Advance by ``dt_s`` with acceleration ``acc_mps2`` held constant."""
        if not armed and self.on_ground:
            self.vel_ned_mps[:] = 0.0
            self.acc_ned_mps2[:] = 0.0
            return
        lo, hi = self.limits.speed_bounds_mps()
        v = self.vel_ned_mps
        a = np.clip(acc_mps2, (lo - v) / dt_s, (hi - v) / dt_s)
        if self.on_ground and a[2] > 0.0:
            a[2] = 0.0
        self.pos_ned_m = self.pos_ned_m + v * dt_s + 0.5 * a * dt_s * dt_s
        self.vel_ned_mps = v + a * dt_s
        self.acc_ned_mps2 = a
        if self.pos_ned_m[2] > GROUND_D_M:
            self.pos_ned_m[2] = GROUND_D_M
            self.vel_ned_mps[2] = min(self.vel_ned_mps[2], 0.0)
