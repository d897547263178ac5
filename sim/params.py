"""The vehicle's parameters, served over the MAVLink PARAM protocol (all REAL32)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .vehicle import Limits


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    min_value: float
    max_value: float
    doc: str


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("MPC_ACC_HOR", 1.0, 0.05, 20.0, "horizontal accel limit per axis, m/s^2"),
    ParamSpec("MPC_XY_VEL_MAX", 1.0, 0.05, 20.0, "horizontal speed limit per axis, m/s"),
    ParamSpec("MPC_ACC_VERT", 2.0, 0.05, 20.0, "vertical accel limit, m/s^2"),
    ParamSpec("MPC_Z_VEL_MAX_UP", 1.5, 0.05, 10.0, "climb speed limit, m/s"),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.0, 0.05, 10.0, "descent speed limit, m/s"),
    ParamSpec("MPC_LAND_SPEED", 0.7, 0.05, 5.0, "descent speed in LAND, m/s"),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, 0.1, 100.0, "default takeoff height, m"),
    ParamSpec("COM_OF_LOSS_T", 1.0, 0.1, 60.0, "offboard setpoint loss timeout, s"),
    ParamSpec("COM_DISARM_LAND", 2.0, 0.0, 60.0, "auto-disarm delay after landing, s"),
    ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 60.0, "ArduPilot GUIDED velocity target timeout, s"),
)


class Params:
    """Parameter store; the vehicle reads its limits from here, so a PARAM_SET takes effect."""

    def __init__(self, limits: Limits) -> None:
        self._specs = {s.name: s for s in SPECS}
        self._values = {s.name: s.default for s in SPECS}
        self._values["MPC_ACC_HOR"] = limits.accel_max_xy_mps2
        self._values["MPC_XY_VEL_MAX"] = limits.speed_max_xy_mps
        self._values["MPC_ACC_VERT"] = limits.accel_max_z_mps2
        self._values["MPC_Z_VEL_MAX_UP"] = limits.speed_max_up_mps
        self._values["MPC_Z_VEL_MAX_DN"] = limits.speed_max_down_mps
        self.limits = limits
        self._apply()

    @property
    def names(self) -> list[str]:
        return [s.name for s in SPECS]

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def set(self, name: str, value: float) -> bool:
        """Set if known, finite and in range; returns whether the value changed."""
        spec = self._specs.get(name)
        if spec is None or not math.isfinite(value):
            return False
        if not spec.min_value <= value <= spec.max_value:
            return False
        self._values[name] = float(value)
        self._apply()
        return True

    def _apply(self) -> None:
        v = self._values
        self.limits.accel_max_xy_mps2 = v["MPC_ACC_HOR"]
        self.limits.speed_max_xy_mps = v["MPC_XY_VEL_MAX"]
        self.limits.accel_max_z_mps2 = v["MPC_ACC_VERT"]
        self.limits.speed_max_up_mps = v["MPC_Z_VEL_MAX_UP"]
        self.limits.speed_max_down_mps = v["MPC_Z_VEL_MAX_DN"]
