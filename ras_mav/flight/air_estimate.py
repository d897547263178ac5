"""The air as a hover shows it, against the air the mission declared.

Before the transit the vehicle holds its hover point for HOVER_S (vehicle seconds) in
offboard, with robust flight's acceleration correction. Two things of the air show there
(docs/robust-flight.md §11):

- **position noise**: white noise on each reported position makes the second difference of
  consecutive samples p[k+1] - 2 p[k] + p[k-1] carry 6 sigma_n² of variance, where the
  motion adds only a dt² (1 mm at 1 m/s² and 30 Hz): sigma_n = rms(second differences) / √6.
- **gust**: the hover's scatter about the hold point (less the samples' own noise) and its
  speeds are the closed loop's answer to the gust; the loop model (robust/tube.py) gives
  their stationary std per unit gust std, so each gives gust = rms / that std, and the two
  are pooled (mean of squares: the speed decorrelates faster than the position, so it
  halves the spread of a short hover's estimate; measured on sim's PX4 cascade, 40 seeded
  6 s hovers in moderate air: 5-95 % 0.10-0.31 m/s² from the position alone, 0.14-0.26
  pooled). Conservative: the scatter includes any mean offset (the wind's transient), the
  speed any noise of the reported velocity.

The constant wind is held by the autopilot's velocity integrator in a hover (no position
error, and the reported attitude shows the whole acceleration), and the actuator lag needs
a manoeuvre: both stay as declared. Pure: states in, an AirEstimate out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ras_mav.robust import Air, Loop
from ras_mav.robust.tube import gust_response

HOVER_S = 6.0  # vehicle seconds the vehicle holds its hover point before the transit
SETTLE_S = 1.5  # the first part is not judged: the takeoff's and the mode switch's transient
NOISE_TOL, NOISE_FLOOR_M = 1.5, 0.005  # stronger than declared beyond tol x declared + floor
GUST_TOL, GUST_FLOOR_MPS2 = 1.5, 0.05
MIN_SAMPLES = 30


@dataclass(frozen=True)
class AirEstimate:
    samples: int
    noise_pos_m: float  # measured position noise std per axis
    gust_mps2: float  # measured gust std per axis
    scatter_m: float  # rms per axis of the reported position about the hold point
    declared: Air
    air: Air  # the declared air, its noise and gust raised to the measured ones if stronger
    stronger: bool  # a measured part exceeds the declared beyond its tolerance

    def describe(self) -> str:
        what = (f"air in a {self.samples}-sample hover: position noise {self.noise_pos_m:.3f} m, "
                f"gust {self.gust_mps2:.2f} m/s² (scatter {self.scatter_m:.3f} m)")
        if not self.stronger:
            return (f"{what}: within the declared {self.declared.level} air (noise "
                    f"{self.declared.noise_pos_m:g} m, gust {self.declared.gust_mps2:g} m/s²)")
        return (f"{what}: stronger than the declared {self.declared.level} air (noise "
                f"{self.declared.noise_pos_m:g} m, gust {self.declared.gust_mps2:g} m/s²)")


def noise_std_m(t_s: np.ndarray, pos_m: np.ndarray) -> float:
    """Position noise std per axis from second differences of evenly spaced samples
    (t_s (K,), pos_m (K, A)); spacings off the median by more than half are left out."""
    if len(t_s) < 3:
        return 0.0
    dt = np.diff(t_s)
    med = float(np.median(dt))
    even = (np.abs(dt[1:] - med) <= 0.5 * med) & (np.abs(dt[:-1] - med) <= 0.5 * med)
    d2 = (pos_m[2:] - 2.0 * pos_m[1:-1] + pos_m[:-2])[even]
    return math.sqrt(float(np.mean(d2**2)) / 6.0) if len(d2) else 0.0


def estimate_air(t_s: np.ndarray, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray,
                 hold_ned_m: np.ndarray, declared: Air, loop: Loop) -> AirEstimate | None:
    """The air from a hover's reported states (t_s (K,) vehicle s, pos_ned_m and
    vel_ned_mps (K, 3)) at the hold point (3,), the first SETTLE_S left out; None with
    fewer than MIN_SAMPLES."""
    t = np.asarray(t_s, float)
    keep = t >= t[0] + SETTLE_S if len(t) else np.zeros(0, bool)
    t, p = t[keep], np.asarray(pos_ned_m, float)[keep, :2]
    if len(t) < MIN_SAMPLES:
        return None
    v = np.asarray(vel_ned_mps, float)[keep, :2]
    noise = noise_std_m(t, p)
    scatter = math.sqrt(float(np.mean((p - np.asarray(hold_ned_m, float)[:2]) ** 2)))
    k_pos, k_vel, k_noise = gust_response(loop, declared.gust_tau_s)
    true_ms = scatter**2 - noise**2 - (k_noise * noise) ** 2
    from_pos = math.sqrt(max(0.0, true_ms)) / k_pos
    from_vel = math.sqrt(float(np.mean(v**2))) / k_vel
    gust = math.sqrt(0.5 * (from_pos**2 + from_vel**2))
    stronger = (noise > NOISE_TOL * declared.noise_pos_m + NOISE_FLOOR_M
                or gust > GUST_TOL * declared.gust_mps2 + GUST_FLOOR_MPS2)
    air = declared
    if stronger:
        air = replace(declared, level="measured",
                      noise_pos_m=max(declared.noise_pos_m, round(noise, 4)),
                      gust_mps2=max(declared.gust_mps2, round(gust, 3)))
    return AirEstimate(len(t), noise, gust, scatter, declared, air, stronger)
