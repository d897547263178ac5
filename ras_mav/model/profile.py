"""The one minimum-time (trapezoidal) profile: accelerate at a, cruise at v_max, brake to rest.

Used for route timing (`planning.route`), the obstacle-free per-axis bound
(`planning.milp.axis_lower_bound`) and straight-line transits: a path of length L flown from speed
s0 toward its end comes to rest at the end in the least time under |acceleration| <= a and
|speed| <= v_max. A negative s0 means moving away from the end (it first brakes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trapezoid:
    """Rest at `length_m` from speed s0: acceleration a, peak min(reachable, v_max), braking.

    Lengths and speeds in any consistent unit (field units or metres); s0 in [-v_max, v_max].
    """

    length: float
    s0: float
    a: float
    v_max: float

    @property
    def peak(self) -> float:
        """The highest speed on the profile (v_max when it cruises)."""
        s0 = min(self.s0, self.v_max)
        return min(math.sqrt(max(self.a * self.length + 0.5 * s0 * s0, 0.0)), self.v_max)

    @property
    def duration_s(self) -> float:
        """Fastest time from s0 to rest at the end."""
        a, vmax, s0 = self.a, self.v_max, min(self.s0, self.v_max)
        vp = math.sqrt(max(a * self.length + 0.5 * s0 * s0, 0.0))
        if vp <= vmax:
            return (vp - s0) / a + vp / a
        d_acc = (vmax * vmax - s0 * s0) / (2 * a)
        d_dec = vmax * vmax / (2 * a)
        return (vmax - s0) / a + (self.length - d_acc - d_dec) / vmax + vmax / a

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance, speed, acceleration) at times t_s (any shape), distance in [0, length].

        For s0 >= 0 (moving toward the end or at rest); a negative s0 has a duration only.
        """
        t = np.asarray(t_s, float)
        a, s0, vp = self.a, min(self.s0, self.v_max), self.peak
        t1 = (vp - s0) / a
        d1 = s0 * t1 + 0.5 * a * t1 * t1
        d3 = vp * vp / (2 * a)
        t2 = t1 + max(self.length - d1 - d3, 0.0) / vp if vp > 0 else t1
        tl = t - t2
        s = np.where(t <= t1, s0 * t + 0.5 * a * t * t, d1 + vp * (t - t1))
        s = np.where(t > t2, d1 + vp * (t2 - t1) + vp * tl - 0.5 * a * tl * tl, s)
        v = np.where(t <= t1, s0 + a * t, np.where(t > t2, np.maximum(vp - a * tl, 0.0), vp))
        acc = np.where(t < t1, a, np.where(t > t2, -a, 0.0))
        acc = np.where((t > t2) & (vp - a * tl <= 0.0), 0.0, acc)
        return np.clip(s, 0.0, self.length), v, acc


def min_time_to_rest(length: float, s0: float, a: float, v_max: float) -> float:
    """Fastest time to come to rest after `length` from speed s0 toward the end."""
    return Trapezoid(length, s0, a, v_max).duration_s


def interval_time(p: float, v: float, lo: float, hi: float, a: float, v_max: float) -> float:
    """Minimum time for one axis from (p, v) to rest inside [lo, hi] (continuous time)."""
    stop = p + v * abs(v) / (2 * a)
    if lo <= stop <= hi:
        return abs(v) / a
    goal = lo if stop < lo else hi
    d = goal - p
    toward = v if d > 0 else -v  # speed toward the goal (negative: moving away)
    return min_time_to_rest(abs(d), toward, a, v_max)
