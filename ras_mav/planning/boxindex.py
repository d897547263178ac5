"""Fast exact validity for the baseline planners (astar, prm, apf) on fields with many boxes.

The exact tests are the Problem's own (`step_clear`, the parabola test per step); what this
adds is a vectorised pre-filter: only the (margin-inflated) boxes that meet the bounding box
of a motion are tested exactly, so a motion costs one numpy pass over the boxes, not a
Python loop over them. Straight rest-to-rest segments (prm) get an exact slab test.
"""

from __future__ import annotations

import numpy as np

from ras_mav.model import AvoidStrength, Box, Problem
from ras_mav.model.problem import step_clear
from ras_mav.model.sets import axis_range
from ras_mav.plan import Plan

_TOL = 1e-9


class BoxIndex:
    """The problem's planning boxes as an (n, 4) array [x_lo, x_hi, y_lo, y_hi]."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.boxes = problem.planning_boxes
        self.arr = (np.array([b.bounds for b in self.boxes], float) if self.boxes
                    else np.zeros((0, 4)))
        self.field = problem.field

    def near(self, x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> tuple[Box, ...]:
        """The boxes meeting the closed rectangle (with round-off slack)."""
        a = self.arr
        hit = ((a[:, 0] <= x_hi + _TOL) & (a[:, 1] >= x_lo - _TOL)
               & (a[:, 2] <= y_hi + _TOL) & (a[:, 3] >= y_lo - _TOL))
        return tuple(self.boxes[i] for i in np.flatnonzero(hit))

    def point_free(self, px: float, py: float) -> bool:
        f = self.field
        if not (f.x_lo <= px <= f.x_hi and f.y_lo <= py <= f.y_hi):
            return False
        return not self.near(px, px, py, py)

    def motion_valid(self, x: np.ndarray, u: np.ndarray, steps: int,
                     near: tuple[Box, ...] | None = None) -> bool:
        """Constant input u (2,) for `steps` samples from x (4,): velocity bound at every
        sample, and each step valid under the problem's avoid strength (exact). `near`: a
        superset of the boxes the motion can meet (else found here)."""
        dyn, prob = self.problem.dynamics, self.problem
        tau = dyn.tau_s
        px, vx, py, vy = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        ux, uy = float(u[0]), float(u[1])
        vmax = dyn.v_max + _TOL
        if abs(vx + steps * tau * ux) > vmax or abs(vy + steps * tau * uy) > vmax:
            return False  # the velocity is monotone under a constant input
        t_all = steps * tau
        x_lo, x_hi = axis_range(px, vx, ux, t_all)
        y_lo, y_hi = axis_range(py, vy, uy, t_all)
        f = self.field
        if (x_lo < f.x_lo - _TOL or x_hi > f.x_hi + _TOL or y_lo < f.y_lo - _TOL
                or y_hi > f.y_hi + _TOL):
            if prob.avoid is AvoidStrength.CONTINUOUS:
                return False
        if near is None:
            cand = self.near(x_lo, x_hi, y_lo, y_hi)
        else:
            cand = tuple(b for b in near if b.x_lo <= x_hi + _TOL and b.x_hi >= x_lo - _TOL
                         and b.y_lo <= y_hi + _TOL and b.y_hi >= y_lo - _TOL)
        h = 0.5 * tau * tau
        for _ in range(steps):
            if prob.avoid is AvoidStrength.CONTINUOUS:
                if not step_clear(f, cand, px, vx, py, vy, ux, uy, tau):
                    return False
            else:
                nx, ny = px + vx * tau + h * ux, py + vy * tau + h * uy
                if not (f.x_lo - _TOL <= nx <= f.x_hi + _TOL
                        and f.y_lo - _TOL <= ny <= f.y_hi + _TOL):
                    return False
                if any(b.contains(nx, ny) for b in cand):
                    return False
            px, py = px + vx * tau + h * ux, py + vy * tau + h * uy
            vx, vy = vx + tau * ux, vy + tau * uy
        return True

    def inputs_valid(self, x: np.ndarray, inputs: np.ndarray) -> bool:
        """A sequence of inputs (N, 2) from x, one step at a time."""
        dyn = self.problem.dynamics
        for u in inputs:
            if not self.motion_valid(x, u, 1):
                return False
            x = dyn.step(x, u)
        return True

    def segments_free(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """For segments p0[i] -> p1[i] (E, 2): does the closed segment miss every box? (E,)

        Exact slab test (Liang-Barsky), vectorised over edges × boxes; edges are sorted into
        spatial chunks and each chunk is tested only against the boxes meeting its extent."""
        out = np.ones(len(p0), bool)
        if not len(self.arr) or not len(p0):
            return out
        mid = 0.5 * (p0 + p1)
        cell = max(float(np.max(np.abs(p1 - p0))) if len(p0) else 1.0, 1.0) * 2.0
        order = np.lexsort((np.floor(mid[:, 1] / cell), np.floor(mid[:, 0] / cell)))
        for s in range(0, len(order), 256):
            idx = order[s:s + 256]
            q0, q1 = p0[idx], p1[idx]
            lo = np.minimum(q0, q1).min(axis=0)
            hi = np.maximum(q0, q1).max(axis=0)
            a = self.arr
            a = a[(a[:, 0] <= hi[0] + _TOL) & (a[:, 1] >= lo[0] - _TOL)
                  & (a[:, 2] <= hi[1] + _TOL) & (a[:, 3] >= lo[1] - _TOL)]
            if len(a):
                out[idx] = _segments_miss(q0, q1, a)
        return out


def _segments_miss(p0: np.ndarray, p1: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Liang-Barsky: segments (E, 2) against boxes a (B, 4); True where a segment misses all."""
    q0, d = p0[:, None, :], (p1 - p0)[:, None, :]
    t_lo = np.zeros((len(p0), len(a)))
    t_hi = np.ones((len(p0), len(a)))
    hit = np.ones((len(p0), len(a)), bool)
    for k, (lo, hi) in enumerate(((a[:, 0], a[:, 1]), (a[:, 2], a[:, 3]))):
        dk, ok = d[..., k], q0[..., k]
        flat = np.abs(dk) < 1e-15
        hit &= ~flat | ((ok >= lo - _TOL) & (ok <= hi + _TOL))
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - _TOL - ok) / dk, (hi + _TOL - ok) / dk
        t_lo = np.where(flat, t_lo, np.maximum(t_lo, np.minimum(ta, tb)))
        t_hi = np.where(flat, t_hi, np.minimum(t_hi, np.maximum(ta, tb)))
    hit &= t_lo <= t_hi
    return np.asarray(~hit.any(axis=1), bool)


def plan_from_inputs(problem: Problem, inputs: np.ndarray, planner: str, params: dict,
                     stats: dict) -> Plan:
    """Roll out, and mark reach_index as the first sample from which every later one is in Xt."""
    dyn = problem.dynamics
    inputs = np.asarray(inputs, float).reshape(-1, 2)
    states = dyn.rollout(problem.x0, inputs)
    inside = np.array([problem.in_target(s) for s in states])
    outside = np.flatnonzero(~inside)
    reach = int(outside[-1] + 1) if len(outside) else 0
    return Plan(tau_s=dyn.tau_s, x0=np.asarray(problem.x0, float).copy(), inputs=inputs,
                states=states, reach_index=min(reach, len(states) - 1), planner=planner,
                params=params, stats=stats)
