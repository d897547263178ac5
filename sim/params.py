"""The vehicle's parameters, served over the MAVLink PARAM protocol (all REAL32).

Names, meanings and (for ``--vehicle px4``) defaults follow PX4's parameter reference
(v1.14-v1.16: mc_pos_control_params.c / multicopter_*_params.c, navigator mission_params.c and
rtl_params.c, commander_params.c, mc_att_control_params.c). The ideal vehicle keeps the
paper's per-axis box (1 m/s, 1 m/s^2) and its softer vertical numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .vehicle import Limits


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float  # the ideal vehicle's default
    min_value: float
    max_value: float
    doc: str
    px4_default: float | None = None  # PX4's own default, used with --vehicle px4
    integer: bool = False


SPECS: tuple[ParamSpec, ...] = (
    # limits (mc_pos_control): MPC_ACC_HOR acts in auto modes only on PX4 (min 2 m/s^2)
    ParamSpec("MPC_ACC_HOR", 1.0, 0.05, 20.0, "accel limit: ideal per axis; px4 auto modes", 3.0),
    ParamSpec("MPC_XY_VEL_MAX", 1.0, 0.05, 20.0, "speed limit: ideal per axis; px4 norm", 12.0),
    ParamSpec("MPC_XY_CRUISE", 5.0, 0.05, 20.0, "auto-mode horizontal speed (px4), m/s"),
    ParamSpec("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0, "tilt limit (px4): offboard a = g tan(t), deg"),
    ParamSpec("MPC_ACC_UP_MAX", 2.0, 0.05, 15.0, "upward accel limit, m/s^2", 4.0),
    ParamSpec("MPC_ACC_DOWN_MAX", 2.0, 0.05, 15.0, "downward accel limit, m/s^2", 3.0),
    ParamSpec("MPC_Z_VEL_MAX_UP", 1.5, 0.05, 10.0, "climb speed limit, m/s", 3.0),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.0, 0.05, 10.0, "descent speed limit, m/s", 1.5),
    ParamSpec("MPC_LAND_SPEED", 0.7, 0.05, 5.0, "descent speed in LAND, m/s"),
    # PX4's cascaded position controller (PositionControl.cpp), px4 vehicle only
    ParamSpec("MPC_XY_P", 0.95, 0.0, 2.0, "horizontal position gain, 1/s"),
    ParamSpec("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5.0, "horizontal velocity P, 1/s"),
    ParamSpec("MPC_XY_VEL_I_ACC", 0.4, 0.0, 60.0, "horizontal velocity I, 1/s^2"),
    ParamSpec("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2.0, "horizontal velocity D"),
    ParamSpec("MPC_Z_P", 1.0, 0.1, 1.5, "vertical position gain, 1/s"),
    ParamSpec("MPC_Z_VEL_P_ACC", 4.0, 2.0, 15.0, "vertical velocity P, 1/s"),
    ParamSpec("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3.0, "vertical velocity I, 1/s^2"),
    ParamSpec("MPC_Z_VEL_D_ACC", 0.0, 0.0, 2.0, "vertical velocity D"),
    ParamSpec("MC_ROLL_P", 6.5, 0.0, 12.0, "attitude P (px4): tilt time constant 1/MC_ROLL_P"),
    # navigator / commander
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, 0.0, 100.0, "takeoff height; the minimum with the floor on"),
    ParamSpec("RTL_RETURN_ALT", 60.0, 0.0, 150.0, "Return climbs to this height first, m"),
    ParamSpec("COM_OF_LOSS_T", 1.0, 0.1, 60.0, "offboard setpoint loss timeout, s"),
    ParamSpec(
        "COM_OBL_RC_ACT", 5.0, 0.0, 7.0, "offboard loss action (PX4 numbering)", 0.0, integer=True
    ),
    ParamSpec("COM_DISARM_LAND", 2.0, 0.0, 60.0, "auto-disarm delay after landing, s"),
    ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 60.0, "ArduPilot GUIDED velocity target timeout, s"),
)

_LIMIT_FIELDS = (
    ("MPC_ACC_HOR", "accel_max_xy_mps2"),
    ("MPC_XY_VEL_MAX", "speed_max_xy_mps"),
    ("MPC_ACC_UP_MAX", "accel_max_up_mps2"),
    ("MPC_ACC_DOWN_MAX", "accel_max_down_mps2"),
    ("MPC_Z_VEL_MAX_UP", "speed_max_up_mps"),
    ("MPC_Z_VEL_MAX_DN", "speed_max_down_mps"),
    ("MPC_TILTMAX_AIR", "tilt_max_deg"),
)


def default_value(spec: ParamSpec, px4_vehicle: bool) -> float:
    if px4_vehicle and spec.px4_default is not None:
        return spec.px4_default
    return spec.default


class Params:
    """Parameter store; the vehicle reads its limits from here, so a PARAM_SET takes effect.

    ``limits``, when given, sets the starting limits (and is the object kept up to date);
    ``overrides`` any other starting values (``--param NAME=VALUE``), checked like a PARAM_SET.
    """

    def __init__(
        self,
        limits: Limits | None = None,
        px4_vehicle: bool = False,
        overrides: dict[str, float] | None = None,
    ) -> None:
        self._specs = {s.name: s for s in SPECS}
        self._values = {s.name: default_value(s, px4_vehicle) for s in SPECS}
        self.revision = 0  # counts the values set (users cache what they derive from them)
        if limits is not None:  # explicit limits (in-process API) win over the defaults
            for name, attr in _LIMIT_FIELDS:
                self._values[name] = float(getattr(limits, attr))
        self.limits = limits if limits is not None else Limits()
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise ValueError(f"param {name}={value:g}: unknown or out of range")
        self._apply()

    @property
    def names(self) -> list[str]:
        return [s.name for s in SPECS]

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def set(self, name: str, value: float) -> bool:
        """Set if known, finite and in range (integers whole); returns whether it was set."""
        spec = self._specs.get(name)
        if spec is None or not math.isfinite(value):
            return False
        if not spec.min_value <= value <= spec.max_value:
            return False
        if spec.integer and value != int(value):
            return False
        self._values[name] = float(value)
        self.revision += 1
        self._apply()
        return True

    def _apply(self) -> None:
        for name, attr in _LIMIT_FIELDS:
            setattr(self.limits, attr, self._values[name])
