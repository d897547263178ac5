"""Seeded disturbances: wind and gusts as an acceleration, measurement noise, actuator lag.

Everything is off by default. Each random stream comes from one ``numpy.random.SeedSequence``
so a run is reproducible from ``seed`` alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .vec import ZERO3, Vec3, vec3


@dataclass(frozen=True)
class DisturbanceConfig:
    """Disturbance settings; zero means off.

    wind_ne_mps2: constant horizontal acceleration disturbance (north, east), the force of a
        steady wind divided by mass. gust_sigma_mps2 / gust_tau_s: a first-order Gauss-Markov
        (Ornstein-Uhlenbeck) gust acceleration per horizontal axis with that stationary
        standard deviation and correlation time. noise_pos_m / noise_vel_mps: white Gaussian
        noise on reported position and velocity (the truth is never noisy). lag_s: time
        constant of a first-order lag between commanded and applied acceleration.
        pulse: (t_s, duration_s, north, east): a deterministic gust pulse, that acceleration
        from t_s to t_s + duration_s of simulated time since start (empty: none).
    """

    wind_ne_mps2: tuple[float, float] = (0.0, 0.0)
    gust_sigma_mps2: float = 0.0
    gust_tau_s: float = 2.0
    noise_pos_m: float = 0.0
    noise_vel_mps: float = 0.0
    lag_s: float = 0.0
    seed: int = 0
    pulse: tuple[float, ...] = ()


_DRAWS = 256  # normal draws taken from a stream at a time (the same sequence as one by one)


class _Normals:
    """A seeded stream of standard normals as floats, drawn from numpy in blocks."""

    def __init__(self, seq: np.random.SeedSequence) -> None:
        self._rng = np.random.default_rng(seq)
        self._buf: list[float] = []
        self._i = 0

    def take(self, n: int) -> list[float]:
        i = self._i
        if i + n > len(self._buf):
            self._buf = self._buf[i:] + self._rng.standard_normal(_DRAWS).tolist()
            i = 0
        self._i = i + n
        return self._buf[i:i + n]


class Disturbances:
    """Stateful disturbance generator stepped with the physics.

    ``accel3`` / ``lagged3`` / ``measure3`` (floats) are what the physics tick calls;
    ``accel_mps2``, ``lagged`` and ``measure`` are the same on numpy arrays (one state).
    """

    def __init__(self, config: DisturbanceConfig) -> None:
        self.config = config
        gust_seq, noise_seq = np.random.SeedSequence(config.seed).spawn(2)
        self._gust_normals = _Normals(gust_seq)
        self._noise_normals = _Normals(noise_seq)
        self._gust_mps2 = (0.0, 0.0)
        wn, we = (float(w) for w in config.wind_ne_mps2)
        self._wind_mps2: Vec3 = (wn, we, 0.0)
        self._applied_mps2: Vec3 = ZERO3
        self._active = bool(wn or we or config.gust_sigma_mps2 > 0.0 or config.pulse)
        self._t_s = 0.0

    def accel_mps2(self, dt_s: float) -> np.ndarray | None:
        """Disturbance acceleration for the next step, or None when there is none."""
        out = self.accel3(dt_s)
        return None if out is None else np.array(out)

    def accel3(self, dt_s: float) -> Vec3 | None:
        """accel_mps2 on floats."""
        if not self._active:
            return None
        n, e, d = self._wind_mps2
        self._t_s += dt_s
        if self.config.pulse:
            t0, dur, pn, pe = self.config.pulse
            if t0 <= self._t_s < t0 + dur:
                n += pn
                e += pe
        sigma = self.config.gust_sigma_mps2
        if sigma > 0.0:
            # exact discretisation of the OU process over dt_s
            phi = math.exp(-dt_s / self.config.gust_tau_s)
            k = sigma * math.sqrt(1.0 - phi * phi)
            z0, z1 = self._gust_normals.take(2)
            g0, g1 = self._gust_mps2
            g0, g1 = phi * g0 + k * z0, phi * g1 + k * z1
            self._gust_mps2 = (g0, g1)
            n += g0
            e += g1
        return (n, e, d)

    def lagged(self, cmd_mps2: np.ndarray, dt_s: float) -> np.ndarray:
        """Applied acceleration after the first-order actuator lag (identity when off)."""
        if self.config.lag_s <= 0.0:
            return cmd_mps2
        return np.array(self.lagged3(vec3(cmd_mps2), dt_s))

    def lagged3(self, cmd: Vec3, dt_s: float) -> Vec3:
        """lagged on floats."""
        tau_s = self.config.lag_s
        if tau_s <= 0.0:
            return cmd
        alpha = 1.0 - math.exp(-dt_s / tau_s)
        a0, a1, a2 = self._applied_mps2
        self._applied_mps2 = (a0 + alpha * (cmd[0] - a0), a1 + alpha * (cmd[1] - a1),
                              a2 + alpha * (cmd[2] - a2))
        return self._applied_mps2

    def measure(
        self, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity as the vehicle reports them (noisy copies)."""
        c = self.config
        if c.noise_pos_m > 0.0:
            pos_ned_m = np.array(self._noisy(vec3(pos_ned_m), c.noise_pos_m))
        if c.noise_vel_mps > 0.0:
            vel_ned_mps = np.array(self._noisy(vec3(vel_ned_mps), c.noise_vel_mps))
        return pos_ned_m, vel_ned_mps

    def measure3(self, pos: Vec3, vel: Vec3) -> tuple[Vec3, Vec3]:
        """measure on floats."""
        c = self.config
        if c.noise_pos_m > 0.0:
            pos = self._noisy(pos, c.noise_pos_m)
        if c.noise_vel_mps > 0.0:
            vel = self._noisy(vel, c.noise_vel_mps)
        return pos, vel

    def _noisy(self, x: Vec3, sigma: float) -> Vec3:
        z0, z1, z2 = self._noise_normals.take(3)
        return (x[0] + sigma * z0, x[1] + sigma * z1, x[2] + sigma * z2)
