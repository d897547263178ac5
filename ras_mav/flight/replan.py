"""Replanning in flight: when to replan, and the new stream spliced into the old one.

Pure: the measured state, the stream being flown and the mission in; a Decision and a Splice
out (no I/O; `flight/replanning.py` runs it in the stream phase).

- **When** (`decide`): the path error exceeds `drift_m` (the declared air's tube, the
  clearance margin the plan keeps, at least DRIFT_FLOOR_M), or the clearance to a box falls
  below `clearance_m` (half that margin: the plan itself may run at the margin, so the
  vehicle is within it whenever it errs towards a box). At most one replan per
  `min_interval_s`; more than `max_burst` within `burst_window_s`, or a drift beyond
  `abort_drift_m`, means the vehicle cannot follow any plan in this air: abort.
- **What** (`splice`): route-lp (a few ms) from the measured state, predicted to the splice
  instant, with the acceleration bound the headroom leaves (so the compiler need not
  stretch time, which would change the start velocity), the same margin or 1.5 times the
  largest drift seen when that is more (at most 0.45 m; less for a box the vehicle already
  is closer to, and only for that box) and the same settle point. The new plan is joined to
  the old stream at a setpoint instant on the old time base, and a cubic Hermite offset that
  starts at (old reference - new plan) in position and velocity and fades to zero over
  `blend_s` is added to its first part: the position and velocity setpoints stay continuous,
  so does the path follower's correction (it keeps its integral), and the offset's own
  acceleration stays below BLEND_SHARE of the headroom.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ras_mav.compiler import compile_plan
from ras_mav.flight.feedforward import shaped
from ras_mav.mission import Mission
from ras_mav.model import DoubleIntegrator, Problem
from ras_mav.model.sets import Box
from ras_mav.plan import Plan
from ras_mav.planning import registry
from ras_mav.planning.base import PlanStatus, StopCondition
from ras_mav.planning.robust import Budget
from ras_mav.planning.settle import retag_reach, settle_problem
from ras_mav.setpoints import SetpointStream, VehicleLimits

DRIFT_FLOOR_M = 0.1  # never replan for less drift than this (calm air has a zero tube)
CLEARANCE_SHARE = 0.5  # replan when the clearance falls below this share of the margin
ABORT_DRIFT_FACTOR = 2.5  # abort beyond this many drift thresholds
NEAR_BOX_FACTOR = 3.0  # a replan that fails within this many margins of a box: abort
MIN_INTERVAL_S = 1.0  # vehicle seconds between replans
MAX_BURST, BURST_WINDOW_S = 4, 8.0  # more replans than this within the window: abort
LEAD_S = 0.15  # vehicle seconds from the decision to the first new setpoint, plus
LEAD_WALL_S = 0.15  # ground seconds (planning, scheduling), times the vehicle clock's rate
BLEND_SHARE = 0.25  # of the headroom's acceleration, for the splice's offset
BLEND_MIN_S, BLEND_MAX_S = 0.5, 5.0
PLANNER = "route-lp"
PLANNING_LIMIT_S = 0.25  # ground seconds; a time-out skips this replan (the next may do)
# In lockstep the vehicle waits while the ground plans, so a wall-clock limit would only make
# the flight depend on the machine's load: there the budget is work, not time (route-lp's
# LP ladder without its MILP fallback, milliseconds, deterministic).
AUTHORITY_LADDER = (0.0, 0.5, 1.0)  # shares of u_max tried after the headroom's own bound


@dataclass(frozen=True)
class ReplanConfig:
    drift_m: float
    clearance_m: float
    abort_drift_m: float
    blend_accel_mps2: float
    near_box_m: float = 0.0  # a failed replan closer than this to a box aborts
    min_interval_s: float = MIN_INTERVAL_S
    max_burst: int = MAX_BURST
    burst_window_s: float = BURST_WINDOW_S
    lead_s: float = LEAD_S
    lead_wall_s: float = LEAD_WALL_S

    def lead_at(self, rate: float) -> float:
        """Vehicle seconds from a decision to the new stream's first setpoint."""
        return self.lead_s + rate * self.lead_wall_s

    def describe(self) -> str:
        return (f"replan when the path error exceeds {self.drift_m:.3f} m or a box is nearer "
                f"than {self.clearance_m:.3f} m (at most every {self.min_interval_s:g} s); "
                f"abort beyond {self.abort_drift_m:.3f} m or {self.max_burst} replans in "
                f"{self.burst_window_s:g} s")


def replan_config(budget: Budget, accel_max_mps2: float) -> ReplanConfig:
    """Thresholds from the declared air's budget (margin in metres, headroom share)."""
    drift = max(DRIFT_FLOOR_M, budget.margin_m)
    return ReplanConfig(drift, CLEARANCE_SHARE * budget.margin_m, ABORT_DRIFT_FACTOR * drift,
                        BLEND_SHARE * budget.headroom * accel_max_mps2,
                        NEAR_BOX_FACTOR * budget.margin_m)


@dataclass(frozen=True)
class Decision:
    action: str  # "go" | "replan" | "abort"
    reason: str = ""


GO = Decision("go")


def decide(cfg: ReplanConfig, t_s: float, drift_m: float, clearance_m: float,
           history_s: Sequence[float]) -> Decision:
    """What to do at stream time t_s with this path error and clearance (metres), given the
    stream times of the replans so far."""
    if drift_m > cfg.abort_drift_m:
        return Decision("abort", f"drifted {drift_m:.2f} m off the plan (abort beyond "
                        f"{cfg.abort_drift_m:.2f} m): the air is stronger than declared")
    if drift_m > cfg.drift_m:
        why = f"drift {drift_m:.3f} m > {cfg.drift_m:.3f} m"
    elif clearance_m < cfg.clearance_m:
        why = f"clearance {clearance_m:.3f} m < {cfg.clearance_m:.3f} m"
    else:
        return GO
    if history_s and t_s - history_s[-1] < cfg.min_interval_s:
        return GO
    recent = [h for h in history_s if t_s - h <= cfg.burst_window_s]
    if len(recent) >= cfg.max_burst:
        return Decision("abort", f"{why} after {len(recent)} replans within "
                        f"{cfg.burst_window_s:g} s: the vehicle cannot follow a plan in this air")
    return Decision("replan", why)


SAFE_CLEARANCE_M = 0.45  # an abort first holds at a stream point at least this clear of
#                          boxes (the paper's corridors are 1 m wide: 0.5 at their middle)


def safe_point(mission: Mission, stream: SetpointStream, pos_ned_m: np.ndarray) -> np.ndarray:
    """Where an abort holds: the stream point nearest to the vehicle that is at least
    SAFE_CLEARANCE_M (or, if none is, the clearest) from every box (NED, 3)."""
    pts = stream.pos_ned_m
    xy = mission.frame.from_ned(pts[:, :2])
    clear = np.min([b.distances(xy) for b in mission.problem.unsafe], axis=0) \
        * mission.frame.m_per_unit if mission.problem.unsafe else np.full(len(pts), np.inf)
    ok = clear >= min(SAFE_CLEARANCE_M, float(clear.max()))
    d = np.linalg.norm(pts[:, :2] - np.asarray(pos_ned_m, float)[:2], axis=1)
    return np.asarray(pts[int(np.argmin(np.where(ok, d, np.inf)))], float).copy()


def clearance_m(mission: Mission, pos_ned_m: np.ndarray) -> float:
    """Distance (metres) from a NED position to the nearest unsafe box."""
    xy = mission.frame.from_ned(np.asarray(pos_ned_m, float)[:2].reshape(1, 2))
    d = min((float(b.distances(xy)[0]) for b in mission.problem.unsafe), default=math.inf)
    return d * mission.frame.m_per_unit


def _authority(problem: Problem, mission_problem: Problem, share: float) -> Problem:
    """`problem` with at least `share` of the mission's u_max (share 0: as it is)."""
    u = max(problem.dynamics.u_max, 0.999 * share * mission_problem.dynamics.u_max)
    return replace(problem, dynamics=replace(problem.dynamics, u_max=u))


@dataclass(frozen=True)
class Splice:
    stream: SetpointStream  # the old stream up to start_index, then the new plan
    start_index: int
    plan: Plan  # the new plan (field units), from the predicted state at splice_t_s
    splice_t_s: float
    blend_s: float
    planning_time_s: float


def hermite_offset(d0: np.ndarray, dv0: np.ndarray, blend_s: float, t_s: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offset (M, 3) position, velocity, acceleration: d0, dv0 at t = 0, zero (with zero
    velocity) from blend_s on; cubic Hermite in between."""
    s = np.clip(np.asarray(t_s, float) / blend_s, 0.0, 1.0)[:, None]
    inside = (np.asarray(t_s) < blend_s)[:, None]
    T = blend_s
    pos = d0 * (2 * s**3 - 3 * s**2 + 1) + dv0 * T * (s**3 - 2 * s**2 + s)
    vel = (d0 * (6 * s**2 - 6 * s) / T + dv0 * (3 * s**2 - 4 * s + 1)) * inside
    acc = (d0 * (12 * s - 6) / T**2 + dv0 * (6 * s - 4) / T) * inside
    return pos, vel, acc


def blend_time_s(d0: np.ndarray, dv0: np.ndarray, accel_mps2: float) -> float:
    """Shortest blend whose offset acceleration (at most 6|d|/T² + 4|dv|/T per axis) stays
    within accel_mps2, clamped to [BLEND_MIN_S, BLEND_MAX_S]."""
    a = max(accel_mps2, 1e-6)
    d, dv = float(np.max(np.abs(d0))), float(np.max(np.abs(dv0)))
    t = (4 * dv + math.sqrt(16 * dv**2 + 24 * a * d)) / (2 * a)
    return min(BLEND_MAX_S, max(BLEND_MIN_S, t))


MARGIN_GROWTH = 1.5  # a replan keeps this many times the largest drift seen as margin


def replan_margin(budget: Budget, drift_seen_m: float, m_per_unit: float) -> float:
    """The clearance margin (field units) a replan keeps: the budget's, or MARGIN_GROWTH
    times the largest path error seen in this flight when that is more (air stronger than
    declared: measured, strong air against the moderate budget drifts 0.2-0.3 m where the
    tube is 0.175 m), at most SAFE_CLEARANCE_M."""
    grown = min(MARGIN_GROWTH * drift_seen_m, SAFE_CLEARANCE_M) / m_per_unit
    return max(budget.margin_field, grown)


START_SHARE = 0.9  # a box the start is nearer than the margin is kept this share of it


def replan_problems(mission: Mission, budget: Budget, x0: np.ndarray,
                    drift_seen_m: float = 0.0) -> list[Problem]:
    """The mission's problem from x0, planned within the headroom's acceleration, with the
    replan margin and the settle box; first with the margin shrunk only for the boxes the
    start is nearer than it (to START_SHARE of the start's distance: measured, a plan that
    kept the shrunk margin from every box flew into the next one), then, if that finds
    nothing, with it shrunk for every box."""
    p = mission.problem
    dyn = DoubleIntegrator(p.dynamics.tau_s, 0.999 * budget.headroom * p.dynamics.u_max,
                           p.dynamics.v_max)
    margin = replan_margin(budget, drift_seen_m, mission.frame.m_per_unit)
    base = replace(p, dynamics=dyn).with_start(x0)
    near = [_linf_distance(b, x0) for b in p.unsafe]
    per_box = replace(base, margin=0.0, unsafe=tuple(
        b.inflated(max(0.0, min(margin, START_SHARE * d))) for b, d in zip(p.unsafe, near)))
    uniform = base.with_margin(max(0.0, min([margin, *(START_SHARE * d for d in near)])))
    return [settle_problem(q, mission.settle_margin) for q in (per_box, uniform)]


def _linf_distance(box: Box, x: np.ndarray) -> float:
    """How far a box can grow (Box.inflated, square corners) before it reaches x's position."""
    px, py = float(x[0]), float(x[2])
    return max(box.x_lo - px, px - box.x_hi, box.y_lo - py, py - box.y_hi, 0.0)


def reference_at(stream: SetpointStream, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The stream's position and velocity (3,) at stream time t, linear between setpoints."""
    def at(a: np.ndarray) -> np.ndarray:
        return np.array([np.interp(t_s, stream.t_s, a[:, i]) for i in range(3)])
    return at(stream.pos_ned_m), at(stream.vel_ned_mps)


@dataclass(frozen=True)
class NoPlan:
    """Why no splice: `retry` when the next check may do (a time-out, too late)."""

    why: str
    retry: bool


def splice(mission: Mission, budget: Budget, limits: VehicleLimits, stream: SetpointStream,
           t_state_s: float, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray,
           t_earliest_s: float, blend_accel_mps2: float = 0.05,
           drift_seen_m: float = 0.0, work_budget: bool = False) -> Splice | NoPlan:
    """A new stream from the state measured at stream time t_state_s, starting at the first
    setpoint at or after t_earliest_s; or why there is none. The state is carried to the
    splice instant with the error it has to the stream (the vehicle keeps following it
    until then): position = reference + error, velocity likewise. `work_budget` (lockstep):
    plan with route-lp's LPs only and no wall-clock limit, so that the same state gives
    the same plan on every run."""
    k = int(np.searchsorted(stream.t_s, t_earliest_s - 1e-9))
    if k >= len(stream) - 1:
        return NoPlan("the stream ends before a new plan could start", False)
    frame, p = mission.frame, mission.problem
    ref_p, ref_v = reference_at(stream, t_state_s)
    pos = stream.pos_ned_m[k] + (np.asarray(pos_ned_m, float) - ref_p)
    vel = stream.vel_ned_mps[k] + (np.asarray(vel_ned_mps, float) - ref_v)
    xy = frame.from_ned(pos[:2].reshape(1, 2))[0]
    v = np.clip(frame.vec_from_ned(vel[:2].reshape(1, 2))[0],
                -0.999 * p.dynamics.v_max, 0.999 * p.dynamics.v_max)
    x0 = np.array([xy[0], v[0], xy[1], v[1]])
    problems = replan_problems(mission, budget, x0, drift_seen_m)
    spec = registry.get(PLANNER)
    params = mission.planner.params_for(PLANNER)
    limit_s: float | None = PLANNING_LIMIT_S / len(AUTHORITY_LADDER)
    if work_budget:
        params, limit_s = replace(params, fallback=False), None
    t0 = time.perf_counter()
    for problem, share in ((q, s) for q in problems for s in AUTHORITY_LADDER):
        # the headroom's acceleration first, then more of the vehicle's u_max (the headroom
        # is for corrections; a plan that brakes clear of the boxes comes first); each rung
        # gets a short time limit (route-lp from a fast state at a low bound may need its
        # MILP fallback: 1.8 s measured, against 50 ms with the whole u_max)
        result = spec.solve(_authority(problem, p, share), params,
                            np.random.default_rng(mission.planner.seed),
                            StopCondition(time_limit_s=limit_s))
        if result.plan is not None or result.status is PlanStatus.INVALID_START:
            break
    planning_s = time.perf_counter() - t0
    if result.plan is None:
        return NoPlan(f"no safe plan from ({xy[0]:.2f}, {xy[1]:.2f}) moving ({v[0]:.2f}, "
                      f"{v[1]:.2f}): {result.status.value} {result.message}".strip(),
                      result.status is PlanStatus.TIMEOUT)
    plan = retag_reach(result.plan, replace(problem, target=p.target))
    plan.planner, plan.mission, plan.seed = PLANNER, mission.name, mission.planner.seed
    new = compile_plan(plan, frame, limits)
    d0 = stream.pos_ned_m[k] - new.pos_ned_m[0]
    dv0 = stream.vel_ned_mps[k] - new.vel_ned_mps[0]
    d0[2] = dv0[2] = 0.0
    blend = min(blend_time_s(d0, dv0, blend_accel_mps2), max(new.duration_s, BLEND_MIN_S))
    off_p, off_v, off_a = hermite_offset(d0, dv0, blend, new.t_s)
    new = shaped(replace(new, pos_ned_m=new.pos_ned_m + off_p, vel_ned_mps=new.vel_ned_mps
                         + off_v, acc_ned_mps2=new.acc_ned_mps2 + off_a), budget.loop)
    t0_new = float(stream.t_s[k])
    joined = replace(
        stream,
        t_s=np.concatenate([stream.t_s[:k], t0_new + new.t_s]),
        pos_ned_m=np.vstack([stream.pos_ned_m[:k], new.pos_ned_m]),
        vel_ned_mps=np.vstack([stream.vel_ned_mps[:k], new.vel_ned_mps]),
        acc_ned_mps2=np.vstack([stream.acc_ned_mps2[:k], new.acc_ned_mps2]),
        reach_t_s=t0_new + new.reach_t_s,
        notes=[*stream.notes, *new.notes])
    return Splice(joined, k, plan, t0_new, blend, planning_s)
