"""The paper's RRT for reach-avoid-stay (Choi & Bakos Lang, Algorithms 1-4), faithfully.

Sampling is on position only (the target box with probability goal_bias, Algorithm 4), the
nearest node is the nearest in (x, y), steering is u = clip(Kp (x_rand - x_nearest) / tau)
(Algorithm 1), a node already in the target box is damped with u = -0.9 v (the paper's stay
rule, symmetric in the sign of v), and the velocity rule of Algorithm 2 trims u so that no
velocity exceeds v_max. The search stops at the first node in the target set Xt whose stay
segment certifies: the plan then ends with a braking stay (DESIGN.md §2) that brings the
vehicle to rest inside the target box, where zero input holds it forever.

What this module does not take from the authors' code: the signed goal test, the -1.1 v
damping for negative v, and the missing check between samples (see README).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from ras_mav.model import Problem
from ras_mav.plan import Plan
from ras_mav.planning.base import (
    PlannerParams,
    PlannerSpec,
    PlanResult,
    PlanStatus,
    StopCondition,
    precheck,
)
from ras_mav.planning.tree import PlannerTree

NAME = "rrt-paper"
_BLOCK = 1024  # random draws are made in blocks, so a seed fixes the whole run


@dataclass(frozen=True)
class RrtPaperParams(PlannerParams):
    """Parameters the paper names, with its values as defaults."""

    max_iterations: int = 10_000  # Algorithm 1's loop bound
    goal_bias: float = 0.2  # Algorithm 4: probability of sampling the target box, in [0, 1]
    kp: float = 2.0  # proportional steering gain, > 0
    extend_steps: int = 1  # the "step size": samples of tau per extension, >= 1
    damping: float = 0.9  # stay damping u = -damping * v for nodes in the target box
    stay: str = "brake"  # "brake": deadbeat to rest; "damping": u = -damping v until |v| <= 1e-6
    goal: str = "holdable"  # "holdable": in the target box and its stay stops inside it;
    #                         "strict": additionally in Xt (|v| <= v_tol) at the node itself

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError("max_iterations must be >= 1")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError("goal_bias must be in [0, 1]")
        if not self.kp > 0:
            raise ValueError("kp must be > 0")
        if self.extend_steps < 1:
            raise ValueError("extend_steps must be >= 1")
        if self.stay not in ("brake", "damping"):
            raise ValueError('stay must be "brake" or "damping"')
        if self.goal not in ("holdable", "strict"):
            raise ValueError('goal must be "holdable" or "strict"')


def solve(
    problem: Problem, params: RrtPaperParams, rng: np.random.Generator, stop: StopCondition
) -> PlanResult:
    t0 = time.perf_counter()
    early = precheck(problem)
    if early is not None:
        return early

    dyn, tgt = problem.dynamics, problem.target.box
    tau, u_max, v_max = dyn.tau_s, dyn.u_max, dyn.v_max
    h = 0.5 * tau * tau
    f = problem.field
    cap = params.max_iterations * params.extend_steps + 1
    states = np.empty((cap, 4))
    parent = np.full(cap, -1, dtype=np.int64)
    seen_xt = np.zeros(cap, dtype=bool)  # the path to this node has visited Xt
    inputs = np.zeros((cap, 2))
    px = np.empty(cap)  # positions kept in separate contiguous arrays for the nearest search
    py = np.empty(cap)
    states[0] = problem.x0
    px[0], py[0] = problem.x0[0], problem.x0[2]
    seen_xt[0] = problem.in_target(problem.x0)
    n = 1
    goal = -1
    stay_inputs = None
    draws = np.empty((0, 3))
    iteration = 0
    while not stop.expired(iteration) and iteration < params.max_iterations:
        if iteration % _BLOCK == 0:
            draws = rng.random((_BLOCK, 3))
        r_bias, r_x, r_y = draws[iteration % _BLOCK]
        iteration += 1
        # Algorithm 4: goal-biased sample of a position.
        if r_bias < params.goal_bias:
            sx, sy = tgt.x_lo + r_x * (tgt.x_hi - tgt.x_lo), tgt.y_lo + r_y * (tgt.y_hi - tgt.y_lo)
        else:
            sx, sy = f.x_lo + r_x * (f.x_hi - f.x_lo), f.y_lo + r_y * (f.y_hi - f.y_lo)
        # Nearest node in (x, y), vectorised over the preallocated arrays.
        dx = px[:n] - sx
        dy = py[:n] - sy
        i = int(np.argmin(dx * dx + dy * dy))
        for _ in range(params.extend_steps):
            x = states[i]
            u = _steer(x, sx, sy, params, tau, u_max, v_max, tgt)
            if not problem.step_valid(x, u):
                break
            nxt = np.array(
                [x[0] + x[1] * tau + h * u[0], x[1] + tau * u[0],
                 x[2] + x[3] * tau + h * u[1], x[3] + tau * u[1]]
            )
            states[n], parent[n], inputs[n] = nxt, i, u
            px[n], py[n] = nxt[0], nxt[2]
            in_xt = problem.in_target(nxt)
            seen_xt[n] = seen_xt[i] or in_xt
            i, n = n, n + 1
            # A path that visited Xt and left it cannot "stay"; its descendants are no goals.
            if seen_xt[parent[i]] or not tgt.contains(float(nxt[0]), float(nxt[2])):
                continue
            if params.goal == "strict" and not in_xt:
                continue
            stay_inputs = _stay(problem, nxt, params)
            if stay_inputs is not None:
                goal = i
                break
        if goal >= 0:
            break

    elapsed = time.perf_counter() - t0
    tree = PlannerTree(states[:n].copy(), parent[:n].copy())
    stats = {"iterations": iteration, "tree_nodes": n, "planning_time_s": elapsed}
    if goal < 0:
        return PlanResult(
            PlanStatus.TIMEOUT, None, tree, stats,
            f"no node reached the target in {iteration} iterations",
        )
    path = _extract_path(parent, goal)  # Algorithm 3
    reach_inputs = inputs[path[1:]]
    assert stay_inputs is not None  # a goal node is one whose stay certified
    all_inputs = np.vstack([reach_inputs, stay_inputs])
    all_states = dyn.rollout(problem.x0, all_inputs)
    in_target = [k for k in range(len(path) - 1, len(all_states))
                 if problem.in_target(all_states[k])]
    plan = Plan(
        tau_s=tau,
        x0=np.asarray(problem.x0, float).copy(),
        inputs=all_inputs,
        states=all_states,
        reach_index=in_target[0],
        planner=NAME,
        params=asdict(params),
        stats=stats,
    )
    return PlanResult(PlanStatus.EXACT_SOLUTION, plan, tree, stats, "reached and holding")


def _steer(x, sx, sy, params, tau, u_max, v_max, tgt) -> np.ndarray:
    """Algorithm 1's steering, the stay damping in the target box, and Algorithm 2."""
    if tgt.contains(float(x[0]), float(x[2])):
        u = -params.damping * np.array([x[1], x[3]])
    else:
        u = params.kp * np.array([sx - x[0], sy - x[2]]) / tau
    u = np.clip(u, -u_max, u_max)
    for axis, v in ((0, x[1]), (1, x[3])):
        v_new = v + tau * u[axis]
        if abs(v_new) > v_max:  # Algorithm 2: remove the excess velocity
            u[axis] = (np.sign(v_new) * v_max - v) / tau
    return u


def _stay(problem: Problem, x: np.ndarray, params: RrtPaperParams) -> np.ndarray | None:
    """Inputs that bring x to rest inside the target box, or None if it would leave it.

    Once a state of the stay is in Xt every later one is: braking shrinks |v| on both axes
    and the whole braking path is checked to stay in the box.
    """
    dyn = problem.dynamics
    v0 = np.array([x[1], x[3]])
    if params.stay == "brake":
        u = dyn.brake_inputs(v0)
    else:  # the paper's damping: v[k] = (1 - damping tau)^k v0 until |v| <= 1e-6
        rate = 1.0 - params.damping * dyn.tau_s
        peak = float(np.max(np.abs(v0)))
        steps = 0 if peak <= 1e-6 else int(np.ceil(np.log(1e-6 / peak) / np.log(rate)))
        u = -params.damping * v0[None, :] * rate ** np.arange(steps)[:, None]
        u = np.clip(u, -dyn.u_max, dyn.u_max)
    # Braking never reverses a velocity, so each axis moves monotonically from x to its rest
    # position: the whole stay is in the box if and only if both ends are.
    tau = dyn.tau_s
    v_before = v0 + tau * np.vstack([np.zeros((1, 2)), np.cumsum(u, axis=0)[:-1]])
    rest = np.array([x[0], x[2]]) + (v_before * tau + 0.5 * u * tau * tau).sum(axis=0)
    if not problem.target.box.contains(float(rest[0]), float(rest[1])):
        return None
    return u


def _extract_path(parent: np.ndarray, goal: int) -> list[int]:
    path = [goal]
    while parent[path[-1]] >= 0:
        path.append(int(parent[path[-1]]))
    return path[::-1]


SPEC = PlannerSpec(
    NAME, solve, RrtPaperParams,
    "the paper's RRT (Algorithms 1-4): goal bias, proportional steering, velocity rule",
)
