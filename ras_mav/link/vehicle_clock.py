"""VehicleClock: the vehicle's time_boot_ms mapped onto the ground's monotonic clock.

vehicle_s = offset + rate * mono_s. The rate is the SITL's speed factor (given, or
estimated from the first and last samples kept); the offset is the least-delayed of the
recent samples (the largest vehicle_s - rate * mono_s), since a sample can only arrive
late, never early. A jump back in vehicle time by more than 1 s is a reboot: the samples
start over. Setpoints are scheduled on this clock.
"""

from __future__ import annotations

import threading
from collections import deque
from itertools import islice

from ras_mav.clock import WALL, Clock
from ras_mav.errors import LinkError

SAMPLES_KEPT = 400  # for the rate estimate
OFFSET_SAMPLES = 60  # the most recent samples the offset is taken from
REBOOT_JUMP_S = 1.0


class VehicleClock:
    """vehicle_s ≈ offset + rate * mono_s; rate is the speed factor (given or estimated)."""

    def __init__(self, rate: float | None = None, clock: Clock = WALL) -> None:
        self.given_rate = rate
        self.ground = clock
        self._samples: deque[tuple[float, float]] = deque(maxlen=SAMPLES_KEPT)
        self._lock = threading.Lock()
        self._added = 0  # samples added so far: the offset is cached until the next one
        self._offset_at: tuple[int, float, float] | None = None  # (added, rate, offset)

    def add(self, mono_s: float, vehicle_s: float) -> None:
        """One sample: the vehicle's time vehicle_s was received at ground time mono_s."""
        with self._lock:
            if self._samples and vehicle_s < self._samples[-1][1] - REBOOT_JUMP_S:
                self._samples.clear()  # the vehicle rebooted
            self._samples.append((mono_s, vehicle_s))
            self._added += 1

    @property
    def ready(self) -> bool:
        return len(self._samples) >= 2

    @property
    def rate(self) -> float:
        if self.given_rate:
            return self.given_rate
        with self._lock:
            if len(self._samples) < 2:
                return 1.0
            (w0, v0), (w1, v1) = self._samples[0], self._samples[-1]
        return (v1 - v0) / (w1 - w0) if w1 - w0 > 0.5 else 1.0

    def offset(self) -> float:
        """Cached per sample and rate: the offboard loop asks several times per setpoint."""
        rate = self.rate
        with self._lock:
            cached = self._offset_at
            if cached is not None and cached[0] == self._added and cached[1] == rate:
                return cached[2]
            n = len(self._samples)
            recent = list(islice(self._samples, max(0, n - OFFSET_SAMPLES), n))
            added = self._added
        if not recent:
            raise LinkError("no vehicle time yet (no LOCAL_POSITION_NED received)")
        offset = max(v - rate * w for w, v in recent)
        with self._lock:
            self._offset_at = (added, rate, offset)
        return offset

    def vehicle_at(self, mono_s: float) -> float:
        """The vehicle's time (s) when the ground's monotonic clock reads mono_s."""
        return self.offset() + self.rate * mono_s

    def now(self) -> float:
        """The vehicle's time now, s."""
        return self.vehicle_at(self.ground.monotonic_s())

    def mono_at(self, vehicle_s: float) -> float:
        """The ground monotonic time (s) at which the vehicle's clock reads vehicle_s."""
        return (vehicle_s - self.offset()) / self.rate

    def wall_s(self, vehicle_s: float) -> float:
        """How long vehicle_s of vehicle time lasts on the ground clock."""
        return vehicle_s / self.rate
