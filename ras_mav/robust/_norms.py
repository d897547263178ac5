"""System norms of a stable StateSpace channel: L1 (peak-to-peak), step peak, and the
stationary variance under white noise (the H2 norm). Pure numpy/scipy."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from ras_mav.robust.closed_loop import StateSpace

HORIZON_DECAYS = 14.0  # integrate impulse responses over 14 slowest time constants (e^-14)
MAX_HORIZON_S = 900.0
BLOCK = 256


def _impulse(ss: StateSpace, x0: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """(K, outputs, columns) samples of C e^{At} x0 (x0 = B by default: the impulse
    response) and the step dt_s."""
    lam = ss.poles
    if not np.all(lam.real < 0):
        raise ValueError("the closed loop is unstable: no finite tube")
    slow = float(np.min(-lam.real))
    fast = float(np.max(np.abs(lam)))
    dt = min(0.01, 0.05 / fast)
    horizon = min(MAX_HORIZON_S, HORIZON_DECAYS / slow)
    blocks = int(np.ceil(horizon / dt / BLOCK)) or 1
    phi = expm(ss.A * dt)
    powers = np.empty((BLOCK, *ss.A.shape))  # phi^0 .. phi^(BLOCK-1)
    powers[0] = np.eye(ss.A.shape[0])
    for j in range(1, BLOCK):
        powers[j] = phi @ powers[j - 1]
    cp = np.einsum("oi,jik->jok", ss.C, powers)
    jump = phi @ powers[-1]
    x = (ss.B if x0 is None else np.asarray(x0, float).reshape(len(ss.A), -1)).copy()
    out = np.empty((blocks, BLOCK, ss.C.shape[0], x.shape[1]))
    for b in range(blocks):
        out[b] = np.einsum("jok,kw->jow", cp, x)
        x = jump @ x
    return out.reshape(blocks * BLOCK, *out.shape[2:]), dt


def l1_and_step_peak(ss: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """(outputs, inputs) arrays: the L1 norm ∫|h(t)| dt + |D| (the worst-case peak output
    for inputs bounded by 1 in magnitude: a bang-bang input aligned with sign h attains
    it), and the max over t of |step response| (the worst error when a constant input,
    a wind, switches on)."""
    h, dt = _impulse(ss)
    a = np.abs(h)
    l1 = dt * (a.sum(axis=0) - 0.5 * (a[0] + a[-1])) + np.abs(ss.D)
    s = np.cumsum(0.5 * (h[1:] + h[:-1]) * dt, axis=0)
    peak = np.maximum(np.abs(ss.D[None] + s).max(axis=0), np.abs(ss.D))
    return np.asarray(l1), np.asarray(peak)


def free_response_peak(ss: StateSpace, output: str, x0: np.ndarray, offset: float = 0.0) -> float:
    """max over t >= 0 of |offset + c e^{At} x0| for one output: a transient from a given
    state around a steady value."""
    h, _ = _impulse(ss, x0)
    return float(np.abs(offset + h[:, ss.outputs.index(output), 0]).max())


def stationary_std(ss: StateSpace, output: str, input_: str, intensity: float,
                   shaping_tau_s: float | None = None) -> float:
    """Std of `output` when `input_` is white noise of two-sided intensity `intensity`
    (units² s), or, with `shaping_tau_s`, a Gauss-Markov process of variance `intensity`
    and that correlation time. A white input's direct feedthrough D is counted as the
    variance of one held sample (`intensity` is then sigma² / rate, see tube.py)."""
    b = ss.B[:, [ss.inputs.index(input_)]]
    c, dvec = ss.row(output)
    dd = float(dvec[ss.inputs.index(input_)])
    if shaping_tau_s is not None:
        nx = ss.A.shape[0]
        A = np.block([[ss.A, b], [np.zeros((1, nx)), -np.ones((1, 1)) / shaping_tau_s]])
        B = np.zeros((nx + 1, 1))
        B[-1, 0] = np.sqrt(2.0 * intensity / shaping_tau_s)
        C = np.append(c, dd)[None]
        X = solve_continuous_lyapunov(A, -B @ B.T)
        return float(np.sqrt(max(0.0, (C @ X @ C.T).item())))
    X = solve_continuous_lyapunov(ss.A, -intensity * (b @ b.T))
    return float(np.sqrt(max(0.0, float(c @ X @ c))))


def feedthrough(ss: StateSpace, output: str, input_: str) -> float:
    """|D| of one channel (the part of an output that follows an input at once)."""
    return abs(float(ss.D[ss.outputs.index(output), ss.inputs.index(input_)]))
