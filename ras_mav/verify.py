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

    in_box = np.zeros(len(states), bool)
    hits = np.zeros(len(inputs), bool)
    for box in problem.unsafe:
        in_box |= ((pos[:, 0] >= box.x_lo) & (pos[:, 0] <= box.x_hi)
                   & (pos[:, 1] >= box.y_lo) & (pos[:, 1] <= box.y_hi))
        hits |= _steps_meet_box(states, inputs, tau_s, box)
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

    clear_s = _clearance(pos, problem.unsafe)
    dense = _dense_positions(states, inputs, tau_s)
    clear_d = min(clear_s, _clearance(dense, problem.unsafe))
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


def _steps_meet_box(states: np.ndarray, inputs: np.ndarray, tau: float, box: Box) -> np.ndarray:
    """Per step: do the time sets {t: x(t) in [x_lo, x_hi]} and {t: y(t) in ...} meet?"""
    out = np.zeros(len(inputs), bool)
    for k in range(len(inputs)):
        px, vx, py, vy = states[k]
        ux, uy = inputs[k]
        ix = _inside_intervals(px, vx, ux, box.x_lo, box.x_hi, tau)
        if not ix:
            continue
        iy = _inside_intervals(py, vy, uy, box.y_lo, box.y_hi, tau)
        out[k] = any(max(a0, b0) <= min(a1, b1) + 1e-12 for a0, a1 in ix for b0, b1 in iy)
    return out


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


def _clearance(pos: np.ndarray, boxes: tuple[Box, ...]) -> float:
    if not boxes or len(pos) == 0:
        return math.inf
    return float(min(np.min(b.distances(pos)) for b in boxes))
