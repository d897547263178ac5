"""Discrete-time double integrator per axis: the paper's A and B (exact zero-order hold).

State x = [px, vx, py, vy] (field units, field units/s); input u = [ux, uy] (field units/s²).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class DoubleIntegrator:
    """x[k+1] = A x[k] + B u[k] with |u_i| <= u_max and |v_i| <= v_max per axis."""

    tau_s: float = 0.1
    u_max: float = 1.0
    v_max: float = 1.0

    @cached_property
    def A(self) -> np.ndarray:  # noqa: N802 - the paper's name
        t = self.tau_s
        return np.array([[1, t, 0, 0], [0, 1, 0, 0], [0, 0, 1, t], [0, 0, 0, 1]], dtype=float)

    @cached_property
    def B(self) -> np.ndarray:  # noqa: N802 - the paper's name
        t = self.tau_s
        h = 0.5 * t * t
        return np.array([[h, 0], [t, 0], [0, h], [0, t]], dtype=float)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One sample: state (4,) and input (2,) to the next state (4,)."""
        return self.A @ np.asarray(x, float) + self.B @ np.asarray(u, float)

    def rollout(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Inputs (N, 2) from x0 (4,) to states (N+1, 4), states[0] = x0.

        The exact zero-order hold by cumulative sums per axis (no per-step Python loop):
        v_k = v_0 + tau sum(u), p_{k+1} = p_k + tau v_k + u_k tau²/2.
        """
        inputs = np.asarray(inputs, float).reshape(-1, 2)
        x0 = np.asarray(x0, float)
        tau = self.tau_s
        states = np.empty((len(inputs) + 1, 4))
        for axis, (ip, iv) in enumerate(((0, 1), (2, 3))):
            u = inputs[:, axis]
            v = np.concatenate([[x0[iv]], x0[iv] + tau * np.cumsum(u)])
            dp = tau * v[:-1] + 0.5 * tau * tau * u
            states[:, ip] = np.concatenate([[x0[ip]], x0[ip] + np.cumsum(dp)])
            states[:, iv] = v
        return states

    def brake_inputs(self, v: np.ndarray) -> np.ndarray:
        """Deadbeat braking from velocity v (2,): full deceleration, then the exact remainder.

        Returns inputs (M, 2) after which the velocity is exactly zero on both axes; M is
        the fewest samples that can do it (ceil(|v| / (u_max tau)) on the slower axis).
        """
        v = np.asarray(v, float).copy()
        dv_max = self.u_max * self.tau_s
        steps = int(np.ceil(np.max(np.abs(v)) / dv_max - 1e-12)) if np.any(v) else 0
        out = np.zeros((steps, 2))
        for k in range(steps):
            dv = np.clip(-v, -dv_max, dv_max)
            out[k] = dv / self.tau_s
            v = v + dv
            v[np.abs(v) < 1e-15] = 0.0
        return out
