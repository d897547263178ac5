"""The independent verifier: re-simulate a plan's inputs and check the spec, check by check.

It shares no validity code with the planners: the dynamics are rebuilt here from tau, and
the test between samples intersects, per step and per box, the time intervals in which each
axis of the parabola lies inside the box (the planners use a root-candidate test).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ras_mav.errors import TimeLimitError
from ras_mav.model import AvoidStrength, Box, Problem
from ras_mav.plan import Plan

TOL = 1e-9  # slack on bounds, for round-off in the plan's floats
STATE_TOL = 1e-6  # largest accepted |plan state - re-simulated state|
REST_TOL = 1e-6  # |v| at or below which the final state counts as at rest
_DENSE = 20  # sub-samples per step for the clearance figure

CHECKS = ("states", "domain", "avoid_samples", "avoid_between", "u_bound", "v_bound", "reach",
          "stay")


@dataclass
class Check:
    name: str
    ok: bool
    first_step: int | None = None  # first violating sample or step index
    first_time_s: float | None = None
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "ok": self.ok, "first_step": self.first_step,
                "first_time_s": self.first_time_s, "detail": self.detail}


@dataclass
class Verdict:
    """Each check separately; `ok` counts avoid_between only when avoid is continuous."""

    checks: dict[str, Check]
    avoid: AvoidStrength
    min_clearance: float  # smallest distance from the path (samples and between) to any box
    min_clearance_samples: float
    reach_index: int | None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def required(self) -> tuple[str, ...]:
        if self.avoid is AvoidStrength.CONTINUOUS:
            return tuple(c for c in CHECKS if c in self.checks)
        return tuple(c for c in CHECKS if c in self.checks and c != "avoid_between")

    @property
    def ok(self) -> bool:
        return all(self.checks[c].ok for c in self.required)

    @property
    def first_violation(self) -> Check | None:
        failed = [self.checks[c] for c in self.required if not self.checks[c].ok]
        if not failed:
            return None
        return min(failed, key=lambda c: (math.inf if c.first_time_s is None else c.first_time_s))

    def to_dict(self) -> dict[str, Any]:
        fv = self.first_violation
        return {
            "ok": self.ok,
            "avoid": self.avoid.value,
            "checks": {k: c.to_dict() for k, c in self.checks.items()},
            "required": list(self.required),
            "first_violation": fv.to_dict() if fv else None,
            "min_clearance": self.min_clearance,
            "min_clearance_samples": self.min_clearance_samples,
            "reach_index": self.reach_index,
            **self.extra,
        }

    def summary_lines(self) -> list[str]:
        lines = []
        for name, c in self.checks.items():
            mark = "ok  " if c.ok else "FAIL"
            note = "" if name in self.required else " (not required: avoid = sample)"
            where = "" if c.ok or c.first_step is None else (
                f" at step {c.first_step}, t = {c.first_time_s:.2f} s")
            text = f"  {mark} {name:<14}{where}{': ' + c.detail if c.detail else ''}{note}"
            lines.append(text.rstrip())
        lines.append(f"  min clearance {self.min_clearance:.4f} "
                     f"(samples {self.min_clearance_samples:.4f})")
        return lines


def simulate(tau_s: float, x0: np.ndarray, inputs: np.ndarray,
             deadline: float | None = None) -> np.ndarray:
    """Exact per-axis double integrator, written out here on purpose (not model.dynamics).
    `deadline` (time.monotonic()) bounds the work: past it, TimeLimitError."""
    inputs = np.asarray(inputs, float).reshape(-1, 2)
    out = np.empty((len(inputs) + 1, 4))
    out[0] = x0
    for k, (ux, uy) in enumerate(inputs):
        if deadline is not None and k % 4096 == 0 and time.monotonic() > deadline:
            raise TimeLimitError(f"verification stopped at step {k} of {len(inputs)}: past "
                                 "its time limit (raise it with --time-limit)")
        px, vx, py, vy = out[k]
        out[k + 1] = (px + vx * tau_s + 0.5 * ux * tau_s**2, vx + ux * tau_s,
                      py + vy * tau_s + 0.5 * uy * tau_s**2, vy + uy * tau_s)
    return out


def verify(problem: Problem, plan: Plan, deadline: float | None = None) -> Verdict:
    """Re-simulate plan.inputs from plan.x0 and check the spec of `problem` (by `deadline`,
    a time.monotonic() value, else TimeLimitError)."""
    resim = simulate(plan.tau_s, plan.x0, plan.inputs, deadline)
    checks: dict[str, Check] = {}
    if abs(plan.tau_s - problem.dynamics.tau_s) > 1e-12:
        checks["states"] = Check("states", False, 0, 0.0,
                                 f"plan tau {plan.tau_s} differs from mission tau "
                                 f"{problem.dynamics.tau_s}")
    elif plan.states.shape != resim.shape:
        checks["states"] = Check("states", False, 0, 0.0, "states do not match inputs in length")
    else:
        err = np.max(np.abs(plan.states - resim), axis=1)
        bad = np.nonzero(err > STATE_TOL)[0]
        start_off = np.max(np.abs(plan.x0 - problem.x0))
        if start_off > STATE_TOL:
            checks["states"] = Check("states", False, 0, 0.0,
                                     f"plan starts at {plan.x0.tolist()}, mission at "
                                     f"{problem.x0.tolist()}")
        elif len(bad):
            k = int(bad[0])
            checks["states"] = Check("states", False, k, k * plan.tau_s,
                                     f"stored state differs from re-simulation by {err[k]:.2e}")
        else:
            checks["states"] = Check("states", True, detail=f"max deviation {err.max():.1e}")
    verdict = check_trajectory(problem, resim, plan.inputs, plan.tau_s, plan.reach_index)
    verdict.checks = {**checks, **verdict.checks}
    return verdict


def check_trajectory(
    problem: Problem,
    states: np.ndarray,
    inputs: np.ndarray | None,
    tau_s: float,
    claimed_reach: int | None = None,
    rest_tol: float = REST_TOL,
    bound_tol: float = TOL,
) -> Verdict:
    """Check sampled states (N+1, 4) and, if given, the inputs (N, 2) between them.

    Without inputs (a flown track) the input of each step is the one that joins the two
    samples' velocities, u = (v[k+1] - v[k]) / tau, and the position between samples is
    that step's parabola from sample k.
    """
    states = np.asarray(states, float)
    if inputs is None:
        inputs = np.diff(states[:, [1, 3]], axis=0) / tau_s
    inputs = np.asarray(inputs, float).reshape(-1, 2)
    times = np.arange(len(states)) * tau_s
    f, dyn = problem.field, problem.dynamics
    checks: dict[str, Check] = {}

    def first(name: str, mask: np.ndarray, what: str, step_times: np.ndarray = times) -> None:
        idx = np.nonzero(mask)[0]
        if len(idx) == 0:
            checks[name] = Check(name, True)
        else:
            k = int(idx[0])
            checks[name] = Check(name, False, k, float(step_times[k]), what.format(k=k))

    pos = states[:, [0, 2]]
    out = ((pos[:, 0] < f.x_lo - bound_tol) | (pos[:, 0] > f.x_hi + bound_tol)
           | (pos[:, 1] < f.y_lo - bound_tol) | (pos[:, 1] > f.y_hi + bound_tol))
    lo, hi = _step_ranges(states, inputs, tau_s)
    out_between = ((lo[:, 0] < f.x_lo - bound_tol) | (hi[:, 0] > f.x_hi + bound_tol)
                   | (lo[:, 1] < f.y_lo - bound_tol) | (hi[:, 1] > f.y_hi + bound_tol))
    mask = np.concatenate([out[:-1] | out_between, out[-1:]])
    first("domain", mask, "position leaves the field")

    boxes = _box_array(problem.unsafe)
    in_box = np.zeros(len(states), bool)
    hits = np.zeros(len(inputs), bool)
    for rows, _cols in _pairs(pos, pos, boxes, 0.0):  # samples inside a closed box
        in_box[rows] = True
    for k, j in _step_box_pairs(lo, hi, boxes):  # steps whose range meets a box: exact test
        if not hits[k] and _step_meets_box(states[k], inputs[k], tau_s, boxes[j]):
            hits[k] = True
    first("avoid_samples", in_box, "sample inside an unsafe box")
    first("avoid_between", hits, "path between samples {k} and {k}+1 touches an unsafe box")

    first("u_bound", np.any(np.abs(inputs) > dyn.u_max + bound_tol, axis=1), "|u| > u_max")
    first("v_bound", np.any(np.abs(states[:, [1, 3]]) > dyn.v_max + bound_tol, axis=1),
          "|v| > v_max")

    tb, vt = problem.target.box, problem.target.v_tol
    in_xt = ((pos[:, 0] >= tb.x_lo - bound_tol) & (pos[:, 0] <= tb.x_hi + bound_tol)
             & (pos[:, 1] >= tb.y_lo - bound_tol) & (pos[:, 1] <= tb.y_hi + bound_tol)
             & np.all(np.abs(states[:, [1, 3]]) <= vt + bound_tol, axis=1))
    reach_idx = int(np.argmax(in_xt)) if in_xt.any() else None
    if reach_idx is None:
        checks["reach"] = Check("reach", False, None, None, "never inside the target set")
    elif claimed_reach is not None and claimed_reach != reach_idx:
        checks["reach"] = Check("reach", False, claimed_reach, claimed_reach * tau_s,
                                f"plan says reach at step {claimed_reach}, first in Xt is "
                                f"{reach_idx}")
    else:
        checks["reach"] = Check("reach", True, detail=f"step {reach_idx}, t = "
                                f"{reach_idx * tau_s:.2f} s")
    if reach_idx is None:
        checks["stay"] = Check("stay", False, None, None, "nothing to stay in")
    else:
        leave = ~in_xt[reach_idx:]
        stay_lo, stay_hi = lo[reach_idx:], hi[reach_idx:]
        leave_between = ((stay_lo[:, 0] < tb.x_lo - bound_tol)
                         | (stay_hi[:, 0] > tb.x_hi + bound_tol)
                         | (stay_lo[:, 1] < tb.y_lo - bound_tol)
                         | (stay_hi[:, 1] > tb.y_hi + bound_tol))
        leave[: len(leave_between)] |= leave_between
        bad = np.nonzero(leave)[0]
        speed_end = float(np.max(np.abs(states[-1, [1, 3]])))
        if len(bad):
            k = reach_idx + int(bad[0])
            checks["stay"] = Check("stay", False, k, k * tau_s, "leaves the target set")
        elif speed_end > rest_tol:
            k = len(states) - 1
            checks["stay"] = Check("stay", False, k, k * tau_s,
                                   f"not at rest at the end (|v| = {speed_end:.2e} > {rest_tol:g})")
        else:
            checks["stay"] = Check("stay", True, detail="ends at rest inside the target")

    clear_s, clear_d = _clearances(states, inputs, tau_s, lo, hi, boxes)
    return Verdict(checks, problem.avoid, clear_d, clear_s, reach_idx)


def _step_ranges(states: np.ndarray, inputs: np.ndarray, tau: float):
    """Per step, per axis, the min and max position over t in [0, tau]: (N, 2) each."""
    p0, v0 = states[:-1][:, [0, 2]], states[:-1][:, [1, 3]]
    a = inputs
    p1 = p0 + v0 * tau + 0.5 * a * tau**2
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(a != 0, -v0 / np.where(a != 0, a, 1.0), -1.0)
    inside = (t_star > 0) & (t_star < tau)
    pk = p0 + v0 * t_star + 0.5 * a * t_star**2
    lo = np.minimum(p0, p1)
    hi = np.maximum(p0, p1)
    lo = np.where(inside, np.minimum(lo, pk), lo)
    hi = np.where(inside, np.maximum(hi, pk), hi)
    return lo, hi


_CHUNK = 1 << 21  # (rows x boxes) elements per vectorised block: bounded memory


def _box_array(boxes: tuple[Box, ...]) -> np.ndarray:
    """(B, 4) bounds x_lo, x_hi, y_lo, y_hi."""
    return np.array([b.bounds for b in boxes], float).reshape(-1, 4)


def _pairs(lo: np.ndarray, hi: np.ndarray, boxes: np.ndarray, pad: float):
    """Blocks of (row indices, box indices) where the range [lo, hi] (R, 2) meets a box
    grown by pad: the spatial filter that keeps every exact test local."""
    if len(boxes) == 0:
        return
    step = max(1, _CHUNK // len(boxes))
    for r0 in range(0, len(lo), step):
        a, b = lo[r0:r0 + step, None, :], hi[r0:r0 + step, None, :]
        bx = boxes[None, :, :]
        meet = ((b[..., 0] >= bx[..., 0] - pad) & (a[..., 0] <= bx[..., 1] + pad)
                & (b[..., 1] >= bx[..., 2] - pad) & (a[..., 1] <= bx[..., 3] + pad))
        rows, cols = np.nonzero(meet)
        if len(rows):
            yield rows + r0, cols


def _step_box_pairs(lo: np.ndarray, hi: np.ndarray, boxes: np.ndarray):
    """(step, box) pairs whose step's position range meets the box (1e-12 slack)."""
    for rows, cols in _pairs(lo, hi, boxes, 1e-12):
        yield from zip(rows.tolist(), cols.tolist())


def _steps_meet_box(states: np.ndarray, inputs: np.ndarray, tau: float, box: Box) -> np.ndarray:
    """Per step (N,): does its parabola meet the closed box? (The exact test, step by step.)"""
    b = np.array(box.bounds, float)
    return np.array([_step_meets_box(states[k], inputs[k], tau, b) for k in range(len(inputs))],
                    bool)


def _step_meets_box(x: np.ndarray, u: np.ndarray, tau: float, box: np.ndarray) -> bool:
    """Do the time sets {t: x(t) in [x_lo, x_hi]} and {t: y(t) in [y_lo, y_hi]} meet?"""
    px, vx, py, vy = (float(c) for c in x)
    ux, uy = float(u[0]), float(u[1])
    ix = _inside_intervals(px, vx, ux, float(box[0]), float(box[1]), tau)
    if not ix:
        return False
    iy = _inside_intervals(py, vy, uy, float(box[2]), float(box[3]), tau)
    return any(max(a0, b0) <= min(a1, b1) + 1e-12 for a0, a1 in ix for b0, b1 in iy)


def _inside_intervals(p: float, v: float, u: float, lo: float, hi: float, tau: float):
    """Closed intervals of t in [0, tau] where lo <= p + v t + u t²/2 <= hi."""
    cuts = [0.0, tau]
    for level in (lo, hi):
        a, b, c = 0.5 * u, v, p - level
        if abs(a) > 1e-15:
            d = b * b - 4 * a * c
            if d >= 0:
                r = math.sqrt(d)
                cuts += [(-b - r) / (2 * a), (-b + r) / (2 * a)]
        elif abs(b) > 1e-15:
            cuts.append(-c / b)
    cuts = sorted({min(max(t, 0.0), tau) for t in cuts})

    def inside(t: float) -> bool:
        y = p + v * t + 0.5 * u * t * t
        return lo - 1e-12 <= y <= hi + 1e-12

    spans: list[tuple[float, float]] = []
    for t in cuts:  # isolated touching points count: the boxes are closed
        if inside(t):
            spans.append((t, t))
    for t0, t1 in zip(cuts, cuts[1:]):
        if inside(0.5 * (t0 + t1)):
            spans.append((t0, t1))
    return spans


def _dense_positions(states: np.ndarray, inputs: np.ndarray, tau: float) -> np.ndarray:
    if len(inputs) == 0:
        return states[:, [0, 2]]
    t = np.linspace(0.0, tau, _DENSE + 1)[1:-1]
    p0, v0 = states[:-1][:, [0, 2]], states[:-1][:, [1, 3]]
    pts = (p0[:, None, :] + v0[:, None, :] * t[None, :, None]
           + 0.5 * inputs[:, None, :] * t[None, :, None] ** 2)
    return pts.reshape(-1, 2)


def _distances(p: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Euclidean distance of positions p (M, 2) to one box (0 on or inside it)."""
    dx = np.maximum(np.maximum(box[0] - p[:, 0], p[:, 0] - box[1]), 0.0)
    dy = np.maximum(np.maximum(box[2] - p[:, 1], p[:, 1] - box[3]), 0.0)
    return np.hypot(dx, dy)


def _clearances(states: np.ndarray, inputs: np.ndarray, tau: float, lo: np.ndarray,
                hi: np.ndarray, boxes: np.ndarray) -> tuple[float, float]:
    """(smallest distance of the samples to a box, of the path: samples and between).

    Only boxes within the samples' clearance plus the longest step of the path can be
    nearer to a point between samples, so only those are measured densely.
    """
    pos = states[:, [0, 2]]
    if len(boxes) == 0 or len(pos) == 0:
        return math.inf, math.inf
    step = max(1, _CHUNK // len(boxes))
    per_box = np.full(len(boxes), math.inf)
    for r0 in range(0, len(pos), step):
        q = pos[r0:r0 + step]
        dx = np.maximum(np.maximum(boxes[None, :, 0] - q[:, None, 0],
                                   q[:, None, 0] - boxes[None, :, 1]), 0.0)
        dy = np.maximum(np.maximum(boxes[None, :, 2] - q[:, None, 1],
                                   q[:, None, 1] - boxes[None, :, 3]), 0.0)
        per_box = np.minimum(per_box, np.hypot(dx, dy).min(axis=0))
    clear_s = float(per_box.min())
    if len(inputs) == 0:
        return clear_s, clear_s
    reach = float(np.max(np.hypot(*(hi - lo).T))) if len(lo) else 0.0
    dense = _dense_positions(states, inputs, tau)
    near = np.nonzero(per_box <= clear_s + reach + 1e-9)[0]
    clear_d = min([clear_s, *(float(np.min(_distances(dense, boxes[j]))) for j in near)])
    return clear_s, clear_d
