"""Trajectory helpers beside the compiler: short setpoint streams the flight needs that are
not the plan itself (today: the straight line to the plan's start)."""

from __future__ import annotations

import math

import numpy as np

from ras_mav.compiler import compile_plan
from ras_mav.frames import FieldFrame
from ras_mav.model.sets import Box
from ras_mav.plan import Plan
from ras_mav.setpoints import SetpointStream, VehicleLimits

GOTO_LIMIT_SHARE = 0.5  # the go-to-start line runs at half the vehicle's limits


def rest_to_rest_profile(dist_m: float, accel_mps2: float, speed_mps: float,
                         rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-time rest-to-rest trapezoid over dist_m (bang-coast-bang, triangular if the
    speed limit is not reached), sampled at rate_hz: t_s, s_m, v_mps, a_mps2 (M,) each; the
    last sample is at the end time, at rest."""
    amax, vmax = accel_mps2, speed_mps
    t_acc = min(vmax / amax, math.sqrt(dist_m / amax))
    v_peak = amax * t_acc
    t_cruise = max(0.0, (dist_m - amax * t_acc**2) / v_peak)
    total = 2 * t_acc + t_cruise
    t = np.minimum(np.arange(int(math.ceil(total * rate_hz)) + 1) / rate_hz, total)
    s, v, acc = np.empty_like(t), np.empty_like(t), np.empty_like(t)
    for i, ti in enumerate(t):
        if ti < t_acc:
            s[i], v[i], acc[i] = 0.5 * amax * ti**2, amax * ti, amax
        elif ti < t_acc + t_cruise:
            s[i], v[i], acc[i] = 0.5 * amax * t_acc**2 + v_peak * (ti - t_acc), v_peak, 0.0
        else:
            r = max(0.0, total - ti)
            s[i], v[i], acc[i] = dist_m - 0.5 * amax * r**2, amax * r, -amax
    acc[-1] = 0.0
    return t, s, v, acc


def goto_stream(a: np.ndarray, b: np.ndarray, limits: VehicleLimits, rate_hz: float
                ) -> SetpointStream:
    """A rest-to-rest straight line a -> b (NED, m) at half the vehicle's limits."""
    d = b - a
    dist = float(np.linalg.norm(d))
    if dist < 1e-6:
        t = np.array([0.0, 1.0 / rate_hz])
        p = np.tile(b, (2, 1))
        z = np.zeros_like(p)
        return SetpointStream(t, p, z, z.copy(), rate_hz=rate_hz)
    u = d / dist
    t, s, v, acc = rest_to_rest_profile(dist, GOTO_LIMIT_SHARE * limits.accel_max_mps2,
                                        GOTO_LIMIT_SHARE * limits.speed_max_mps, rate_hz)
    return SetpointStream(t, a + np.outer(s, u), np.outer(v, u), np.outer(acc, u),
                          rate_hz=rate_hz)


def compile_with_headroom(plan: Plan, frame: FieldFrame, limits: VehicleLimits,
                          headroom: float) -> SetpointStream:
    """Compile within a share `headroom` of the vehicle's acceleration and speed limits, so
    that the autopilot and the path follower still have authority to correct errors: a
    near-time-optimal plan runs at the limit (measured: 0.6 m tracking error into a box
    without it). The speed share is for PX4's cascaded loop, which overshoots the planned
    speed: on the PX4-like SITL, paper mission, headroom 0.8 on the acceleration alone
    (stretch 1.118) flew peaks |v| 1.034 and |u| 0.993 against the bound 1 (+0.05 in the
    verdict); on both (stretch 1.25) 0.924 and 0.836, the ideal vehicle's margins."""
    budget = VehicleLimits(limits.accel_max_mps2 * headroom, limits.speed_max_mps * headroom)
    return compile_plan(plan, frame, budget)


STAY_INSET_M = 0.1  # how far inside the target's edges the stay holds (at most its half-width)


def stay_point(end_xy: np.ndarray, target: Box, frame: FieldFrame,
               inset_m: float = STAY_INSET_M) -> np.ndarray:
    """Where the stay holds (NED, m): the plan's end (field units, (2,)) moved at most
    inset_m inside the target's edges. Plans end on the target's edge (route-lp's paper
    plan 5 mm inside its corner), and a PX4 position loop that settles with a few
    centimetres of overshoot (its velocity integrator) then left the target during the stay
    (measured on the PX4-like SITL under load). The box is convex, so the short move from
    the plan's end to this point stays in the target."""
    m = inset_m / frame.m_per_unit
    mx = min(m, 0.5 * (target.x_hi - target.x_lo))
    my = min(m, 0.5 * (target.y_hi - target.y_lo))
    xy = np.array([np.clip(end_xy[0], target.x_lo + mx, target.x_hi - mx),
                   np.clip(end_xy[1], target.y_lo + my, target.y_hi - my)])
    return frame.to_ned(xy)
