"""A* over a motion-primitive lattice in position and velocity (the paper's A* baseline).

A primitive holds one input u in {-u_max, 0, u_max}² for M samples (T = M tau). From rest,
every velocity reached is a multiple of dv = u_max T and every position the start plus a
multiple of q = u_max T²/2 per axis, so the lattice is exact: a state is four integers
(position in q, velocity in dv) and no state is rounded. Each primitive is checked exactly
(every step's parabola against the margin-inflated boxes, `BoxIndex.motion_valid`). The goal
is a lattice state at rest inside the target box, so a plan ends at rest in Xt. Cost is
time; the heuristic is the obstacle-free per-axis minimum time to rest in the target box
(the slower axis, bang-bang under u_max and v_max), a lower bound on any plan's remaining
time, hence admissible (and consistent). A start with velocity is first braked to rest.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import asdict, dataclass

import numpy as np

from ras_mav.maps import axis_rest_time_s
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

NAME = "astar"
_LEVELS = (-1, 0, 1)


@dataclass(frozen=True)
class AstarParams(PlannerParams):
    primitive_steps: int = 5  # M: samples of tau per primitive (lattice T = M tau)
    weight: float = 1.0  # f = g + weight h; 1 keeps A* optimal on the lattice
    max_expansions: int = 400_000

    def __post_init__(self) -> None:
        if self.primitive_steps < 1:
            raise ValueError("primitive_steps must be >= 1")
        if not self.weight >= 1.0:
            raise ValueError("weight must be >= 1")
        if self.max_expansions < 1:
            raise ValueError("max_expansions must be >= 1")


Key = tuple[int, int, int, int]  # (ix, jx, iy, jy): position / q, velocity / dv


def solve(problem: Problem, params: AstarParams, rng: np.random.Generator,
          stop: StopCondition) -> PlanResult:
    t0 = time.perf_counter()
    early = precheck(problem)
    if early is not None:
        return early
    dyn = problem.dynamics
    index = BoxIndex(problem)
    brake = dyn.brake_inputs(np.array([problem.x0[1], problem.x0[3]]))
    if not index.inputs_valid(problem.x0, brake):
        return PlanResult(PlanStatus.FAILURE, None, message="braking to rest from the start "
                          "touches a box or the field edge (the lattice starts at rest)")
    rest = dyn.rollout(problem.x0, brake)[-1]
    m = params.primitive_steps
    big_t = m * dyn.tau_s
    q, dv = 0.5 * dyn.u_max * big_t * big_t, dyn.u_max * big_t
    j_max = int(np.floor(dyn.v_max / dv + 1e-9))
    origin = (float(rest[0]), float(rest[2]))
    tgt = problem.target.box

    def state(k: Key) -> np.ndarray:
        return np.array([origin[0] + k[0] * q, k[1] * dv, origin[1] + k[2] * q, k[3] * dv])

    def h(k: Key) -> float:
        s = state(k)
        return params.weight * max(
            axis_rest_time_s(s[0], s[1], tgt.x_lo, tgt.x_hi, dyn.u_max, dyn.v_max),
            axis_rest_time_s(s[2], s[3], tgt.y_lo, tgt.y_hi, dyn.u_max, dyn.v_max))

    start: Key = (0, 0, 0, 0)
    g: dict[Key, int] = {start: 0}  # cost in primitives
    parent: dict[Key, tuple[Key, int, int]] = {}
    heap: list[tuple[float, float, int, Key]] = [(h(start), h(start), 0, start)]
    closed: set[Key] = set()
    counter, expansions, goal = 1, 0, None
    reach = q * (2 * j_max + 1) + big_t * dyn.v_max  # how far one primitive can move
    while heap:
        if stop.expired(expansions) or expansions >= params.max_expansions:
            break
        _, _, _, k = heapq.heappop(heap)
        if k in closed:
            continue
        closed.add(k)
        expansions += 1
        s = state(k)
        if k[1] == 0 and k[3] == 0 and tgt.contains(float(s[0]), float(s[2])):
            goal = k
            break
        near = index.near(s[0] - reach, s[0] + reach, s[2] - reach, s[2] + reach)
        for ax in _LEVELS:
            if abs(k[1] + ax) > j_max:
                continue
            for ay in _LEVELS:
                if abs(k[3] + ay) > j_max:
                    continue
                nk = (k[0] + 2 * k[1] + ax, k[1] + ax, k[2] + 2 * k[3] + ay, k[3] + ay)
                ng = g[k] + 1
                if nk in closed or ng >= g.get(nk, 1 << 60):
                    continue
                u = np.array([ax * dyn.u_max, ay * dyn.u_max])
                if not index.motion_valid(s, u, m, near):
                    continue
                g[nk] = ng
                parent[nk] = (k, ax, ay)
                hn = h(nk)
                heapq.heappush(heap, (ng * big_t + hn, hn, counter, nk))
                counter += 1
    elapsed = time.perf_counter() - t0
    stats = {"expansions": expansions, "generated": counter, "planning_time_s": elapsed,
             "lattice_q": q, "lattice_dv": dv}
    if goal is None:
        if not heap:
            return PlanResult(PlanStatus.FAILURE, None, stats=stats,
                              message="the open list emptied: no lattice path at this "
                                      f"resolution (T = {big_t:g} s)")
        return PlanResult(PlanStatus.TIMEOUT, None, stats=stats,
                          message=f"stopped after {expansions} expansions")
    moves: list[tuple[int, int]] = []
    k = goal
    while k in parent:
        k, ax, ay = parent[k]
        moves.append((ax, ay))
    prim = np.repeat(np.array(moves[::-1], float).reshape(-1, 2) * dyn.u_max, m, axis=0)
    inputs = np.vstack([brake.reshape(-1, 2), prim])
    plan = plan_from_inputs(problem, inputs, NAME, asdict(params), stats)
    return PlanResult(PlanStatus.EXACT_SOLUTION, plan, None, stats, "at rest in the target")


SPEC = PlannerSpec(NAME, solve, AstarParams,
    "A* over an exact motion-primitive lattice in position and velocity, "
    "minimum-time heuristic")
