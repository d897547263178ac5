"""The autopilot's own modes as flight laws: hold, takeoff, land, return, altitude.

Each keeps its target (a hold position, a takeoff height, the return height) and turns it
into a commanded acceleration through the vehicle's controller, with the auto-mode limits.
The flight controller (autopilot.py) decides which mode runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from . import persona as P
from .params import Params
from .tracking import Setpoint
from .vec import Vec3, norm_lt
from .vehicle import VehicleModel

REST_SPEED_MPS = 0.02
TAKEOFF_TOL_M = 0.1
RTL_TOL_M = 0.2


class Controller(Protocol):
    """The vehicle's tracking law, on floats (the physics tick's form)."""

    def reset(self) -> None: ...

    def accel(self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False) -> Vec3: ...

    def brake_accel(self, veh: VehicleModel, dt_s: float) -> Vec3: ...


class AutoModes:
    """Targets and laws of the modes the autopilot flies by itself."""

    def __init__(self, vehicle: VehicleModel, params: Params, controller: Controller) -> None:
        self.vehicle = vehicle
        self.params = params
        self.ctl = controller
        self.hold: Setpoint | None = None
        self._braking = False
        self._takeoff_d_m = 0.0
        self._rtl_d_m = 0.0
        # setpoints built from the hold target, kept while it and their parameter stay
        self._derived: tuple[str, Setpoint | None, float, Setpoint] | None = None

    def enter(self, behaviour: str) -> None:
        """Set the new mode's target from where the vehicle is now."""
        pos = self.vehicle.pos_ned_m
        if behaviour == P.HOLD:
            self.start_hold()
        elif behaviour == P.LAND:
            self.hold = Setpoint.hold(np.array([*pos[:2], 0.0]))
        elif behaviour == P.RTL:
            # PX4 rtl: climb to RTL_RETURN_ALT first (never descend), then fly home and land
            self._rtl_d_m = min(float(pos[2]), -self.params["RTL_RETURN_ALT"])
            self.hold = Setpoint.hold(np.array([*pos[:2], self._rtl_d_m]))
        elif behaviour == P.ALTCTL:
            self.hold = Setpoint.hold(pos.copy())

    def start_hold(self) -> None:
        """Brake to rest, then hold where the vehicle stopped."""
        self._braking = True
        self.hold = None

    def start_takeoff(self, height_m: float) -> Setpoint:
        self._takeoff_d_m = -abs(height_m)
        self.hold = Setpoint.hold(np.array([*self.vehicle.pos_ned_m[:2], self._takeoff_d_m]))
        self._braking = False
        return self.hold

    def takeoff_done(self) -> bool:
        veh = self.vehicle
        return abs(veh.pos3[2] - self._takeoff_d_m) < TAKEOFF_TOL_M and abs(veh.vel3[2]) < 0.1

    def _track(self, sp: Setpoint, dt_s: float) -> Vec3:
        return self.ctl.accel(sp, self.vehicle, dt_s, True)

    def _derived_setpoint(self, kind: str, value: float, build: Callable[[], Setpoint]
                          ) -> Setpoint:
        """The setpoint `build` makes from the hold target (and `value`), built once for
        them rather than every physics step."""
        d = self._derived
        if d is None or d[0] != kind or d[1] is not self.hold or d[2] != value:
            d = self._derived = (kind, self.hold, value, build())
        return d[3]

    def hold_accel(self, dt_s: float) -> Vec3:
        veh = self.vehicle
        if self._braking:
            if max(abs(v) for v in veh.vel3) > REST_SPEED_MPS:
                return self.ctl.brake_accel(veh, dt_s)
            self._braking = False
            self.hold = Setpoint.hold(veh.pos_ned_m)
        if self.hold is None:
            self.hold = Setpoint.hold(veh.pos_ned_m)
        return self._track(self.hold, dt_s)

    def takeoff_accel(self, dt_s: float) -> Vec3:
        if self.hold is None:
            self.start_takeoff(-self._takeoff_d_m)
        assert self.hold is not None
        return self._track(self.hold, dt_s)

    def land_accel(self, dt_s: float) -> Vec3:
        veh = self.vehicle
        if self.hold is None:
            self.hold = Setpoint.hold(np.array([*veh.pos3[:2], 0.0]))
        hold, speed = self.hold, self.params["MPC_LAND_SPEED"]
        sp = self._derived_setpoint("land", speed, lambda: Setpoint(
            hold.pos_ned_m,
            np.array([0.0, 0.0, speed]),
            np.zeros(3),
            np.array([True, True, False]),
            np.array([False, False, True]),
            np.zeros(3, bool),
        ))
        return self._track(sp, dt_s)

    def rtl_home(self) -> bool:
        """Return has climbed and reached home at rest: time to land."""
        n, e, d = self.vehicle.pos3
        return (d <= self._rtl_d_m + RTL_TOL_M and norm_lt(RTL_TOL_M, n, e)
                and norm_lt(0.1, *self.vehicle.vel3))

    def rtl_accel(self, dt_s: float) -> Vec3:
        veh = self.vehicle
        if veh.pos3[2] > self._rtl_d_m + RTL_TOL_M:  # still climbing: hold north/east
            if self.hold is None:
                self.hold = Setpoint.hold(np.array([*veh.pos3[:2], self._rtl_d_m]))
            return self._track(self.hold, dt_s)
        rtl_d_m = self._rtl_d_m
        return self._track(self._derived_setpoint(
            "home", rtl_d_m, lambda: Setpoint.hold(np.array([0.0, 0.0, rtl_d_m]))), dt_s)

    def altctl_accel(self, dt_s: float) -> Vec3:
        """Altitude with centred sticks: hold the height, no horizontal control (coast)."""
        if self.hold is None:
            self.hold = Setpoint.hold(self.vehicle.pos_ned_m)
        hold = self.hold

        def build() -> Setpoint:
            z = np.zeros(3)
            axes = np.array([False, False, True])
            return Setpoint(hold.pos_ned_m, z, z, axes, np.zeros(3, bool), np.zeros(3, bool))

        return self._track(self._derived_setpoint("altctl", 0.0, build), dt_s)
