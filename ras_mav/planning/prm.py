"""PRM (the paper's roadmap baseline): rest states in free space joined by exact steering.

Nodes are free positions at rest (a seeded uniform sample, a few of them in the target box);
each is joined to its k nearest neighbours. The steering between two rest states is exact in
discrete time: one normalised profile s_k (accelerate m samples, cruise c, brake m, so that
s ends at exactly 1 with zero velocity) drives both axes, so the vehicle moves on the
straight segment between the two points, between samples too, and an edge is valid if and
only if that closed segment misses every margin-inflated box (an exact slab test). The
profile is the fewest samples with |u| <= u_max and |v| <= v_max on the longer axis.

The roadmap is built once per map (field, boxes, margin, dynamics and the roadmap's own
seed `roadmap_seed`) and cached, with the time to the target from every node (one Dijkstra
from the target nodes), so a query only joins its start to visible nodes and follows the
tree: `stats` report `build_time_s` (0 on reuse), `roadmap_build_time_s` and
`query_time_s`. The query's rng is unused: the same map and parameters give the same plan.
After the query the path is shortcut greedily (fewer stops, never longer in time).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass

import numpy as np

from ras_mav.model import DoubleIntegrator, Problem
from ras_mav.planning.base import (
    PlannerParams,
    PlannerSpec,
    PlanResult,
    PlanStatus,
    StopCondition,
    precheck,
)
from ras_mav.planning.boxindex import BoxIndex, plan_from_inputs

NAME = "prm"
_CACHE: OrderedDict[tuple, Roadmap] = OrderedDict()
_CACHE_MAPS = 8


@dataclass(frozen=True)
class PrmParams(PlannerParams):
    nodes_per_unit2: float = 1.5  # node density over the field's area
    min_nodes: int = 300
    max_nodes: int = 20_000
    target_nodes: int = 8  # extra nodes sampled inside the target box
    k_neighbors: int = 12
    roadmap_seed: int = 0  # the roadmap's sample; fixed per map so it can be reused
    shortcut: bool = True

    def __post_init__(self) -> None:
        if not self.nodes_per_unit2 > 0 or self.min_nodes < 2 or self.max_nodes < 2:
            raise ValueError("nodes_per_unit2 must be > 0, min_nodes and max_nodes >= 2")
        if self.k_neighbors < 1 or self.target_nodes < 1:
            raise ValueError("k_neighbors and target_nodes must be >= 1")


def steer_samples(length: float, dyn: DoubleIntegrator) -> tuple[int, int, float]:
    """Fewest-sample rest-to-rest profile over `length` (the longer axis): (m, c, a).

    Accelerate at a for m samples, cruise c, brake m: length = a tau² m (m + c) exactly."""
    if length <= 0.0:
        return 0, 0, 0.0
    tau = dyn.tau_s
    best: tuple[int, int, int, float] | None = None
    m_cap = max(1, math.ceil(dyn.v_max / (dyn.u_max * tau)) + 1)
    for m in range(1, m_cap + 1):
        n = max(m, math.ceil(length / (dyn.u_max * m * tau * tau) - 1e-9),
                math.ceil(length / (tau * dyn.v_max) - 1e-9))
        total = m + n
        if best is None or total < best[0]:
            best = (total, m, n - m, length / (tau * tau * m * n))
    assert best is not None
    return best[1], best[2], best[3]


def steer_inputs(p0: np.ndarray, p1: np.ndarray, dyn: DoubleIntegrator) -> np.ndarray:
    """Inputs (N, 2) from rest at p0 to rest at p1 along the straight segment."""
    d = np.asarray(p1, float) - np.asarray(p0, float)
    length = float(np.max(np.abs(d)))
    m, c, a = steer_samples(length, dyn)
    if m == 0:
        return np.zeros((0, 2))
    unit = d / length
    prof = np.concatenate([np.full(m, a), np.zeros(c), np.full(m, -a)])
    return prof[:, None] * unit[None, :]


def steer_time_s(lengths: np.ndarray, dyn: DoubleIntegrator) -> np.ndarray:
    """The steering time (s) for each longer-axis length."""
    out = np.empty(len(lengths))
    for e, x in enumerate(lengths):
        m, c, _ = steer_samples(float(x), dyn)
        out[e] = (2 * m + c) * dyn.tau_s
    return out


class Roadmap:
    """Nodes (n, 2), the time to the target from each (inf: not connected) and the next node."""

    def __init__(self, problem: Problem, params: PrmParams) -> None:
        t0 = time.perf_counter()
        self.index = BoxIndex(problem)
        self.dyn = problem.dynamics
        rng = np.random.default_rng(params.roadmap_seed)
        f, tb = problem.field, problem.target.box
        area = (f.x_hi - f.x_lo) * (f.y_hi - f.y_lo)
        n = int(min(max(params.nodes_per_unit2 * area, params.min_nodes), params.max_nodes))
        pts = [self._free(rng, n, (f.x_lo, f.x_hi, f.y_lo, f.y_hi)),
               self._free(rng, params.target_nodes, tb.bounds)]
        self.nodes = np.vstack(pts)
        self.is_goal = np.zeros(len(self.nodes), bool)
        self.is_goal[len(pts[0]):] = True
        # imported here: scipy.sparse and scipy.spatial cost every process that loads the
        # planner registry (each ras-mav command, each campaign worker) a third of a second
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra
        from scipy.spatial import cKDTree

        self.tree = cKDTree(self.nodes)
        k = min(params.k_neighbors + 1, len(self.nodes))
        _, nbr = self.tree.query(self.nodes, k=k)
        nbr = np.asarray(nbr).reshape(len(self.nodes), -1)
        i = np.repeat(np.arange(len(self.nodes)), nbr.shape[1])
        j = nbr.reshape(-1)
        pairs = np.unique(np.stack([np.minimum(i, j), np.maximum(i, j)], 1)[i != j], axis=0)
        free = self.index.segments_free(self.nodes[pairs[:, 0]], self.nodes[pairs[:, 1]])
        pairs = pairs[free]
        lengths = np.max(np.abs(self.nodes[pairs[:, 0]] - self.nodes[pairs[:, 1]]), axis=1)
        cost = steer_time_s(lengths, self.dyn)
        m = len(self.nodes)
        graph = coo_matrix((np.concatenate([cost, cost]),
                            (np.concatenate([pairs[:, 0], pairs[:, 1]]),
                             np.concatenate([pairs[:, 1], pairs[:, 0]]))), shape=(m, m)).tocsr()
        goals = np.flatnonzero(self.is_goal)
        self.to_goal_s, self.next = (np.full(m, np.inf), np.full(m, -9999))
        if len(goals):
            dist, pred, _ = dijkstra(graph, directed=False, indices=goals, min_only=True,
                                  return_predecessors=True)
            self.to_goal_s, self.next = dist, pred
        self.edges = len(pairs)
        self.build_time_s = time.perf_counter() - t0

    def _free(self, rng: np.random.Generator, n: int,
              bounds: tuple[float, float, float, float]) -> np.ndarray:
        """n free positions uniform in bounds (rejection in batches; fewer if none fit)."""
        x_lo, x_hi, y_lo, y_hi = bounds
        out: list[np.ndarray] = []
        got = 0
        for _ in range(50):
            cand = np.column_stack([rng.uniform(x_lo, x_hi, 2 * n), rng.uniform(y_lo, y_hi, 2 * n)])
            ok = self.index.segments_free(cand, cand)
            out.append(cand[ok])
            got += int(ok.sum())
            if got >= n:
                break
        pts = np.vstack(out) if out else np.zeros((0, 2))
        return pts[:n]

    def path_from(self, p: np.ndarray, k: int) -> list[np.ndarray] | None:
        """Rest position p -> the best visible node -> ... -> a target node, or None."""
        if self.index.problem.target.box.contains(float(p[0]), float(p[1])):
            return [p]
        kk = min(k, len(self.nodes))
        _, idx = self.tree.query(p, k=kk)
        idx = np.atleast_1d(idx)
        idx = idx[np.isfinite(self.to_goal_s[idx])]
        if not len(idx):
            return None
        seen = self.index.segments_free(np.repeat(p[None, :], len(idx), 0), self.nodes[idx])
        idx = idx[seen]
        if not len(idx):
            return None
        lengths = np.max(np.abs(self.nodes[idx] - p[None, :]), axis=1)
        total = steer_time_s(lengths, self.dyn) + self.to_goal_s[idx]
        node = int(idx[int(np.argmin(total))])
        path = [p, self.nodes[node]]
        while not self.is_goal[node]:
            node = int(self.next[node])
            path.append(self.nodes[node])
        return path

    def shortcut(self, path: list[np.ndarray]) -> list[np.ndarray]:
        """Greedy: from each kept point jump to the farthest later point it sees."""
        out, i = [path[0]], 0
        while i < len(path) - 1:
            later = np.array(path[i + 1:])
            free = self.index.segments_free(np.repeat(path[i][None, :], len(later), 0), later)
            j = i + 1 + int(np.flatnonzero(free)[-1]) if free.any() else i + 1
            out.append(path[j])
            i = j
        return out


def _map_key(problem: Problem, params: PrmParams) -> tuple:
    return (problem.field, problem.planning_boxes, problem.target.box, problem.dynamics,
            problem.avoid, params)


def roadmap_for(problem: Problem, params: PrmParams) -> tuple[Roadmap, bool]:
    """The cached roadmap for this map, or a new one; (roadmap, reused)."""
    key = _map_key(problem, params)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key], True
    rm = Roadmap(problem, params)
    _CACHE[key] = rm
    while len(_CACHE) > _CACHE_MAPS:
        _CACHE.popitem(last=False)
    return rm, False


def solve(problem: Problem, params: PrmParams, rng: np.random.Generator,
          stop: StopCondition) -> PlanResult:
    early = precheck(problem)
    if early is not None:
        return early
    rm, reused = roadmap_for(problem, params)
    t0 = time.perf_counter()
    dyn = problem.dynamics
    brake = dyn.brake_inputs(np.array([problem.x0[1], problem.x0[3]]))
    stats = {"build_time_s": 0.0 if reused else rm.build_time_s,
             "roadmap_build_time_s": rm.build_time_s, "roadmap_reused": reused,
             "nodes": len(rm.nodes), "edges": rm.edges}
    if not rm.index.inputs_valid(problem.x0, brake):
        return PlanResult(PlanStatus.FAILURE, None, stats=stats,
                          message="braking to rest from the start touches a box or the edge")
    rest = dyn.rollout(problem.x0, brake)[-1][[0, 2]]
    path = rm.path_from(rest, 4 * params.k_neighbors)
    if path is None:
        stats["query_time_s"] = time.perf_counter() - t0
        return PlanResult(PlanStatus.FAILURE, None, stats=stats,
                          message="the start sees no roadmap node connected to the target")
    if params.shortcut:
        path = rm.shortcut(path)
    legs = [steer_inputs(a, b, dyn) for a, b in zip(path[:-1], path[1:])]
    inputs = np.vstack([brake.reshape(-1, 2), *legs])
    stats["query_time_s"] = time.perf_counter() - t0
    stats["planning_time_s"] = stats["build_time_s"] + stats["query_time_s"]
    stats["waypoints"] = len(path)
    plan = plan_from_inputs(problem, inputs, NAME, asdict(params), stats)
    return PlanResult(PlanStatus.EXACT_SOLUTION, plan, None, stats, "at rest in the target")


SPEC = PlannerSpec(NAME, solve, PrmParams,
    "PRM over rest states with exact straight-line double-integrator "
    "steering, built once per map")
