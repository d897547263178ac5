"""SetpointStream: time-stamped setpoints in local NED, and the type_mask combinations used.

The default combination is position + velocity + acceleration feed-forward (yaw and yaw
rate ignored), 0x0C00: PX4's offboard documentation lists it among the supported
SET_POSITION_TARGET_LOCAL_NED combinations and ArduPilot Copter's GUIDED mode accepts it.
With all three terms the autopilot's position loop has nothing to correct while the
vehicle follows the plan, and still pulls it back when it does not.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.fileio import write_atomic, write_json_atomic
from ras_mav.link import _protocol as protocol

FORMAT_TAG = "ras-mav.setpoints/1"

# Named type_mask combinations (a set bit means "ignore"); yaw and yaw rate always ignored.
_NO_YAW = protocol.IGNORE_YAW | protocol.IGNORE_YAW_RATE
TYPE_MASKS = {
    "position": _NO_YAW | protocol.IGNORE_VELOCITY | protocol.IGNORE_ACCELERATION,  # 0x0DF8
    "velocity": _NO_YAW | protocol.IGNORE_POSITION | protocol.IGNORE_ACCELERATION,  # 0x0DC7
    "position+velocity": _NO_YAW | protocol.IGNORE_ACCELERATION,  # 0x0DC0
    "velocity+acceleration": _NO_YAW | protocol.IGNORE_POSITION,  # 0x0C07
    "position+velocity+acceleration": _NO_YAW,  # 0x0C00
}
DEFAULT_TYPE_MASK = TYPE_MASKS["position+velocity+acceleration"]
FRAME_LOCAL_NED = protocol.MAV_FRAME_LOCAL_NED


@dataclass(frozen=True)
class VehicleLimits:
    """Per-axis horizontal limits of the vehicle (as PX4's MPC_ACC_HOR, MPC_XY_VEL_MAX)."""

    accel_max_mps2: float
    speed_max_mps: float


@dataclass
class SetpointStream:
    """M setpoints at a fixed rate: t_s (M,) from 0; pos_ned_m, vel_ned_mps, acc_ned_mps2
    (M, 3). The stream ends at rest at the plan's last state; `stretch` >= 1 is the uniform
    time scale applied to fit the vehicle's limits (1 = the plan's own timing)."""

    t_s: np.ndarray
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    acc_ned_mps2: np.ndarray
    type_mask: int = DEFAULT_TYPE_MASK
    frame: int = FRAME_LOCAL_NED
    rate_hz: float = 50.0
    stretch: float = 1.0
    reach_t_s: float = 0.0  # stream time at which the plan enters the target
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT_TAG,
            "frame": "MAV_FRAME_LOCAL_NED",
            "frame_id": self.frame,
            "type_mask": self.type_mask,
            "type_mask_hex": f"0x{self.type_mask:04X}",
            "type_mask_name": next((k for k, v in TYPE_MASKS.items() if v == self.type_mask), ""),
            "rate_hz": self.rate_hz,
            "stretch": self.stretch,
            "reach_t_s": self.reach_t_s,
            "duration_s": self.duration_s,
            "notes": list(self.notes),
            "t_s": self.t_s.tolist(),
            "pos_ned_m": self.pos_ned_m.tolist(),
            "vel_ned_mps": self.vel_ned_mps.tolist(),
            "acc_ned_mps2": self.acc_ned_mps2.tolist(),
        }

    def csv_text(self) -> str:
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(["t_s", "north_m", "east_m", "down_m", "vn_mps", "ve_mps", "vd_mps",
                    "an_mps2", "ae_mps2", "ad_mps2", "type_mask"])
        for k in range(len(self)):
            w.writerow([f"{self.t_s[k]:.6f}", *(f"{v:.9g}" for v in self.pos_ned_m[k]),
                        *(f"{v:.9g}" for v in self.vel_ned_mps[k]),
                        *(f"{v:.9g}" for v in self.acc_ned_mps2[k]), f"0x{self.type_mask:04X}"])
        return out.getvalue()

    def write_json(self, path: str | Path) -> Path:
        return write_json_atomic(path, self.to_dict())

    def write_csv(self, path: str | Path) -> Path:
        return write_atomic(path, self.csv_text())

    def write(self, path: str | Path) -> Path:
        """CSV for a .csv path, JSON otherwise; atomically either way."""
        return self.write_csv(path) if str(path).lower().endswith(".csv") else self.write_json(path)


