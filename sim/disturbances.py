"""Seeded disturbances: wind and gusts as an acceleration, measurement noise, actuator lag.

Everything is off by default. Each random stream comes from one ``numpy.random.SeedSequence``
so a run is reproducible from ``seed`` alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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


class Disturbances:
    """Stateful disturbance generator stepped with the physics."""

    def __init__(self, config: DisturbanceConfig) -> None:
        self.config = config
        gust_seq, noise_seq = np.random.SeedSequence(config.seed).spawn(2)
        self._gust_rng = np.random.default_rng(gust_seq)
        self._noise_rng = np.random.default_rng(noise_seq)
        self._gust_mps2 = np.zeros(2)
        self._wind_mps2 = np.array([config.wind_ne_mps2[0], config.wind_ne_mps2[1], 0.0])
        self._applied_mps2 = np.zeros(3)
        self._active = bool(np.any(self._wind_mps2) or config.gust_sigma_mps2 > 0.0
                            or config.pulse)
        self._t_s = 0.0

    def accel_mps2(self, dt_s: float) -> np.ndarray | None:
        """Disturbance acceleration for the next step, or None when there is none."""
        if not self._active:
            return None
        out = self._wind_mps2.copy()
        self._t_s += dt_s
        if self.config.pulse:
            t0, dur, n, e = self.config.pulse
            if t0 <= self._t_s < t0 + dur:
                out[:2] += (n, e)
        sigma = self.config.gust_sigma_mps2
        if sigma > 0.0:
            # exact discretisation of the OU process over dt_s
            phi = math.exp(-dt_s / self.config.gust_tau_s)
            self._gust_mps2 = phi * self._gust_mps2 + sigma * math.sqrt(
                1.0 - phi * phi
            ) * self._gust_rng.standard_normal(2)
            out[:2] += self._gust_mps2
        return out

    def lagged(self, cmd_mps2: np.ndarray, dt_s: float) -> np.ndarray:
        """Applied acceleration after the first-order actuator lag (identity when off)."""
        tau_s = self.config.lag_s
        if tau_s <= 0.0:
            return cmd_mps2
        alpha = 1.0 - math.exp(-dt_s / tau_s)
        self._applied_mps2 = self._applied_mps2 + alpha * (cmd_mps2 - self._applied_mps2)
        return self._applied_mps2

    def measure(
        self, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity as the vehicle reports them (noisy copies)."""
        c = self.config
        if c.noise_pos_m > 0.0:
            pos_ned_m = pos_ned_m + c.noise_pos_m * self._noise_rng.standard_normal(3)
        if c.noise_vel_mps > 0.0:
            vel_ned_mps = vel_ned_mps + c.noise_vel_mps * self._noise_rng.standard_normal(3)
        return pos_ned_m, vel_ned_mps
