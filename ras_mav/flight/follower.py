"""PathFollower: the ground-side PI term that steers the vehicle back onto the planned path.

Pure: the compiled stream plus a measured position (at a stream time) in, a horizontal
correction (NED, m) out. It is added to every streamed setpoint on top of the autopilot's
own position loop. Path following, not time tracking: the error is to the nearest planned
point within the last WINDOW_S before the measurement (and a little after), so a vehicle
that runs late (link delay, a slow start) is steered back onto the path, never pulled
towards where the plan is by now, which would cut corners into boxes (measured: 50 ms of
delay each way made the time-tracking PI clip a box corner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ras_mav.setpoints import SetpointStream


@dataclass(frozen=True)
class FollowerGains:
    kp: float = 0.3  # per unit error (on top of the autopilot's)
    ki_per_s: float = 0.2
    max_m: float = 0.5  # clip of the correction and of the integral's share
    window_s: float = 1.0  # how far back along the plan the nearest point is looked for
    ahead_s: float = 0.1  # and how far ahead
    # robust flight's acceleration correction (accel_correction), m/s² per m and per m/s
    acc_p_per_s2: float = 2.0
    acc_d_per_s: float = 2.0
    acc_max_mps2: float = 0.6  # its clip, per axis


class PathFollower:
    """PI on the horizontal error from the measured position to the planned path."""

    def __init__(self, stream: SetpointStream, gains: FollowerGains = FollowerGains(),
                 integral: np.ndarray | None = None, last_t_s: float | None = None) -> None:
        self.stream, self.gains = stream, gains
        self._integral = np.zeros(3) if integral is None else np.array(integral, float)
        self._last_t_s = last_t_s

    def carried_to(self, stream: SetpointStream) -> PathFollower:
        """A follower on `stream` (a splice of this one's) that keeps this one's integral, so
        that the correction stays continuous across the splice."""
        return PathFollower(stream, self.gains, self._integral, self._last_t_s)

    def planned_at(self, t_stream_s: float) -> np.ndarray:
        """The planned position (3,) at stream time t, linear between setpoints."""
        s = self.stream
        return np.array([np.interp(t_stream_s, s.t_s, s.pos_ned_m[:, i]) for i in range(3)])

    def track_error_m(self, t_stream_s: float, pos_ned_m: np.ndarray) -> float:
        """Distance from the measured position to where the plan is at that time."""
        return float(np.linalg.norm(self.planned_at(t_stream_s) - pos_ned_m))

    def path_error(self, t_stream_s: float, pos_ned_m: np.ndarray) -> np.ndarray:
        """Horizontal error (3,), down component 0, from pos to the nearest planned point in
        [t - window_s, t + ahead_s] (to the planned point at t if that window is empty)."""
        s, g = self.stream, self.gains
        lo = int(np.searchsorted(s.t_s, t_stream_s - g.window_s))
        hi = int(np.searchsorted(s.t_s, t_stream_s + g.ahead_s, side="right"))
        if hi <= lo:
            err = self.planned_at(t_stream_s) - pos_ned_m
        else:
            d = s.pos_ned_m[lo:hi, :2] - pos_ned_m[:2]
            k = int(np.argmin(np.einsum("ij,ij->i", d, d)))
            err = np.append(d[k], 0.0)
        err[2] = 0.0
        return err

    def correction(self, t_stream_s: float, pos_ned_m: np.ndarray) -> np.ndarray:
        """The PI correction (3,) for a measurement at stream time t; the integral advances
        only when t does (the same measurement twice integrates once)."""
        g = self.gains
        err = self.path_error(t_stream_s, pos_ned_m)
        if self._last_t_s is not None and t_stream_s > self._last_t_s:
            bound = g.max_m / g.ki_per_s
            self._integral = np.clip(self._integral + err * (t_stream_s - self._last_t_s),
                                     -bound, bound)
        self._last_t_s = t_stream_s
        return np.clip(g.kp * err + g.ki_per_s * self._integral, -g.max_m, g.max_m)


def accel_correction(gains: FollowerGains, ref_pos_ned_m: np.ndarray,
                     ref_vel_ned_mps: np.ndarray, pos_ned_m: np.ndarray,
                     vel_ned_mps: np.ndarray) -> np.ndarray:
    """Robust flight's horizontal PD on the acceleration feed-forward (3,), down 0: PX4's
    velocity loop (MPC_XY_VEL_P_ACC 1.8) answers a gust slowly, and a correction of the
    position setpoint reaches the acceleration only through it; this one acts on the
    acceleration directly and halves the gust's tracking error in the model
    (docs/robust-flight.md §3). Clipped at acc_max_mps2 per axis."""
    g = gains
    a = (g.acc_p_per_s2 * (np.asarray(ref_pos_ned_m, float) - pos_ned_m)
         + g.acc_d_per_s * (np.asarray(ref_vel_ned_mps, float) - vel_ned_mps))
    a[2] = 0.0
    return np.clip(a, -g.acc_max_mps2, g.acc_max_mps2)
