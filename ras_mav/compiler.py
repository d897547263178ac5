"""compile_plan(plan, frame, limits) -> SetpointStream: the one field -> SI/NED conversion.

Between samples the plan's input is constant, so its position is exactly quadratic and its
velocity exactly linear: each setpoint is evaluated from the sample before it, not
interpolated. If the vehicle cannot fly the scaled plan (its speed or acceleration limit is
below the plan's peak), time is stretched uniformly by s >= 1: the path is unchanged,
velocities scale by 1/s and accelerations by 1/s², and the stream says so in `notes`.
"""

from __future__ import annotations

import math

import numpy as np

from ras_mav.errors import PlanFormatError
from ras_mav.frames import FieldFrame
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.setpoints import DEFAULT_TYPE_MASK, SetpointStream, VehicleLimits

_TOL = 1e-9


def plan_needs(plan: Plan, frame: FieldFrame) -> tuple[float, float]:
    """Peak per-axis (speed m/s, acceleration m/s²) of the plan in NED."""
    vel = frame.vec_to_ned(plan.states[:, [1, 3]])
    acc = frame.vec_to_ned(plan.inputs) if len(plan.inputs) else np.zeros((1, 3))
    return float(np.max(np.abs(vel))), float(np.max(np.abs(acc)))


def stretch_factor(plan: Plan, frame: FieldFrame, limits: VehicleLimits | None) -> float:
    """Smallest uniform time scale s >= 1 under which the plan fits the limits."""
    if limits is None:
        return 1.0
    v_need, a_need = plan_needs(plan, frame)
    s = 1.0
    if v_need > limits.speed_max_mps * (1 + _TOL):
        s = max(s, v_need / limits.speed_max_mps)
    if a_need > limits.accel_max_mps2 * (1 + _TOL):
        s = max(s, math.sqrt(a_need / limits.accel_max_mps2))
    return s


def field_states_at(plan: Plan, t_plan_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact plan (pos, vel, acc) in field units, each (M, 2), at plan times t (clamped)."""
    tau, n = plan.tau_s, plan.n_steps
    t = np.clip(np.asarray(t_plan_s, float), 0.0, n * tau)
    if n == 0:
        p = np.tile(plan.states[0, [0, 2]], (len(t), 1))
        return p, np.zeros_like(p), np.zeros_like(p)
    k = np.minimum(np.floor(t / tau + _TOL).astype(int), n - 1)
    dt = t - k * tau
    dt = np.where(dt < 0, 0.0, dt)
    x = plan.states[k]
    u = plan.inputs[k]
    p0, v0 = x[:, [0, 2]], x[:, [1, 3]]
    d = dt[:, None]
    pos = p0 + v0 * d + 0.5 * u * d * d
    vel = v0 + u * d
    acc = u.copy()
    end = t >= n * tau - _TOL
    acc[end] = 0.0  # at the end the plan is at rest and holds with zero input
    pos[end] = plan.states[-1, [0, 2]]
    vel[end] = plan.states[-1, [1, 3]]
    return pos, vel, acc


def compile_plan(plan: Plan, frame: FieldFrame, limits: VehicleLimits | None = None,
                 rate_hz: float | None = None, type_mask: int = DEFAULT_TYPE_MASK
                 ) -> SetpointStream:
    """Resample the plan at `rate_hz` (default: the frame's) in local NED, stretched to fit."""
    rate = float(rate_hz or frame.rate_hz)
    if not rate > 0 or not math.isfinite(rate):
        raise ValueError("rate_hz must be a positive number")
    s = stretch_factor(plan, frame, limits)
    total_s = plan.duration_s * s
    m = int(math.ceil(total_s * rate - 1e-9)) + 1
    t = np.arange(m) / rate
    pos, vel, acc = field_states_at(plan, t / s)
    notes = []
    if s > 1.0:
        v_need, a_need = plan_needs(plan, frame)
        assert limits is not None
        notes.append(
            f"time stretched by {s:.4f}: the plan needs {v_need:.3f} m/s and {a_need:.3f} m/s² "
            f"per axis, the vehicle allows {limits.speed_max_mps:g} m/s and "
            f"{limits.accel_max_mps2:g} m/s²")
    return SetpointStream(
        t_s=t,
        pos_ned_m=frame.to_ned(pos),
        vel_ned_mps=frame.vec_to_ned(vel / s),
        acc_ned_mps2=frame.vec_to_ned(acc / (s * s)),
        type_mask=type_mask,
        rate_hz=rate,
        stretch=s,
        reach_t_s=plan.reach_time_s * s,
        notes=notes,
    )


def ned_track_to_field(frame: FieldFrame, pos_ned_m: np.ndarray,
                       vel_ned_mps: np.ndarray) -> np.ndarray:
    """Flown NED positions/velocities (M, 3) -> field states (M, 4) [px, vx, py, vy].

    Velocities stay in real time: a flight stretched by the compiler is judged as flown
    (sampled every tau * stretch), so |v| and |u| are checked against the mission's bounds
    as the vehicle really moved, not on the plan's time base."""
    p = frame.from_ned(pos_ned_m)
    v = frame.vec_from_ned(vel_ned_mps)
    return np.column_stack([p[:, 0], v[:, 0], p[:, 1], v[:, 1]])


def check_plan_for_mission(mission: Mission, plan: Plan, source: str = "<plan>") -> None:
    """Raise PlanFormatError (one line) when the plan was not made for this mission."""
    if plan.mission is not None and plan.mission != mission.name:
        raise PlanFormatError(source, "mission", f'"{mission.name}" (the mission given)',
                              plan.mission)
    if abs(plan.tau_s - mission.problem.dynamics.tau_s) > 1e-12:
        raise PlanFormatError(source, "tau", f"the mission's tau {mission.problem.dynamics.tau_s}",
                              plan.tau_s)
    if float(np.max(np.abs(plan.x0 - mission.problem.x0))) > 1e-6:
        raise PlanFormatError(source, "x0", f"the mission's start {mission.problem.x0.tolist()}",
                              plan.x0.tolist())
