"""The transit: a planned, verified flight from where the vehicle is to the plan's start.

Every airborne second is planned. After takeoff the vehicle hovers above the point it took
off from, which is rarely the plan's start, and the plan's start may have a velocity. The
transit is made of two parts, both in field units on the mission's dynamics:

1. a reach-avoid plan by the mission's planner (route-lp if that one finds none) from the
   measured state to a dock point p_L at rest: a Problem with the mission's field, boxes,
   avoid strength and margin, whose target is a tiny box (DOCK_TOL) around p_L with
   |v| <= DOCK_VTOL;
2. the lead-in: n steps from where that plan ends exactly to the plan's start state (p, v),
   the least-norm inputs per axis. For a start at rest p_L = p and the lead-in docks the
   last few millimetres; for a start with velocity v, p_L = p - v n tau / 2, so that a
   constant acceleration v / (n tau) (at most LEAD_ACCEL_SHARE of u_max) brings the vehicle
   to p with velocity v: the stream then begins where the plan begins, at its speed.

The joined plan (measured state -> plan start) is checked by the verifier's own trajectory
check (field, every box at and between samples, |u|, |v|) and must end on the plan's start
within STATE_TOL. No safe transit: plan_transit returns the reason, and `fly` refuses
before arming. The way down needs no plan: the mission ends at rest at the plan's last
state, outside every box (the plan is verified), so landing is straight down in free space.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ras_mav.mission import Mission
from ras_mav.model import Box, Problem, Target
from ras_mav.plan import Plan
from ras_mav.planning import solve_mission
from ras_mav.verify import STATE_TOL, Verdict, check_trajectory, simulate

DOCK_TOL = 0.01  # field units: half-width of the transit planner's target box
DOCK_VTOL = 0.01  # field units/s: |v| the transit planner's target allows
LEAD_ACCEL_SHARE = 0.5  # the lead-in accelerates at most at this share of u_max
MIN_LEAD_STEPS = 10  # the lead-in (docking) lasts at least this many steps
FALLBACK_PLANNER = "route-lp"
TRANSIT_CHECKS = ("domain", "avoid_samples", "avoid_between", "u_bound", "v_bound")


@dataclass
class Transit:
    """The transit as one plan (field units) from the measured state to the plan's start:
    `plan.inputs` (N, 2), `plan.states` (N+1, 4); the last `lead_steps` are the lead-in."""

    plan: Plan
    lead_steps: int
    planner: str
    verdict: Verdict

    @property
    def duration_s(self) -> float:
        return self.plan.duration_s


def lead_in_steps(v0: np.ndarray, tau_s: float, u_max: float) -> int:
    """Steps of the lead-in to reach velocity v0 (vx, vy) from rest within the share."""
    peak = float(np.max(np.abs(v0)))
    return max(MIN_LEAD_STEPS, int(math.ceil(peak / (LEAD_ACCEL_SHARE * u_max) / tau_s - 1e-9)))


def dock_inputs(x_from: np.ndarray, x_to: np.ndarray, n: int, tau_s: float) -> np.ndarray:
    """Least-norm inputs (n, 2) taking state x_from exactly to x_to in n steps, per axis."""
    k = np.arange(n)
    # x_n = A^n x + sum_k A^(n-1-k) B u_k; per axis A^j B = [tau^2/2 + j tau^2, tau].
    j = n - 1 - k
    gain = np.vstack([tau_s * tau_s * (0.5 + j), np.full(n, tau_s)])  # (2, n)
    out = np.empty((n, 2))
    for axis, (ip, iv) in enumerate(((0, 1), (2, 3))):
        p, v = x_from[ip], x_from[iv]
        need = np.array([x_to[ip] - (p + v * n * tau_s), x_to[iv] - v])
        out[:, axis] = np.linalg.lstsq(gain, need, rcond=None)[0]
    return out


def _box_at(p_xy: np.ndarray, half: float) -> Box:
    return Box(float(p_xy[0] - half), float(p_xy[0] + half),
               float(p_xy[1] - half), float(p_xy[1] + half))


def inside_box(problem: Problem, x: np.ndarray) -> int | None:
    """The index of the first unsafe box holding position x, or None."""
    return next((i for i, b in enumerate(problem.unsafe)
                 if b.contains(float(x[0]), float(x[2]))), None)


def plan_transit(mission: Mission, x_from: np.ndarray, x_start: np.ndarray
                 ) -> Transit | str:
    """The verified transit from field state x_from (4,) to x_start (4,), or why none."""
    x_from = np.asarray(x_from, float).copy()
    mission = _field_with(mission, x_from)
    prob, dyn = mission.problem, mission.problem.dynamics
    x_from[[1, 3]] = np.clip(x_from[[1, 3]], -dyn.v_max, dyn.v_max)
    i = inside_box(prob, x_from)
    if i is not None:
        return f"the vehicle is inside unsafe box {i} at ({x_from[0]:.3f}, {x_from[2]:.3f})"
    n = lead_in_steps(x_start[[1, 3]], dyn.tau_s, dyn.u_max)
    p, v = x_start[[0, 2]], x_start[[1, 3]]
    dock = p - 0.5 * v * n * dyn.tau_s
    where = f"lead-in point ({dock[0]:.3f}, {dock[1]:.3f})"
    if not prob.state_valid(np.array([dock[0], 0.0, dock[1], 0.0])):
        return f"no safe lead-in to the start's velocity: the {where} is outside the field " \
               "or too close to a box"
    head, planner = _to_dock(mission, x_from, dock)
    if isinstance(head, str):
        return f"no transit to the {where}: {head}"
    inputs = np.vstack([head.inputs, dock_inputs(head.states[-1], x_start, n, dyn.tau_s)])
    states = simulate(dyn.tau_s, x_from, inputs)
    verdict = check_trajectory(prob, states, inputs, dyn.tau_s)
    verdict.checks = {c: verdict.checks[c] for c in TRANSIT_CHECKS}  # no reach/stay here
    bad = [verdict.checks[c] for c in TRANSIT_CHECKS if c in verdict.required
           and not verdict.checks[c].ok]
    if bad:
        return f"the transit fails the check {bad[0].name} ({bad[0].detail})"
    off = float(np.max(np.abs(states[-1] - x_start)))
    if off > STATE_TOL:
        return f"the transit ends {off:.2e} from the plan's start"
    plan = Plan(dyn.tau_s, x_from, inputs, states, len(inputs), planner,
                mission=mission.name, stats={"lead_steps": n})
    return Transit(plan, n, planner, verdict)


FIELD_PAD = 0.05  # field units the transit's field extends beyond a vehicle outside it


def _field_with(mission: Mission, x_from: np.ndarray) -> Mission:
    """The mission with its field grown (by FIELD_PAD) to hold a vehicle that is outside it
    (the takeoff in wind drifts it: measured 0.1-0.3 m beyond the paper's field edge in
    moderate and strong air, 0.2-0.5 m from its starts): the field bounds the mission,
    which begins at the plan's start, not the way there; the boxes stay as they are."""
    f = mission.problem.field
    x, y = float(x_from[0]), float(x_from[2])
    if f.contains(x, y):
        return mission
    grown = Box(min(f.x_lo, x - FIELD_PAD), max(f.x_hi, x + FIELD_PAD),
                min(f.y_lo, y - FIELD_PAD), max(f.y_hi, y + FIELD_PAD))
    return dataclasses.replace(mission, problem=dataclasses.replace(mission.problem,
                                                                    field=grown))


def _to_dock(mission: Mission, x_from: np.ndarray, dock: np.ndarray) -> tuple[Plan | str, str]:
    """The reach-avoid part: x_from -> rest at the dock point (a plan of no steps if the
    vehicle is already there at rest)."""
    tau = mission.problem.dynamics.tau_s
    near = np.max(np.abs(x_from[[0, 2]] - dock)) <= DOCK_TOL
    if near and np.max(np.abs(x_from[[1, 3]])) <= DOCK_VTOL:
        return Plan(tau, x_from, np.zeros((0, 2)), x_from[None, :], 0, "none"), "none"
    target = Target(_box_at(dock, DOCK_TOL), DOCK_VTOL)
    problem = dataclasses.replace(mission.problem, x0=x_from, target=target)
    transit_mission = dataclasses.replace(mission, problem=problem)
    reasons = []
    for name in dict.fromkeys((mission.planner.name, FALLBACK_PLANNER)):
        result = solve_mission(transit_mission, planner=name)
        if result.plan is not None:
            return result.plan, name
        reasons.append(f"{name}: {result.status.value}: {result.message}")
    return "; ".join(reasons), ""


def join(transit: Transit, plan: Plan) -> Plan:
    """Transit then mission plan as one plan (the mission's reach index shifted)."""
    t = transit.plan
    return dataclasses.replace(
        plan, x0=t.x0, inputs=np.vstack([t.inputs, plan.inputs]),
        states=np.vstack([t.states[:-1], plan.states]),
        reach_index=t.n_steps + plan.reach_index)
