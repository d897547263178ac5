"""The tracking-error tube of the closed loop in declared air, and what planning takes from it.

Per horizontal axis (closed_loop.py), the error e = p - p_ref and the command's feedback
part u_fb = a_sp - a_ref respond linearly to three inputs: the disturbance d = wind + gust,
the position noise n and the plan's own acceleration a_ref (through the attitude and
actuator lags and PX4's D term on the measured acceleration). Bounds, each per axis:

- wind: a constant |d| <= |wind| (direction unknown, so the magnitude on every axis). Its
  error is the larger of the step response's peak (the wind switching on in flight) and
  the transient from the offset the vehicle held before the stream without the ground
  correction (whose integral starts at zero), times |wind|.
- plan: any a_ref with |a_ref| <= u_plan. Worst case: the L1 norm of the a_ref -> e impulse
  response times u_plan (bang-bang plans, which time-optimal plans are, come close to it).
- gust: the Gauss-Markov process of sim/disturbances.py, sigma and tau; its stationary
  error std is exact (Lyapunov equation of the loop augmented with the gust's filter).
- noise: white, sigma_n per sample at `noise_rate_hz`: intensity sigma_n² / rate for the
  loop's low-pass part, plus the held sample itself where it passes straight through.

`Tube.stat_m` = wind + plan + k * sqrt(gust² + noise²) is the tube ras-mav plans with (k = 3):
the clearance margin. `Tube.worst_m` is the guaranteed bound for bounded signals (L1 norms):
any wind |d| <= |wind| (not only a constant one; or the start's transient if larger), any
gust g' = (w - g)/tau_g with |w| <= k sigma (the Gauss-Markov gust's bandwidth, bounded),
any noise |n| <= k sigma_n, any plan within u_plan; reported beside stat_m as the
pessimistic end.

The acceleration headroom uses k = 2 (K_SIGMA_HEADROOM): a time-optimal plan is at its
bound nearly all the time, so k = 3 would leave moderate air almost nothing to plan with
(5 % of u_max on the built-in SITL); a gust beyond 2 sigma saturates the command briefly,
which the 3-sigma clearance tube and the in-flight replanning of issue 13 must absorb.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ras_mav.frames import FieldFrame
from ras_mav.robust._norms import (
    _impulse,
    feedthrough,
    free_response_peak,
    l1_and_step_peak,
    stationary_std,
)
from ras_mav.robust.air import Air
from ras_mav.robust.closed_loop import (
    LEAD_INPUT,
    NO_GROUND_CORRECTION,
    Loop,
    StateSpace,
    closed_loop,
    simulate,
    with_gust_filter,
)

K_SIGMA = 3.0  # the clearance tube and the stay certificate
K_SIGMA_HEADROOM = 2.0  # the acceleration budget (see headroom_for)


@dataclass(frozen=True)
class Tube:
    """Tracking-error bounds of one axis, metres (see the module docstring)."""

    wind_m: float
    plan_m: float
    gust_sigma_m: float
    noise_sigma_m: float
    stat_m: float
    worst_m: float
    k_sigma: float
    u_plan_mps2: float


@dataclass(frozen=True)
class Headroom:
    """u_plan = u_max - wind - k sigma_gust - feedback allowance, m/s², per axis."""

    u_max_mps2: float
    u_plan_mps2: float
    wind_mps2: float
    gust_mps2: float
    feedback_mps2: float
    k_sigma: float

    @property
    def fraction(self) -> float:
        """u_plan / u_max (0 when the air leaves nothing to plan with)."""
        return max(0.0, self.u_plan_mps2) / self.u_max_mps2

    @property
    def feasible(self) -> bool:
        return self.u_plan_mps2 > 0.0

    def describe(self) -> str:
        if not self.feasible:
            return (f"headroom: none: wind {self.wind_mps2:.2f} + gust {self.k_sigma:g}σ "
                    f"{self.gust_mps2:.2f} + feedback {self.feedback_mps2:.2f} m/s² exceed "
                    f"u_max {self.u_max_mps2:g} m/s²")
        return (f"headroom: plan with u <= {self.u_plan_mps2:.2f} m/s² "
                f"({100 * self.fraction:.0f} % of {self.u_max_mps2:g}) = {self.u_max_mps2:g}"
                f" - wind {self.wind_mps2:.2f} - gust {self.k_sigma:g}σ {self.gust_mps2:.2f}"
                f" - feedback {self.feedback_mps2:.2f}")


@dataclass(frozen=True)
class Margin:
    """The clearance margin to plan with: the tube's stat_m, in metres and field units."""

    margin_m: float
    margin_field: float
    tube: Tube
    air: Air

    def describe(self) -> str:
        t = self.tube
        ks = t.k_sigma * math.hypot(t.gust_sigma_m, t.noise_sigma_m)
        return (f"margin: {self.margin_field:.3f} field units ({self.margin_m:.3f} m) for "
                f"{self.air.level or 'declared'} air = wind {t.wind_m:.3f} + plan "
                f"{t.plan_m:.3f} + {t.k_sigma:g}σ {ks:.3f} m (worst case {t.worst_m:.3f} m)")


@lru_cache(maxsize=64)
def _analysed(loop: Loop, gust_tau_s: float) -> tuple[StateSpace, np.ndarray, np.ndarray]:
    """The loop's model (with the gust filter as input "w_gust_mps2") and its L1 norms
    and step peaks (cached: Loop is a frozen value)."""
    ss = with_gust_filter(closed_loop(loop), gust_tau_s)
    l1, peak = l1_and_step_peak(ss)
    return ss, l1, peak


@lru_cache(maxsize=64)
def _wind_peak(loop: Loop, output: str) -> float:
    """Largest |output| per m/s² of constant wind: the wind switching on in flight (the
    step response's peak), or the stream starting from the steady state the vehicle held
    before it without ras-mav's ground correction (the executive's goto; its integral
    starts at zero), whichever is larger."""
    ss = closed_loop(loop)
    i_d = ss.inputs.index("d_mps2")
    step = float(l1_and_step_peak(ss)[1][ss.outputs.index(output), i_d])
    if loop.ground == NO_GROUND_CORRECTION:
        return step
    held = closed_loop(replace(loop, ground=NO_GROUND_CORRECTION))
    x_held = -np.linalg.solve(held.A, held.B[:, held.inputs.index("d_mps2")])
    x0 = np.zeros(len(ss.states))
    for k, name in enumerate(held.states):
        x0[ss.states.index(name)] = x_held[k]
    x_ss = -np.linalg.solve(ss.A, ss.B[:, i_d])  # the full loop's own steady state
    c, d = ss.row(output)
    settled = float(c @ x_ss + d[i_d])
    return max(step, free_response_peak(ss, output, x0 - x_ss, offset=settled))


@lru_cache(maxsize=64)
def plan_l1(loop: Loop, output: str) -> float:
    """L1 norm of the plan's acceleration a_ref -> output: the worst |output| per m/s² of
    any plan. A shaped loop feeds vel_d a_ref(t) + a_ref(t + lead_s) forward, so its kernel
    is h_ref(t) + h_lead(t + lead_s) on t >= -lead_s (h_lead: the response to the advanced
    input), integrated on the impulse response's own grid."""
    ss = closed_loop(loop)
    o, i_a = ss.outputs.index(output), ss.inputs.index("a_ref_mps2")
    if not loop.shaped:
        return float(l1_and_step_peak(ss)[0][o, i_a])
    h, dt = _impulse(ss)
    ref, lead = h[:, o, i_a], h[:, o, ss.inputs.index(LEAD_INPUT)]
    m = int(round(loop.lead_s / dt))
    k = np.concatenate([lead[:m], ref + np.append(lead[m:], np.zeros(m))])
    return float(dt * np.abs(k).sum() + abs(ss.D[o, i_a] + ss.D[o, -1]))


def _noise_std(ss: StateSpace, output: str, air: Air, rate_hz: float) -> float:
    s = air.noise_pos_m
    if s <= 0:
        return 0.0
    low = stationary_std(ss, output, "n_m", s * s / rate_hz)
    return math.hypot(low, feedthrough(ss, output, "n_m") * s)


def _gust_std(ss: StateSpace, output: str, air: Air) -> float:
    if air.gust_mps2 <= 0:
        return 0.0
    return stationary_std(ss, output, "d_mps2", air.gust_mps2**2, shaping_tau_s=air.gust_tau_s)


def gust_response(loop: Loop, gust_tau_s: float) -> tuple[float, float, float]:
    """The loop's stationary std of the position error (m) and the speed error (m/s) per
    m/s² of gust std, and of the position error per m of position noise (per axis, a_ref
    = 0): what a hover shows of the air (flight/air_estimate.py)."""
    unit = Air(level="unit", gust_mps2=1.0, gust_tau_s=gust_tau_s, noise_pos_m=1.0)
    ss, _, _ = _analysed(loop, gust_tau_s)
    return (_gust_std(ss, "e_m", unit), _gust_std(ss, "ev_mps", unit),
            _noise_std(ss, "e_m", unit, loop.noise_rate_hz))


def headroom_for(air: Air, loop: Loop, u_max_mps2: float = 1.0,
                 k_sigma: float = K_SIGMA_HEADROOM) -> Headroom:
    """The acceleration the plan may use so that plan + feedback stays within u_max.

    The command is a_ref + u_fb; |u_fb| <= peak(d -> u_fb) |wind| + k std(u_fb | gust,
    noise) + L1(a_ref -> u_fb) u_plan. Solving |a_ref| + |u_fb| <= u_max for u_plan gives
    u_plan; the feedback allowance is what the bound needs beyond the bare wind and gust.
    An autopilot whose authority exceeds u_max (`limits_command` False) answers the wind
    itself; u_max binds ras-mav's command: the feed-forward (1 + vel_d when shaped) plus
    K_p K_v times the ground correction fb, bounded like u_fb (_ras_mav_headroom).
    """
    if not loop.autopilot.limits_command:
        return _ras_mav_headroom(air, loop, u_max_mps2, k_sigma)
    ss, l1, _ = _analysed(loop, air.gust_tau_s)
    wind, gust = air.wind_mps2, k_sigma * air.gust_mps2
    peak, l1_ar = _wind_peak(loop, "u_fb_mps2"), plan_l1(loop, "u_fb_mps2")
    sigma_u = math.hypot(_gust_std(ss, "u_fb_mps2", air),
                         _noise_std(ss, "u_fb_mps2", air, loop.noise_rate_hz))
    u_plan = (u_max_mps2 - peak * wind - k_sigma * sigma_u) / (1.0 + l1_ar)
    return Headroom(u_max_mps2, u_plan, wind, gust, u_max_mps2 - u_plan - wind - gust, k_sigma)


def _ras_mav_headroom(air: Air, loop: Loop, u_max_mps2: float, k_sigma: float) -> Headroom:
    """u_plan with ff u_plan + peak(d -> u_cmd_fb) |wind| + k std(u_cmd_fb) + L1(a_ref ->
    u_cmd_fb) u_plan <= u_max: u_cmd_fb is ras-mav's own feedback command (the ground's
    acceleration correction plus K_p K_v fb), ff = 1 + vel_d for a shaped feed-forward
    (else 1). The Headroom's wind and gust fields are then u_cmd_fb's share of them (the
    autopilot's own answer to the air is not ras-mav's command)."""
    ss, _, _ = _analysed(loop, air.gust_tau_s)
    ff = 1.0 + loop.autopilot.vel_d if loop.shaped else 1.0
    out = "u_cmd_fb_mps2"
    wind = _wind_peak(loop, out) * air.wind_mps2
    gust = k_sigma * _gust_std(ss, out, air)
    noise = k_sigma * _noise_std(ss, out, air, loop.noise_rate_hz)
    u_plan = (u_max_mps2 - wind - gust - noise) / (ff + plan_l1(loop, out))
    return Headroom(u_max_mps2, u_plan, wind, gust, u_max_mps2 - u_plan - wind - gust, k_sigma)


def tube_for(air: Air, loop: Loop, u_plan_mps2: float, k_sigma: float = K_SIGMA) -> Tube:
    """The tracking-error tube (metres, per axis) for plans using |a_ref| <= u_plan."""
    ss, l1_all, _ = _analysed(loop, air.gust_tau_s)
    i_d, i_n, i_a, i_g = (ss.inputs.index(k)
                          for k in ("d_mps2", "n_m", "a_ref_mps2", "w_gust_mps2"))
    o_e = ss.outputs.index("e_m")
    l1 = [float(v) for v in l1_all[o_e]]
    wind = _wind_peak(loop, "e_m") * air.wind_mps2
    plan = plan_l1(loop, "e_m") * max(0.0, u_plan_mps2)
    gust_s = _gust_std(ss, "e_m", air)
    noise_s = _noise_std(ss, "e_m", air, loop.noise_rate_hz)
    stat = wind + plan + k_sigma * math.hypot(gust_s, noise_s)
    worst = (max(l1[i_d], _wind_peak(loop, "e_m")) * air.wind_mps2
             + l1[i_g] * k_sigma * air.gust_mps2
             + l1[i_n] * k_sigma * air.noise_pos_m + plan)
    return Tube(wind, plan, gust_s, noise_s, stat, worst, k_sigma, u_plan_mps2)


def margin_for(air: Air, loop: Loop, frame: FieldFrame, u_max_mps2: float = 1.0,
               k_sigma: float = K_SIGMA, k_sigma_headroom: float = K_SIGMA_HEADROOM) -> Margin:
    """The clearance margin for `air`: the tube of plans that use the headroom_for() budget."""
    head = headroom_for(air, loop, u_max_mps2, k_sigma_headroom)
    tube = tube_for(air, loop, head.u_plan_mps2, k_sigma)
    return Margin(tube.stat_m, tube.stat_m / frame.m_per_unit, tube, air)


def plan_error_m(loop: Loop, a_ref_mps2: np.ndarray, dt_s: float) -> float:
    """The largest tracking error (m) one axis of a given plan causes by its acceleration
    profile alone (a_ref (K,), held over dt_s steps; the plan term of the tube for that
    plan exactly, where tube_for bounds it over every plan within u_plan)."""
    ss = closed_loop(loop).sub("a_ref_mps2", "e_m")
    a = np.asarray(a_ref_mps2, float).reshape(-1, 1)
    tail = np.zeros((int(np.ceil(10.0 / dt_s)), 1))  # and the settling after it
    xs = simulate(ss, np.zeros(ss.A.shape[0]), np.vstack([a, tail]), dt_s)
    return float(np.abs(xs @ ss.C[0]).max())
