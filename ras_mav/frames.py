"""The map from the 5×5 field onto the vehicle's local NED frame (metres)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

AXES = ("north", "east", "south", "west")
_UNIT = {"north": (1.0, 0.0), "east": (0.0, 1.0), "south": (-1.0, 0.0), "west": (0.0, -1.0)}


@dataclass(frozen=True)
class FieldFrame:
    """Field (x, y) in field units -> local NED (north, east, down) in metres.

    ned = origin_ned_m + m_per_unit * (x * axis(x_axis) + y * axis(y_axis)), down = -alt_m.
    `explicit` says the mission wrote a [frame] table (required to fly a real endpoint).
    """

    m_per_unit: float = 1.0
    origin_ned_m: tuple[float, float] = (0.0, 0.0)
    x_axis: str = "east"
    y_axis: str = "north"
    alt_m: float = 2.0
    rate_hz: float = 50.0
    explicit: bool = False

    def __post_init__(self) -> None:
        if self.x_axis not in AXES or self.y_axis not in AXES:
            raise ValueError(f"axes must be among {AXES}")
        ax, ay = np.array(_UNIT[self.x_axis]), np.array(_UNIT[self.y_axis])
        if abs(float(ax @ ay)) > 1e-12:
            raise ValueError("x_axis and y_axis must be perpendicular")
        if not self.m_per_unit > 0 or not self.rate_hz > 0:
            raise ValueError("m_per_unit and rate_hz must be > 0")

    @property
    def matrix(self) -> np.ndarray:
        """(2, 2) M with [north, east] = M @ [x, y] * m_per_unit."""
        return np.column_stack([_UNIT[self.x_axis], _UNIT[self.y_axis]]) * self.m_per_unit

    def to_ned(self, xy: np.ndarray) -> np.ndarray:
        """Field positions (..., 2) -> NED positions (..., 3) in metres at the frame's altitude."""
        xy = np.asarray(xy, float)
        ne = xy @ self.matrix.T + np.asarray(self.origin_ned_m)
        down = np.full(xy.shape[:-1] + (1,), -self.alt_m)
        return np.concatenate([ne, down], axis=-1)

    def vec_to_ned(self, vxy: np.ndarray) -> np.ndarray:
        """Field vectors (velocity, acceleration) (..., 2) -> NED (..., 3), zero down."""
        vxy = np.asarray(vxy, float)
        ne = vxy @ self.matrix.T
        return np.concatenate([ne, np.zeros(vxy.shape[:-1] + (1,))], axis=-1)

    @cached_property
    def _inverse_t(self) -> np.ndarray:
        """inv(matrix).T, once per frame: the flight maps every measured state through it."""
        return np.linalg.inv(self.matrix).T

    def from_ned(self, ned: np.ndarray) -> np.ndarray:
        """NED positions (..., 3 or 2) -> field positions (..., 2)."""
        ne = np.asarray(ned, float)[..., :2] - np.asarray(self.origin_ned_m)
        return ne @ self._inverse_t

    def vec_from_ned(self, ned: np.ndarray) -> np.ndarray:
        """NED vectors (..., 3 or 2) -> field vectors (..., 2)."""
        return np.asarray(ned, float)[..., :2] @ self._inverse_t
