"""Vehicle clock: wall time scaled by a speed factor, like PX4_SIM_SPEED_FACTOR."""

from __future__ import annotations

import time


class ScaledClock:
    """Vehicle seconds since start; runs ``speed`` times faster than the wall clock.

    All vehicle logic (physics, stream rates, timeouts, time_boot_ms) uses this clock, so a
    test at speed 5 sees the same behaviour in vehicle time as a flight at speed 1.
    """

    def __init__(self, speed: float = 1.0) -> None:
        if not speed > 0.0:
            raise ValueError(f"speed factor must be > 0, got {speed}")
        self.speed = float(speed)
        self._t0_wall_s = time.monotonic()

    def now_s(self) -> float:
        """Vehicle time in seconds."""
        return (time.monotonic() - self._t0_wall_s) * self.speed

    def wall_s(self, vehicle_dt_s: float) -> float:
        """Wall seconds that correspond to ``vehicle_dt_s`` of vehicle time."""
        return vehicle_dt_s / self.speed
