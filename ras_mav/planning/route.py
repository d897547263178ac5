"""A cheap geometric route and the box-side assignment it implies, cached per mission geometry.

The route is a shortest path in a visibility graph over the corners of the boxes inflated by
the clearance margin and the chord gap (Lozano-Pérez & Wesley, "An algorithm for planning
collision-free paths among polyhedral obstacles", CACM 1979), with the per-axis speed limit's
metric: a straight segment (dx, dy) takes at least max(|dx|, |dy|) / v_max, so edge costs are
L-infinity lengths (a small Euclidean term breaks ties). The goal is the target box shrunk by
the same inflation; each node connects to its nearest point there.

The route is timed by the trapezoidal along-route profile of `model.profile` (acceleration
u_max, speed v_max, in the L-infinity measure) and scaled to a horizon of N steps. Step k
of the horizon is then given, for every box, the half-plane (one of the box's four sides)
that separates both of its route points from the box the most: a box-side assignment of
the big-M model of `milp.solve_horizon` with every binary fixed. With it, every avoid
constraint bounds one axis only, and the model splits into one linear program per axis (`axis_lp`).

Everything that depends only on the geometry (inflated boxes, nodes, their visibility and
the node-to-goal links) is built once per geometry and kept in a small LRU cache keyed on it.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ras_mav.model import Box, DoubleIntegrator, Problem, Target
from ras_mav.model.profile import Trapezoid

_SLACK = 1e-6  # the solver slack of milp.py, kept inside every bound
_NODE_OFFSET = 0.02  # route nodes sit this far outside the inflated corners (field units)
_TIE = 0.05  # weight of the Euclidean length in an edge's cost
_CACHE_SIZE = 32
_FULL_GRAPH_NODES = 200  # up to this many nodes, every visible pair is an edge
_NEIGHBOURS = 80  # above it, about this many nodes around each are candidates


@dataclass(frozen=True)
class Geometry:
    """What a route needs that depends only on the geometry (not on the start)."""

    boxes: tuple[Box, ...]  # unsafe boxes inflated by margin + chord gap + slack
    field: Box  # the field shrunk by chord gap + slack
    goal: Box  # the target box shrunk by chord gap + slack
    nodes: np.ndarray  # (M, 2) route nodes
    adj: tuple[tuple[tuple[int, float], ...], ...]  # per node: (neighbour, cost)
    goal_link: tuple[tuple[np.ndarray, float] | None, ...]  # per node: goal point and cost
    box_array: np.ndarray  # (B, 4) the inflated boxes' bounds, for vectorised tests
    radius: float = math.inf  # nodes are joined within this L-infinity distance


def route_clearance(dynamics: DoubleIntegrator) -> float:
    """How much further than the margin a route keeps from every box, at least: the chord
    gap and the solver slack, plus half the node offset, since two boxes' nodes need
    _NODE_OFFSET between their inflated faces. So a passage between two boxes carries a
    route at margin m iff it is at least 2 (m + route_clearance) wide (the margin rule)."""
    return dynamics.u_max * dynamics.tau_s**2 / 8.0 + _SLACK + 0.5 * _NODE_OFFSET


@dataclass(frozen=True)
class GeometryKey:
    """Everything a route geometry depends on (hashable: the cache key)."""

    dynamics: DoubleIntegrator
    field: Box
    unsafe: tuple[Box, ...]
    margin: float
    target: Target


def geometry_key(problem: Problem) -> GeometryKey:
    return GeometryKey(problem.dynamics, problem.field, tuple(problem.unsafe),
                       float(problem.margin), problem.target)


def geometry(problem: Problem, use_cache: bool = True) -> Geometry:
    """The problem's route geometry, from the cache when its key was seen before."""
    key = geometry_key(problem)
    return cached_geometry(key) if use_cache else _build(key)


@lru_cache(maxsize=_CACHE_SIZE)
def cached_geometry(key: GeometryKey) -> Geometry:
    """`_build`, memoised per geometry (`cached_geometry.cache_info()` counts hits)."""
    return _build(key)


def clear_cache() -> None:
    cached_geometry.cache_clear()


def _build(key: GeometryKey) -> Geometry:
    d = key.dynamics
    gap = d.u_max * d.tau_s**2 / 8.0 + _SLACK
    boxes = tuple(b.inflated(key.margin + gap) for b in key.unsafe)
    f = key.field
    field_in = Box(f.x_lo + gap, f.x_hi - gap, f.y_lo + gap, f.y_hi - gap)
    t = key.target.box
    goal = Box(t.x_lo + gap, t.x_hi - gap, t.y_lo + gap, t.y_hi - gap)
    box_array = np.array([bx.bounds for bx in boxes], float).reshape(-1, 4)
    nodes = _corner_nodes(box_array, field_in)
    m = len(nodes)
    radius = _neighbour_radius(m, field_in)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(m)]
    ii, jj = _pairs(nodes, radius)
    free = segments_free(box_array, nodes[ii], nodes[jj])
    ii, jj = ii[free], jj[free]
    dxy = np.abs(nodes[jj] - nodes[ii])
    costs = np.max(dxy, axis=1) + _TIE * np.hypot(dxy[:, 0], dxy[:, 1])  # as _cost
    for i, j, c in zip(ii.tolist(), jj.tolist(), costs.tolist()):
        adj[i].append((j, c))
        adj[j].append((i, c))
    links = _goal_links(box_array, goal, nodes, radius)
    return Geometry(boxes, field_in, goal, nodes, tuple(tuple(a) for a in adj), links, box_array,
                    radius)


def _corner_nodes(b: np.ndarray, field_in: Box) -> np.ndarray:
    """(M, 2): the inflated boxes' corners pushed out by _NODE_OFFSET, inside the field and
    outside every box (in the boxes' order, corner by corner)."""
    off = _NODE_OFFSET
    xs = np.stack([b[:, 0] - off, b[:, 1] + off], axis=1)  # (B, 2)
    ys = np.stack([b[:, 2] - off, b[:, 3] + off], axis=1)
    pts = np.stack([np.repeat(xs, 2, axis=1), np.tile(ys, (1, 2))], axis=2).reshape(-1, 2)
    keep = ((pts[:, 0] >= field_in.x_lo) & (pts[:, 0] <= field_in.x_hi)
            & (pts[:, 1] >= field_in.y_lo) & (pts[:, 1] <= field_in.y_hi))
    for lo in range(0, len(pts), 2048):  # chunks keep the (points, boxes) test small
        q = pts[lo:lo + 2048]
        inside = ((b[None, :, 0] < q[:, None, 0]) & (q[:, None, 0] < b[None, :, 1])
                  & (b[None, :, 2] < q[:, None, 1]) & (q[:, None, 1] < b[None, :, 3]))
        keep[lo:lo + 2048] &= ~inside.any(axis=1)
    return pts[keep]


def _neighbour_radius(m: int, field_in: Box) -> float:
    """L-infinity radius within which nodes are joined: every pair on small fields (the
    exact visibility graph); on large ones about _NEIGHBOURS nodes around each (a sparse
    visibility graph: long free runs become chains of short edges)."""
    if m <= _FULL_GRAPH_NODES:
        return math.inf
    area = max((field_in.x_hi - field_in.x_lo) * (field_in.y_hi - field_in.y_lo), 1e-12)
    return 0.5 * math.sqrt(_NEIGHBOURS * area / m)


def _pairs(nodes: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs i < j of the nodes within `radius` (L-infinity) of each other."""
    m = len(nodes)
    if not math.isfinite(radius):
        ii, jj = np.triu_indices(m, 1)
        return ii, jj
    from scipy.spatial import cKDTree  # lazy: keeps importing the planners cheap

    pairs = cKDTree(nodes).query_pairs(radius, p=np.inf, output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs[:, 0], pairs[:, 1]


def segments_free(b: np.ndarray, a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(K,) bool: does segment a[k]-e[k] miss the interior of every box b (B, 4)?

    Liang-Barsky clipping, vectorised; segments are bucketed by their midpoint on a grid so
    that each bucket is tested only against the boxes that can reach it.
    """
    k = len(a)
    out = np.ones(k, bool)
    if k == 0 or len(b) == 0:
        return out
    lo, hi = np.minimum(a, e), np.maximum(a, e)
    span = float(np.max(hi - lo)) if k else 0.0
    extent = np.ptp(np.concatenate([a, e]), axis=0)
    cell = max(span, float(np.max(extent)) / 64.0, 1e-9)
    mid = 0.5 * (lo + hi)
    origin = mid.min(axis=0)
    cx = np.floor((mid - origin) / cell).astype(np.int64)
    key = cx[:, 0] * (int(cx[:, 1].max()) + 1) + cx[:, 1]
    order = np.argsort(key, kind="stable")
    uniq, starts = np.unique(key[order], return_index=True)
    ends = np.append(starts[1:], k)
    for s0, s1 in zip(starts.tolist(), ends.tolist()):
        idx = order[s0:s1]
        blo, bhi = lo[idx].min(axis=0), hi[idx].max(axis=0)
        near = ((b[:, 1] > blo[0]) & (b[:, 0] < bhi[0]) & (b[:, 3] > blo[1])
                & (b[:, 2] < bhi[1]))
        if not near.any():
            continue
        nb = b[near]
        for c0 in range(0, len(idx), max(1, 2_000_000 // len(nb))):
            sub = idx[c0:c0 + max(1, 2_000_000 // len(nb))]
            out[sub] = ~_hits(a[sub], e[sub], nb).any(axis=1)
    return out


def _hits(a: np.ndarray, e: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, B) bool: segment k meets the interior of box j (the test of `segment_free`)."""
    ax, ay = a[:, 0:1], a[:, 1:2]
    dx, dy = e[:, 0:1] - ax, e[:, 1:2] - ay
    t0 = np.zeros((len(a), len(b)))
    t1 = np.ones((len(a), len(b)))
    miss = np.zeros((len(a), len(b)), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in ((-dx, ax - b[None, :, 0]), (dx, b[None, :, 1] - ax),
                     (-dy, ay - b[None, :, 2]), (dy, b[None, :, 3] - ay)):
            p = np.broadcast_to(p, q.shape)
            par = p == 0.0
            miss |= par & (q <= 1e-12)
            r = q / np.where(par, 1.0, p)
            t0 = np.where(~par & (p < 0), np.maximum(t0, r), t0)
            t1 = np.where(~par & (p > 0), np.minimum(t1, r), t1)
    return ~miss & (t0 < t1 - 1e-12)


def _goal_links(b: np.ndarray, goal: Box, nodes: np.ndarray, radius: float
                ) -> tuple[tuple[np.ndarray, float] | None, ...]:
    """Per node: its nearest goal point and the cost there, when the segment is free (only
    nodes within `radius` of the goal box are linked: the others reach it through them)."""
    q = np.stack([np.clip(nodes[:, 0], goal.x_lo, goal.x_hi),
                  np.clip(nodes[:, 1], goal.y_lo, goal.y_hi)], axis=1).reshape(-1, 2)
    near = np.max(np.abs(q - nodes), axis=1) <= radius if len(nodes) else np.zeros(0, bool)
    free = np.zeros(len(nodes), bool)
    free[near] = segments_free(b, nodes[near], q[near])
    return tuple((q[i], _cost(nodes[i], q[i])) if free[i] else None for i in range(len(nodes)))


def _inside(b: Box, x: float, y: float) -> bool:
    return b.x_lo < x < b.x_hi and b.y_lo < y < b.y_hi


def _cost(a: np.ndarray, b: np.ndarray) -> float:
    dx, dy = abs(b[0] - a[0]), abs(b[1] - a[1])
    return max(dx, dy) + _TIE * math.hypot(dx, dy)


def segment_free(boxes: tuple[Box, ...], a: np.ndarray, b: np.ndarray) -> bool:
    """Does the segment a-b miss the interior of every box? (Liang-Barsky clipping.)"""
    ax, ay = float(a[0]), float(a[1])
    dx, dy = float(b[0]) - ax, float(b[1]) - ay
    for box in boxes:
        t0, t1 = 0.0, 1.0
        hit = True
        for p, q in ((-dx, ax - box.x_lo), (dx, box.x_hi - ax),
                     (-dy, ay - box.y_lo), (dy, box.y_hi - ay)):
            if p == 0.0:
                if q <= 1e-12:
                    hit = False
                    break
                continue
            r = q / p
            if p < 0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 >= t1 - 1e-12:
                hit = False
                break
        if hit:
            return False
    return True


def _goal_link(boxes, goal: Box, p: np.ndarray) -> tuple[np.ndarray, float] | None:
    q = np.array([min(max(p[0], goal.x_lo), goal.x_hi), min(max(p[1], goal.y_lo), goal.y_hi)])
    return (q, _cost(p, q)) if segment_free(boxes, p, q) else None


def route(geo: Geometry, start_xy: np.ndarray) -> np.ndarray | None:
    """The cheapest polyline (K, 2) from start_xy to the goal box, or None (Dijkstra)."""
    s = np.asarray(start_xy, float)
    direct = _goal_link(geo.boxes, geo.goal, s)
    m = len(geo.nodes)
    best = direct[1] if direct else math.inf
    best_via = -1
    dist = [math.inf] * m
    prev = [-1] * m
    heap: list[tuple[float, int]] = []
    cand = np.arange(m)
    if math.isfinite(geo.radius) and m:
        within = np.max(np.abs(geo.nodes - s), axis=1) <= geo.radius
        cand = cand[within] if within.any() else cand
    seen = segments_free(geo.box_array, np.tile(s, (len(cand), 1)), geo.nodes[cand])
    for j in cand[seen].tolist():
        dist[j] = _cost(s, geo.nodes[j])
        heapq.heappush(heap, (dist[j], j))
    done = [False] * m
    while heap:
        d, i = heapq.heappop(heap)
        if done[i] or d >= best:
            continue
        done[i] = True
        link = geo.goal_link[i]
        if link is not None and d + link[1] < best:
            best, best_via = d + link[1], i
        for j, c in geo.adj[i]:
            if d + c < dist[j]:
                dist[j], prev[j] = d + c, i
                heapq.heappush(heap, (d + c, j))
    if not math.isfinite(best):
        return None
    if best_via < 0:
        assert direct is not None  # best is finite only through a link
        return np.array([s, direct[0]])
    chain = []
    i = best_via
    while i >= 0:
        chain.append(geo.nodes[i])
        i = prev[i]
    link = geo.goal_link[best_via]
    assert link is not None  # best_via was chosen through its goal link
    goal_pt = link[0]
    return np.array([s, *reversed(chain), goal_pt])


def timed_points(path: np.ndarray, n: int, total_s: float, s0: float, a: float,
                 vmax: float) -> np.ndarray:
    """Route points (n + 2, 2) at samples 0..n+1 when the route is flown in n steps."""
    seg = np.diff(path, axis=0)
    lens = np.max(np.abs(seg), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    length = float(cum[-1])
    t = np.arange(n + 2) * (total_s / max(n, 1))
    s = Trapezoid(length, s0, a, vmax).sample(np.minimum(t, total_s))[0]
    out = np.empty((n + 2, 2))
    for axis in (0, 1):
        out[:, axis] = np.interp(s, cum, path[:, axis])
    return out


def _field_bounds(geo: Geometry, points: np.ndarray, x0_xy: np.ndarray, n: int):
    """Route points with the true start, and (n + 2, 2) lo/hi bounds set to the field."""
    f = geo.field
    pts = points.copy()
    pts[0] = x0_xy
    lo = np.tile([f.x_lo, f.y_lo], (n + 2, 1))
    hi = np.tile([f.x_hi, f.y_hi], (n + 2, 1))
    return pts, lo, hi


def axis_bounds(geo: Geometry, points: np.ndarray, x0_xy: np.ndarray, n: int):
    """Per-axis sample bounds (lo, hi), each (n + 2, 2), from the side assignment.

    Samples 0..n+1; row k holds the bounds on sample k from the sides given to steps k-1
    and k (steps 0..n-1 follow the route). The braking step n and the rest at sample n+1
    keep step n-1's sides: a target that overlaps a box's margin (a maze's corner cell)
    must not let the last step brake into it. Returns None when the start satisfies no
    side of some box (too close to it).
    """
    pts, lo, hi = _field_bounds(geo, points, x0_xy, n)
    if not geo.boxes or n == 0:
        return lo, hi
    b = geo.box_array  # (B, 4): x_lo, x_hi, y_lo, y_hi
    side, sep0 = _sides(geo, pts, n)
    if np.any(np.take_along_axis(sep0, side[0][:, None], axis=1) < 0):
        return None  # the start is on no side of some box
    inf = np.inf
    for s, (axis, upper) in enumerate(((0, True), (0, False), (1, True), (1, False))):
        level = np.where(side == s, b[None, :, s], inf if upper else -inf)  # (n, B)
        step = level.min(axis=1) if upper else level.max(axis=1)  # (n,)
        both = np.full(n + 2, inf if upper else -inf)
        if upper:
            both[:n] = step
            both[1:n + 1] = np.minimum(both[1:n + 1], step)
            both[n + 1] = step[n - 1]
            hi[:, axis] = np.minimum(hi[:, axis], both)
        else:
            both[:n] = step
            both[1:n + 1] = np.maximum(both[1:n + 1], step)
            both[n + 1] = step[n - 1]
            lo[:, axis] = np.maximum(lo[:, axis], both)
    return lo, hi


def _sides(geo: Geometry, pts: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(side (n, B) per step and box, the start's separations (B, 4)) from route points."""
    b = geo.box_array  # (B, 4): x_lo, x_hi, y_lo, y_hi
    sep = np.stack([b[:, 0] - pts[:, None, 0], pts[:, None, 0] - b[:, 1],
                    b[:, 2] - pts[:, None, 1], pts[:, None, 1] - b[:, 3]], axis=2)  # (n+2, B, 4)
    return np.argmax(np.minimum(sep[:-1], sep[1:])[:n], axis=2), sep[0]


def stop_bounds(geo: Geometry, points: np.ndarray, x0_xy: np.ndarray, n: int):
    """Per-axis bounds (lo, hi), each (n + 2, 2), on the failsafe stops of samples 0..n+1.

    A stop from sample k is monotone per axis, so it is clear when its far end keeps one
    side of every box: the side step k uses (its start is sample k; samples n and n+1, in
    the target, take step n-1's). One side per box suffices, where the sample itself keeps
    the sides of both its steps, so at a corner of the route the stop may leave along
    either face. The field and the boxes carry the chord-gap inflation, which also covers
    the last, partial braking step's overshoot (at most u_max tau²/8).
    """
    pts, lo, hi = _field_bounds(geo, points, x0_xy, n)
    if not geo.boxes or n == 0:
        return lo, hi
    b = geo.box_array
    side, _ = _sides(geo, pts, n)
    rows = np.minimum(np.arange(n + 2), n - 1)  # the step whose side each sample's stop keeps
    for s, (axis, upper) in enumerate(((0, True), (0, False), (1, True), (1, False))):
        level = np.where(side[rows] == s, b[None, :, s], np.inf if upper else -np.inf)
        if upper:
            hi[:, axis] = np.minimum(hi[:, axis], level.min(axis=1))
        else:
            lo[:, axis] = np.maximum(lo[:, axis], level.max(axis=1))
    return lo, hi
