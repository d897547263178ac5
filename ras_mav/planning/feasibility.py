"""Can a start be saved? Classify it feasible or infeasible, with the reason, in bounded time.

A state is feasible when the vehicle can come to rest without touching a box or leaving the
field, and the target is reachable from there (from rest, every point of a connected free
space can reach the target). The tests, cheapest first:

0. **geometry** (`unreachable_reason`, below): the target lies inside the boxes, or in a
   piece of the free space that the start's piece does not meet (exact, in milliseconds);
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

The geometric test: positions move continuously, so a plan exists only if the start and
some point of the target box lie in one connected piece of the free space: the field minus
the closed boxes (inflated by the margin being asked about). With axis-aligned boxes this
is decided exactly on the cell decomposition that the boxes' own edges induce (the
"rectangular decomposition" of Lozano-Pérez, "Spatial planning: a configuration space
approach", IEEE Trans. Computers 1983): every cell between consecutive edge coordinates is
wholly inside some box or wholly free, and two free cells sharing an edge are joined (the
closed boxes cannot leave a path through a corner point alone), so the 4-connected
components of the free cells (`scipy.ndimage.label`) are those of the free space. A box
that touches no other box and not the field's edge cannot disconnect anything (removing a
disc from a connected open set leaves it connected), so only touching boxes are drawn: on
fields with separated boxes there is no grid at all. Beyond 2 million cells the grid is
uniform instead, with only the cells wholly inside one box blocked: an over-approximation
of the free space, so "not reachable" remains a proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ras_mav.model import Box, Problem
from ras_mav.planning.milp import solve_horizon

_MAX_CELLS = 2_000_000  # above this, the connectivity grid is uniform (conservative)


@dataclass
class Feasibility:
    """status: "feasible", "infeasible" or "unknown"; escape (M, 2) brings x0 to rest."""

    status: str
    reason: str
    test: str  # which test decided: geometry, wall, brake, box, milp
    escape: np.ndarray | None = None


def classify(problem: Problem, milp_time_limit_s: float = 5.0) -> Feasibility:
    """Classify problem.x0 at zero margin (the caller checks the start is valid)."""
    p = problem.with_margin(0.0)
    geo = unreachable_reason(p)
    if geo:
        return Feasibility("infeasible", geo, "geometry")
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


def unreachable_reason(problem: Problem, extra: float = 0.0) -> str | None:
    """Why no path reaches the target at the problem's margin, or None (a path may exist).

    extra: inflate the boxes by this much more (a planner's own clearance on top of the
    margin, e.g. route-lp's `route.route_clearance`), so that the answer is about its paths.

    "target inside box 2", "target covered by boxes 1, 4", "target not reachable: enclosed
    by boxes 1, 3, 4" (the piece of free space the target lies in, and its walls), or
    "... start enclosed by ..." when the start's piece is the smaller one. The caller has
    checked that the start is in the field and outside every (inflated) box.
    """
    f, t = problem.field, problem.target.box
    facts = _facts(f.bounds, t.bounds, tuple(b.bounds for b in problem.unsafe),
                   float(problem.margin) + extra)
    if isinstance(facts, str):
        return facts
    if facts is None:
        return None
    boxes, walls, tb = facts
    return _enclosure_reason(boxes, walls, f, tb, (float(problem.x0[0]), float(problem.x0[2])))


@lru_cache(maxsize=64)
def _facts(fb: tuple[float, float, float, float], t: tuple[float, float, float, float],
           unsafe: tuple[tuple[float, float, float, float], ...], grow: float
           ) -> str | None | tuple[np.ndarray, np.ndarray, tuple[float, float, float, float]]:
    """What does not depend on the start, once per geometry: a reason (the target is
    outside the field or covered), None (no box touches another: connected), or the
    inflated boxes, the indices of the touching ones and the target box in the field."""
    f = Box(*fb)
    boxes = np.array(unsafe, float).reshape(-1, 4) + np.array([-grow, grow, -grow, grow])
    tb = (max(t[0], f.x_lo), min(t[1], f.x_hi), max(t[2], f.y_lo), min(t[3], f.y_hi))
    if tb[0] > tb[1] or tb[2] > tb[3]:
        return "target box lies outside the field"
    covered = _cover_reason(boxes, tb)
    if covered:
        return covered
    walls = np.nonzero(_touching(boxes, f))[0]
    if len(walls) == 0:
        return None
    boxes.flags.writeable = False
    walls.flags.writeable = False
    return boxes, walls, tb


def _touching(boxes: np.ndarray, f: Box) -> np.ndarray:
    """(B,) bool: boxes that touch or overlap another box or the field's edge."""
    edge = ((boxes[:, 0] <= f.x_lo) | (boxes[:, 1] >= f.x_hi)
            | (boxes[:, 2] <= f.y_lo) | (boxes[:, 3] >= f.y_hi))
    inside = ((boxes[:, 1] >= f.x_lo) & (boxes[:, 0] <= f.x_hi)
              & (boxes[:, 3] >= f.y_lo) & (boxes[:, 2] <= f.y_hi))
    out = edge & inside
    order = np.argsort(boxes[:, 0])
    b = boxes[order]
    for i in range(len(b)):  # sweep in x: the boxes after i that start before i ends
        j = int(np.searchsorted(b[:, 0], b[i, 1], side="right"))
        if j <= i + 1:
            continue
        cand = b[i + 1:j]
        meet = (cand[:, 2] <= b[i, 3]) & (cand[:, 3] >= b[i, 2])
        if meet.any():
            out[order[i]] = True
            out[order[i + 1:j][meet]] = True
    return out & inside


def _cover_reason(boxes: np.ndarray, tb: tuple[float, float, float, float]) -> str | None:
    """'target inside box i' / 'target covered by boxes ...' when no point of it is free."""
    meet = ((boxes[:, 1] >= tb[0]) & (boxes[:, 0] <= tb[1])
            & (boxes[:, 3] >= tb[2]) & (boxes[:, 2] <= tb[3]))
    idx = np.nonzero(meet)[0]
    if len(idx) == 0:
        return None
    b = boxes[idx]
    whole = ((b[:, 0] <= tb[0]) & (b[:, 1] >= tb[1]) & (b[:, 2] <= tb[2]) & (b[:, 3] >= tb[3]))
    if whole.any():
        return f"target inside box {int(idx[np.argmax(whole)])}"
    xs = np.unique(np.clip(np.concatenate([b[:, :2].ravel(), tb[:2]]), tb[0], tb[1]))
    ys = np.unique(np.clip(np.concatenate([b[:, 2:].ravel(), tb[2:]]), tb[2], tb[3]))
    if len(xs) < 2 or len(ys) < 2 or not _cells(b, xs, ys).all():
        return None
    return "target covered by boxes " + ", ".join(str(int(i)) for i in idx)


def _cells(boxes: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """(len(xs) - 1, len(ys) - 1) bool: the grid cells that lie wholly inside some box."""
    out = np.zeros((len(xs) - 1, len(ys) - 1), bool)
    i0 = np.searchsorted(xs, boxes[:, 0], side="left")
    i1 = np.searchsorted(xs, boxes[:, 1], side="right") - 1
    j0 = np.searchsorted(ys, boxes[:, 2], side="left")
    j1 = np.searchsorted(ys, boxes[:, 3], side="right") - 1
    for k in range(len(boxes)):
        out[i0[k]:i1[k], j0[k]:j1[k]] = True
    return out


def _grid(wb: np.ndarray, f: Box, tb: tuple[float, float, float, float]
          ) -> tuple[np.ndarray, np.ndarray, bool]:
    """(xs, ys, exact): the boxes' own edge coordinates when the grid stays small, else a
    uniform grid of about _MAX_CELLS cells (conservative: only cells wholly inside a box
    count as blocked, so "unreachable" stays a proof, though a thin wall may be missed)."""
    xs = np.unique(np.clip(np.concatenate([wb[:, :2].ravel(), [f.x_lo, f.x_hi, tb[0], tb[1]]]),
                           f.x_lo, f.x_hi))
    ys = np.unique(np.clip(np.concatenate([wb[:, 2:].ravel(), [f.y_lo, f.y_hi, tb[2], tb[3]]]),
                           f.y_lo, f.y_hi))
    if (len(xs) - 1) * (len(ys) - 1) <= _MAX_CELLS:
        return xs, ys, True
    w, h = f.x_hi - f.x_lo, f.y_hi - f.y_lo
    k = math.sqrt(_MAX_CELLS / max(w * h, 1e-12))
    nx, ny = max(int(w * k), 1), max(int(h * k), 1)
    return np.linspace(f.x_lo, f.x_hi, nx + 1), np.linspace(f.y_lo, f.y_hi, ny + 1), False


def _cell(v: float, grid: np.ndarray) -> int:
    """The grid cell whose closure holds coordinate v (the right one on a line)."""
    return int(np.clip(np.searchsorted(grid, v, side="right") - 1, 0, len(grid) - 2))


@lru_cache(maxsize=64)
def _pieces(key: tuple[tuple[float, ...], tuple[float, ...], bytes]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(xs, ys, covered cells, piece labels, the labels of the target's pieces) of one
    geometry (field, target box, wall boxes as bytes): computed once, then every start of
    that map is a lookup."""
    from scipy import ndimage  # lazy: keeps importing the planners cheap

    fb, tb, raw = key
    f = Box(*fb)
    wb = np.frombuffer(raw, float).reshape(-1, 4)
    xs, ys, _ = _grid(wb, f, (tb[0], tb[1], tb[2], tb[3]))
    covered = _cells(wb, xs, ys)
    labels, _ = ndimage.label(~covered)
    ti0, ti1 = _cell(tb[0], xs), int(np.searchsorted(xs, tb[1], side="left"))
    tj0, tj1 = _cell(tb[2], ys), int(np.searchsorted(ys, tb[3], side="left"))
    target_labels = np.unique(labels[ti0:max(ti1, ti0 + 1), tj0:max(tj1, tj0 + 1)])
    out = (xs, ys, covered, labels, target_labels[target_labels > 0])
    for a in out:
        a.flags.writeable = False  # shared by every later call: read-only
    return out


def _enclosure_reason(boxes: np.ndarray, walls: np.ndarray, f: Box,
                      tb: tuple[float, float, float, float],
                      start: tuple[float, float]) -> str | None:
    from scipy import ndimage  # lazy: keeps importing the planners cheap

    wb = boxes[walls].copy()
    thin = 1e-9  # a zero-width box still blocks: it is given a sliver of width
    wb[:, 1] = np.maximum(wb[:, 1], wb[:, 0] + thin)
    wb[:, 3] = np.maximum(wb[:, 3], wb[:, 2] + thin)
    xs, ys, covered, labels, target_labels = _pieces((f.bounds, tb, wb.tobytes()))
    s = labels[_cell(start[0], xs), _cell(start[1], ys)]
    if s == 0 or s in target_labels or len(target_labels) == 0:
        return None  # reachable, or not decidable on this grid
    target_piece = np.isin(labels, target_labels)
    start_piece = labels == s
    area_t, area_s = _area(target_piece, xs, ys), _area(start_piece, xs, ys)
    piece, who = (start_piece, "start ") if area_s < area_t else (target_piece, "")
    near = ndimage.binary_dilation(piece) & covered
    i0 = np.searchsorted(xs, wb[:, 0], side="left")
    i1 = np.searchsorted(xs, wb[:, 1], side="right") - 1
    j0 = np.searchsorted(ys, wb[:, 2], side="left")
    j1 = np.searchsorted(ys, wb[:, 3], side="right") - 1
    enclosing = [int(walls[k]) for k in range(len(wb))
                 if near[i0[k]:i1[k], j0[k]:j1[k]].any()]
    edge = bool(piece[0].any() or piece[-1].any() or piece[:, 0].any() or piece[:, -1].any())
    names = ", ".join(str(i) for i in sorted(enclosing))
    what = f"boxes {names}" if len(enclosing) > 1 else f"box {names}"
    return f"target not reachable: {who}enclosed by {what}" + (" and the field's edge"
                                                                 if edge else "")


def _area(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> float:
    """Area of the cells of a mask."""
    return float(np.diff(xs) @ mask @ np.diff(ys))
