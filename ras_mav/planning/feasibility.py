"""Can a start be saved? Classify it feasible or infeasible, with the reason, in bounded time.

A state is feasible when the vehicle can come to rest without touching a box or leaving the
field (from rest, every point of a connected free space can reach the target). The tests,
cheapest first:

1. **wall**: per axis, full braking from v stops v²/(2 u_max) further on; past the field's
   edge there is no way out (exact);
2. **brake**: deadbeat braking on both axes (`DoubleIntegrator.brake_inputs`) is checked
   step by step against the boxes; clear means feasible, and gives the escape inputs;
3. **box**: a reachability proof. With u = -u_max held, the position along the axis of
   motion is the smallest any trajectory can have at every time; if even that one reaches
   the box's face (at t_late), every trajectory meets the face by t_late. If by then the
   set of positions reachable on the other axis (clipped to the field) still lies inside
   the box's extent, the vehicle must touch the box (continuous time, so exact for any
   sampled input as well);
4. **milp**: otherwise a short-horizon MILP ("stop anywhere", chord-safe) looks for an
   evasive stop; none within the horizon is reported as infeasible, with that reason.

Reachable-set arguments after Mitchell, Bayen & Tomlin, "A time-dependent Hamilton-Jacobi
formulation of reachable sets" (IEEE TAC 2005), specialised to the per-axis double
integrator, whose reachable positions at time t form an interval per axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ras_mav.model import Problem
from ras_mav.planning.milp import solve_horizon


@dataclass
class Feasibility:
    """status: "feasible", "infeasible" or "unknown"; escape (M, 2) brings x0 to rest."""

    status: str
    reason: str
    test: str  # which test decided: wall, brake, box, milp
    escape: np.ndarray | None = None


def classify(problem: Problem, milp_time_limit_s: float = 5.0) -> Feasibility:
    """Classify problem.x0 at zero margin (the caller checks the start is valid)."""
    p = problem.with_margin(0.0)
    dyn, f = p.dynamics, p.field
    x0 = np.asarray(p.x0, float)
    a = dyn.u_max
    axes = ((0, 1, "x", f.x_lo, f.x_hi), (2, 3, "y", f.y_lo, f.y_hi))
    for ip, iv, name, lo, hi in axes:
        pos, v = float(x0[ip]), float(x0[iv])
        need = v * v / (2 * a)
        if v > 0 and pos + need > hi + 1e-12:
            return Feasibility("infeasible", f"cannot stop before the wall {name} = {hi:g}: "
                               f"braking needs {need:.2f}, {hi - pos:.2f} available", "wall")
        if v < 0 and pos - need < lo - 1e-12:
            return Feasibility("infeasible", f"cannot stop before the wall {name} = {lo:g}: "
                               f"braking needs {need:.2f}, {pos - lo:.2f} available", "wall")
    brake = dyn.brake_inputs(np.array([x0[1], x0[3]]))
    x = x0.copy()
    clear = True
    for u in brake:
        if not p.step_valid(x, u):
            clear = False
            break
        x = dyn.step(x, u)
    if clear:
        return Feasibility("feasible", "full braking stops clear", "brake", brake)
    proof = _box_proof(p)
    if proof:
        return Feasibility("infeasible", proof, "box")
    horizon = 2 * int(math.ceil(dyn.v_max / (dyn.u_max * dyn.tau_s)))
    out = solve_horizon(p, horizon, stop_anywhere=True, time_limit_s=milp_time_limit_s)
    if out.status == "feasible":
        return Feasibility("feasible", "an evasive stop exists", "milp", out.inputs)
    if out.status == "infeasible":
        return Feasibility("infeasible", f"no collision-free stop within {horizon} steps "
                           f"(MILP, chord-safe)", "milp")
    return Feasibility("unknown", "the evasive-stop search timed out", "milp")


def _box_proof(p: Problem) -> str:
    """A reason the vehicle must touch some box, or "" when this test cannot show it."""
    x0, dyn, f = p.x0, p.dynamics, p.field
    a, vmax = dyn.u_max, dyn.v_max
    for i, box in enumerate(p.unsafe):
        for ip, iv, jp, jv in ((0, 1, 2, 3), (2, 3, 0, 1)):
            pos, v = float(x0[ip]), float(x0[iv])
            lo, hi = (box.x_lo, box.x_hi) if ip == 0 else (box.y_lo, box.y_hi)
            olo, ohi = (box.y_lo, box.y_hi) if ip == 0 else (box.x_lo, box.x_hi)
            flo, fhi = (f.y_lo, f.y_hi) if ip == 0 else (f.x_lo, f.x_hi)
            if v > 0 and pos < lo:
                gap, speed = lo - pos, v
            elif v < 0 and pos > hi:
                gap, speed = pos - hi, -v
            else:
                continue
            need = speed * speed / (2 * a)
            if need < gap:
                continue
            t_late = (speed - math.sqrt(max(speed * speed - 2 * a * gap, 0.0))) / a
            q, w = float(x0[jp]), float(x0[jv])
            if not olo <= q <= ohi:
                continue
            q_max = min(q + _reach(w, t_late, a, vmax), fhi)
            q_min = max(q - _reach(-w, t_late, a, vmax), flo)
            if olo <= q_min and q_max <= ohi:
                return (f"cannot stop before box {i}: braking needs {need:.2f}, "
                        f"{gap:.2f} available")
    return ""


def _reach(v: float, t: float, a: float, vmax: float) -> float:
    """Largest displacement in time t from velocity v with |u| <= a, |v| <= vmax."""
    t1 = max((vmax - v) / a, 0.0)
    if t <= t1:
        return v * t + 0.5 * a * t * t
    return v * t1 + 0.5 * a * t1 * t1 + vmax * (t - t1)
