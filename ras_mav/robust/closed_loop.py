"""The closed loop of one horizontal axis: a vehicle tracking ras-mav's setpoint stream.

    ground PI ─► position P + velocity FF ─► velocity PID + acceleration FF ─► attitude lag
    ─► actuator lag ─► double integrator (+ wind/gust)

Model (per axis, continuous time, in error coordinates e = p - p_ref, ev = v - v_ref, for a
consistent reference: p_ref' = v_ref, v_ref' = a_ref):

- ground correction (ras_mav/executive.py `_feedback`): fb = Kg (p_ref - p_meas) + Kig z,
  z' = p_ref - p_meas, p_meas = p + n; fb is added to the position setpoint. Clipped to
  `max_m` in flight; the model is linear, the certificate checks the clip is never reached.
- autopilot (PX4 PositionControl.cpp, `_positionControl` / `_velocityControl`):
  v_sp = v_ref + Kp (p_ref + fb - p_hat);
  a_sp = a_ref + Kv (v_sp - v) + I - Kd v_dot,  I' = Ki (v_sp - v),
  where v_dot is the measured (kinematic) acceleration and p_hat = p (+ n if the
  autopilot's estimate sees the noise; the built-in SITL controls on its truth).
- attitude/acceleration response: first order, time constant `att_tau_s` (0 = ideal);
- actuator lag: first order, `lag_s` (the SITL's --lag-s);
- vehicle: p'' = a_applied + d, d = wind + gust.

Inputs: d (m/s²), n (m), a_ref (m/s²). Outputs: e (m), ev (m/s), u_fb = a_sp - a_ref (the
command's feedback part, m/s²), fb (the ground correction, m). The SITL's models plug in by
gains: SITL_IDEAL is sim/tracking.py (Kp 1, Kv 4, no I/D, no attitude lag).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ras_mav.robust.air import Air

INPUTS = ("d_mps2", "n_m", "a_ref_mps2")
LEAD_INPUT = "a_lead_mps2"  # a shaped loop's advanced feed-forward a_ref(t + lead_s)
OUTPUTS = ("e_m", "ev_mps", "u_fb_mps2", "fb_m", "u_cmd_fb_mps2")


@dataclass(frozen=True)
class AutopilotGains:
    """One horizontal axis of a cascaded multicopter position controller (PX4 names).

    pos_p_per_s: MPC_XY_P, m/s per m. vel_p_per_s: MPC_XY_VEL_P_ACC, m/s² per m/s.
    vel_i_per_s2: MPC_XY_VEL_I_ACC, m/s² per m. vel_d: MPC_XY_VEL_D_ACC, m/s² per m/s²,
    on the measured acceleration. att_tau_s: time constant of the attitude (hence
    acceleration) response. limits_command: the autopilot's whole command (plan and its
    own feedback) is clipped at u_max (the built-in ideal tracker); False: its authority
    is the tilt limit, far above u_max (PX4: 9.8 m/s² at 45°), and u_max binds what
    ras-mav commands (the feed-forward and the loop's answer to the ground correction).
    """

    name: str
    pos_p_per_s: float
    vel_p_per_s: float
    vel_i_per_s2: float = 0.0
    vel_d: float = 0.0
    att_tau_s: float = 0.0
    limits_command: bool = True


# PX4 defaults (multicopter_position_control_gain_params.yaml): MPC_XY_P 0.95,
# MPC_XY_VEL_P_ACC 1.8, MPC_XY_VEL_I_ACC 0.4, MPC_XY_VEL_D_ACC 0.2. The attitude response
# is taken as first order with tau = 1 / MC_ROLL_P (4.0 rad/s per rad in
# mc_att_control_params.yaml): the angle loop is P and the rate loop much faster.
PX4_DEFAULT = AutopilotGains("px4", 0.95, 1.8, 0.4, 0.2, att_tau_s=0.25)
# sim/tracking.py: KP_POS_PER_S 1.0, KV_VEL_PER_S 4.0, no integrator, acceleration applied at once
SITL_IDEAL = AutopilotGains("sitl-ideal", 1.0, 4.0)


@dataclass(frozen=True)
class GroundCorrection:
    """ras-mav's ground-side path-following PI on the measured position (executive.py)."""

    kp: float = 0.3
    ki_per_s: float = 0.8
    max_m: float = 0.5
    acc_p_per_s2: float = 0.0  # robust flight's acceleration correction (follower.py
    acc_d_per_s: float = 0.0  # accel_correction): m/s² per m and per m/s of error


GROUND_CORRECTION = GroundCorrection()
NO_GROUND_CORRECTION = GroundCorrection(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Loop:
    """Everything that shapes the tracking error of one axis."""

    autopilot: AutopilotGains = SITL_IDEAL
    ground: GroundCorrection = GROUND_CORRECTION
    lag_s: float = 0.0
    autopilot_sees_noise: bool = False
    noise_rate_hz: float = 30.0  # position samples per second (LOCAL_POSITION_NED in sim/)
    shaped: bool = False  # the feed-forward is shaped for the autopilot (feedforward.py)

    @property
    def lead_s(self) -> float:
        """How far a shaped feed-forward is advanced: the attitude and actuator lags."""
        return self.autopilot.att_tau_s + self.lag_s if self.shaped else 0.0

    def describe(self) -> str:
        g = self.ground
        ff = f", feed-forward shaped (lead {self.lead_s:.2f} s)" if self.shaped else ""
        acc = (f" + acceleration PD {g.acc_p_per_s2:g}/{g.acc_d_per_s:g}"
               if g.acc_p_per_s2 or g.acc_d_per_s else "")
        return (f"{self.autopilot.name} loop, ground PI {g.kp:g}/{g.ki_per_s:g}{acc}, "
                f"lag {self.lag_s:g} s{ff}")


def loop_for(air: Air, autopilot: AutopilotGains = SITL_IDEAL,
             ground: GroundCorrection = GROUND_CORRECTION, autopilot_sees_noise: bool = False,
             noise_rate_hz: float = 30.0, shaped: bool = False) -> Loop:
    """The loop that flies in `air` (the actuator lag is the air's)."""
    return Loop(autopilot, ground, air.lag_s, autopilot_sees_noise, noise_rate_hz, shaped)


@dataclass(frozen=True)
class StateSpace:
    """x' = A x + B w, y = C x + D w, with named states, inputs and outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...] = INPUTS
    outputs: tuple[str, ...] = OUTPUTS

    def sub(self, inputs: tuple[str, ...] | str, outputs: tuple[str, ...] | str) -> StateSpace:
        """The channel from some inputs to some outputs."""
        ins = (inputs,) if isinstance(inputs, str) else inputs
        outs = (outputs,) if isinstance(outputs, str) else outputs
        i = [self.inputs.index(k) for k in ins]
        o = [self.outputs.index(k) for k in outs]
        return StateSpace(self.A, self.B[:, i], self.C[o], self.D[np.ix_(o, i)], self.states,
                          ins, outs)

    def row(self, output: str) -> tuple[np.ndarray, np.ndarray]:
        """(C row, D row) of one output."""
        k = self.outputs.index(output)
        return self.C[k], self.D[k]

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    def dc_gain(self) -> np.ndarray:
        """(outputs, inputs) steady-state gain -C A^-1 B + D."""
        return -self.C @ np.linalg.solve(self.A, self.B) + self.D


def closed_loop(loop: Loop) -> StateSpace:
    """The per-axis closed loop as a linear state-space model (see the module docstring).

    States present only where their gain or time constant is non-zero (so A is Hurwitz
    for a stabilising loop): e, ev, I (velocity integral), z (ground integral), a_att,
    a_act. A shaped loop (`Loop.shaped`) has a fourth input, LEAD_INPUT: its feed-forward
    is vel_d a_ref + a_lead with a_lead = a_ref(t + lead_s) (flight/feedforward.py), and
    u_fb is a_sp less that feed-forward.
    """
    ap, g = loop.autopilot, loop.ground
    inputs = (*INPUTS, LEAD_INPUT) if loop.shaped else INPUTS
    names = ["e", "ev"]
    if ap.vel_i_per_s2 > 0:
        names.append("I")
    if g.ki_per_s > 0:
        names.append("z")
    if ap.att_tau_s > 0:
        names.append("a_att")
    if loop.lag_s > 0:
        names.append("a_act")
    nx, nw = len(names), len(inputs)

    def sig(name: str) -> np.ndarray:
        """Row over [x; w] selecting a state or an input (zero if absent)."""
        r = np.zeros(nx + nw)
        if name in names:
            r[names.index(name)] = 1.0
        elif name in inputs:
            r[nx + inputs.index(name)] = 1.0
        return r

    e, ev, integ, z = sig("e"), sig("ev"), sig("I"), sig("z")
    d, n, a_ref = sig("d_mps2"), sig("n_m"), sig("a_ref_mps2")
    a_ff = ap.vel_d * a_ref + sig(LEAD_INPUT) if loop.shaped else a_ref  # what is sent
    meas_err = -(e + n)  # p_ref - p_meas
    a_corr = g.acc_p_per_s2 * meas_err - g.acc_d_per_s * ev
    a_ff = a_ff + a_corr
    fb = g.kp * meas_err + g.ki_per_s * z
    n_ap = n if loop.autopilot_sees_noise else 0.0 * n
    vel_err = -ev + ap.pos_p_per_s * (fb - e - n_ap)  # v_sp - v
    lagged = [k for k in ("a_act", "a_att") if k in names]
    if lagged:
        a_app = sig(lagged[0])
        a_sp = a_ff + ap.vel_p_per_s * vel_err + integ - ap.vel_d * (a_app + d)
    else:  # no lag: v_dot = a_sp + d, solve the algebraic loop
        a_sp = (a_ff + ap.vel_p_per_s * vel_err + integ - ap.vel_d * d) / (1.0 + ap.vel_d)
        a_app = a_sp
    a_att = sig("a_att") if "a_att" in names else a_sp
    deriv = {
        "e": ev,
        "ev": a_app + d - a_ref,
        "I": ap.vel_i_per_s2 * vel_err,
        "z": meas_err,
        "a_att": (a_sp - a_att) / ap.att_tau_s if ap.att_tau_s > 0 else a_sp,
        "a_act": (a_att - sig("a_act")) / loop.lag_s if loop.lag_s > 0 else a_att,
    }
    AB = np.array([deriv[k] for k in names])
    CD = np.array([e, ev, a_sp - a_ff, fb,
                   a_corr + ap.pos_p_per_s * ap.vel_p_per_s * fb])
    return StateSpace(AB[:, :nx], AB[:, nx:], CD[:, :nx], CD[:, nx:], tuple(names), inputs)


def with_gust_filter(ss: StateSpace, tau_s: float) -> StateSpace:
    """The loop with a gust g' = (w_gust - g) / tau_s added to its disturbance input.

    A gust is then any signal of bandwidth 1/tau_s driven by a bounded w_gust (|g| stays
    within w_gust's bound): the deterministic counterpart of sim/disturbances.py's
    Gauss-Markov gust. The new state is "g", the new input "w_gust_mps2"; d_mps2 stays
    for the (constant) wind.
    """
    nx, nw = ss.B.shape
    i_d = ss.inputs.index("d_mps2")
    A = np.zeros((nx + 1, nx + 1))
    A[:nx, :nx], A[:nx, nx] = ss.A, ss.B[:, i_d]
    A[nx, nx] = -1.0 / tau_s
    B = np.zeros((nx + 1, nw + 1))
    B[:nx, :nw] = ss.B
    B[nx, nw] = 1.0 / tau_s
    C = np.column_stack([ss.C, ss.D[:, i_d]])
    D = np.column_stack([ss.D, np.zeros(ss.D.shape[0])])
    return StateSpace(A, B, C, D, (*ss.states, "g"), (*ss.inputs, "w_gust_mps2"), ss.outputs)


def zoh(ss: StateSpace, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd): the exact discretisation for inputs held over dt_s."""
    nx, nw = ss.B.shape
    M = np.zeros((nx + nw, nx + nw))
    M[:nx, :nx], M[:nx, nx:] = ss.A, ss.B
    E = expm(M * dt_s)
    return E[:nx, :nx], E[:nx, nx:]


def simulate(ss: StateSpace, x0: np.ndarray, w: np.ndarray, dt_s: float) -> np.ndarray:
    """States (K+1, nx) under inputs w (K, nw) held constant over each dt_s step (exact ZOH)."""
    Ad, Bd = zoh(ss, dt_s)
    xs = np.empty((len(w) + 1, ss.A.shape[0]))
    xs[0] = x0
    for k in range(len(w)):
        xs[k + 1] = Ad @ xs[k] + Bd @ w[k]
    return xs
