"""Artificial potential field (the paper's cheap reactive baseline) under the input bound.

Each sample: an attractive pull to the target box's centre (linear within 1 of it, of unit
size beyond) plus Khatib's repulsion, the gradient of 0.5 eta (1/d - 1/d0)², from every
margin-inflated box within d0, plus `swirl` times that repulsion turned 90° toward the
goal's side (a circulation term that slides the vehicle round a box instead of stopping in
front of it; swirl = 0 is the classic field), gives a desired velocity, capped at v_max
per axis and at the speed that can still stop before the nearest box (sqrt(u_max d)) and
before the goal; the input tracks it,
u = clip(k_v (v_des - v), ±u_max). Every step is checked exactly (`BoxIndex.motion_valid`);
if the step is invalid the vehicle brakes, and if braking is invalid too it gives up. In the
target box, once full braking stops inside it, the plan brakes to rest. Failures are
reported, never hidden: a local minimum (no progress to the goal for `stall_s`) or a
blocked step is status `failure` with the place in the message and `stats["local_minimum"]`;
the sample budget or the stop condition is `timeout`. The rng is unused (deterministic).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from ras_mav.model import Problem
from ras_mav.planning.base import (
    PlannerParams,
    PlannerSpec,
    PlanResult,
    PlanStatus,
    StopCondition,
    precheck,
)
from ras_mav.planning.boxindex import BoxIndex, plan_from_inputs

NAME = "apf"


@dataclass(frozen=True)
class ApfParams(PlannerParams):
    k_att: float = 1.0  # attractive gain (1/s): v_des = k_att (goal - p) near the goal
    eta: float = 0.1  # repulsive gain
    d0: float = 0.5  # repulsion range (field units) from each inflated box
    k_v: float = 4.0  # velocity-tracking gain (1/s)
    swirl: float = 3.0  # tangential share of the repulsion, turned toward the goal's side
    #                    (a circulation field: 0 is the classic APF, which stalls in front
    #                    of any box squarely between it and the goal)
    stall_s: float = 5.0  # no 0.05 progress toward the goal for this long: a local minimum
    max_time_s: float = 600.0  # flight-time budget of the rollout

    def __post_init__(self) -> None:
        if not (self.k_att > 0 and self.eta >= 0 and self.d0 > 0 and self.k_v > 0
                and self.stall_s > 0 and self.max_time_s > 0):
            raise ValueError("k_att, d0, k_v, stall_s, max_time_s must be > 0 and eta >= 0")


def _repulsion(arr: np.ndarray, p: np.ndarray, eta: float, d0: float) -> tuple[np.ndarray,
                                                                             float]:
    """Sum of the repulsive forces at p (2,) and the distance to the nearest box."""
    if not len(arr):
        return np.zeros(2), math.inf
    cx = np.clip(p[0], arr[:, 0], arr[:, 1])
    cy = np.clip(p[1], arr[:, 2], arr[:, 3])
    dx, dy = p[0] - cx, p[1] - cy
    d = np.hypot(dx, dy)
    near = (d < d0) & (d > 1e-9)
    f = np.zeros(2)
    if near.any():
        dn = d[near]
        mag = eta * (1.0 / dn - 1.0 / d0) / (dn * dn)
        f = np.array([np.sum(mag * dx[near] / dn), np.sum(mag * dy[near] / dn)])
    return f, float(d.min())


def _tangent(rep: np.ndarray, to_goal: np.ndarray) -> np.ndarray:
    """The repulsion turned by 90 degrees, to the side where the goal lies (0 if none)."""
    t = np.array([-rep[1], rep[0]])
    return t if float(t @ to_goal) >= 0 else -t


def solve(problem: Problem, params: ApfParams, rng: np.random.Generator,
          stop: StopCondition) -> PlanResult:
    t0 = time.perf_counter()
    early = precheck(problem)
    if early is not None:
        return early
    dyn, tb = problem.dynamics, problem.target.box
    tau, u_max, v_max = dyn.tau_s, dyn.u_max, dyn.v_max
    index = BoxIndex(problem)
    goal = np.array([0.5 * (tb.x_lo + tb.x_hi), 0.5 * (tb.y_lo + tb.y_hi)])
    x = np.asarray(problem.x0, float).copy()
    inputs: list[np.ndarray] = []
    best, best_k = math.inf, 0
    stats: dict = {"local_minimum": False}
    n_max = int(params.max_time_s / tau)
    for k in range(n_max):
        if stop.expired(k):
            return _fail(PlanStatus.TIMEOUT, f"stopped after {k} samples", stats, t0)
        p, v = x[[0, 2]], x[[1, 3]]
        if tb.contains(float(p[0]), float(p[1])):
            brake = dyn.brake_inputs(v)
            rest = dyn.rollout(x, brake)[-1] if len(brake) else x
            if (tb.contains(float(rest[0]), float(rest[2]))
                    and index.inputs_valid(x, brake)):
                inputs.extend(brake)
                stats["planning_time_s"] = time.perf_counter() - t0
                plan = plan_from_inputs(problem, np.array(inputs).reshape(-1, 2), NAME,
                                        asdict(params), stats)
                return PlanResult(PlanStatus.EXACT_SOLUTION, plan, None, stats,
                                  "at rest in the target")
        to_goal = goal - p
        dist = float(np.hypot(*to_goal))
        if dist < best - 0.05:
            best, best_k = dist, k
        elif (k - best_k) * tau > params.stall_s:
            stats["local_minimum"] = True
            return _fail(PlanStatus.FAILURE, f"local minimum near ({p[0]:.2f}, {p[1]:.2f}), "
                         f"{dist:.2f} from the goal after {k * tau:.1f} s", stats, t0)
        rep, d_min = _repulsion(index.arr, p, params.eta, params.d0)
        att = params.k_att * to_goal / max(dist, 1.0)  # linear within 1 of the goal, then conic
        v_des = att + rep + params.swirl * _tangent(rep, to_goal)
        speed = float(np.max(np.abs(v_des)))
        cap = min(v_max, math.sqrt(u_max * max(d_min - 0.02, 0.0)), math.sqrt(u_max * dist))
        if speed > cap:
            v_des *= cap / speed
        u = np.clip(params.k_v * (v_des - v), -u_max, u_max)
        if not index.motion_valid(x, u, 1):
            u = np.clip(-v / tau, -u_max, u_max)  # brake instead
            if not index.motion_valid(x, u, 1):
                stats["local_minimum"] = False
                return _fail(PlanStatus.FAILURE, f"blocked at ({p[0]:.2f}, {p[1]:.2f}) after "
                             f"{k * tau:.1f} s: neither the field's step nor braking is "
                             "valid", stats, t0)
        inputs.append(u)
        x = dyn.step(x, u)
    return _fail(PlanStatus.TIMEOUT, f"not in the target after {params.max_time_s:g} s of "
                 "flight", stats, t0)


def _fail(status: PlanStatus, message: str, stats: dict, t0: float) -> PlanResult:
    stats["planning_time_s"] = time.perf_counter() - t0
    return PlanResult(status, None, None, stats, message)


SPEC = PlannerSpec(NAME, solve, ApfParams,
    "artificial potential field under the input bound (reactive; reports "
    "local minima)")
