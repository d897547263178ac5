"""Contingency stops: does every plan state have a collision-free failsafe stop?

The failsafe modelled is PX4's offboard loss (DESIGN.md §4): the setpoint stream dies, the
vehicle holds its velocity for COM_OF_LOSS_T (coast_s, 1 s) and then brakes at full
deceleration on both axes (`DoubleIntegrator.brake_inputs`). Each such stop is checked by
the independent verifier's trajectory check (field, boxes at and between samples, velocity
bound) against the problem's own boxes, without the planning margin.
"""

from __future__ import annotations

import numpy as np

from ras_mav.model import Problem
from ras_mav.plan import Plan
from ras_mav.verify import check_trajectory

_CHECKS = ("domain", "avoid_samples", "avoid_between", "v_bound")


def stop_inputs(problem: Problem, x: np.ndarray, coast_s: float = 1.0) -> np.ndarray:
    """Inputs (M, 2) of the failsafe from state x (4,): coast_s at zero input, then brake."""
    dyn = problem.dynamics
    coast = np.zeros((int(round(coast_s / dyn.tau_s)), 2))
    return np.vstack([coast, dyn.brake_inputs(np.array([x[1], x[3]]))])


def stop_is_safe(problem: Problem, x: np.ndarray, coast_s: float = 1.0) -> bool:
    """Is the failsafe stop from x (4,) clear of every box and inside the field?"""
    dyn = problem.dynamics
    u = stop_inputs(problem, x, coast_s)
    states = dyn.rollout(np.asarray(x, float), u)
    verdict = check_trajectory(problem.with_margin(0.0), states, u, dyn.tau_s)
    return all(verdict.checks[c].ok for c in _CHECKS)


def contingency_mask(problem: Problem, plan: Plan, coast_s: float = 1.0) -> np.ndarray:
    """Per plan state (N+1,): True where its failsafe stop is safe."""
    return np.array([stop_is_safe(problem, x, coast_s) for x in plan.states], dtype=bool)


def contingency_fraction(problem: Problem, plan: Plan, coast_s: float = 1.0) -> float:
    """Fraction of plan states with a collision-free failsafe stop (1.0 = all)."""
    mask = contingency_mask(problem, plan, coast_s)
    return float(mask.mean()) if len(mask) else 1.0


def rest_fraction(problem: Problem, plan: Plan, coast_s: float = 1.0) -> tuple[float, float, bool]:
    """(fraction over all states, fraction over the states after the start, start's stop ok).

    The start is given, not planned: a moving start may have no clear stop at all, so the
    planners promise a clear stop for every later state and report the start separately.
    """
    mask = contingency_mask(problem, plan, coast_s)
    rest = float(mask[1:].mean()) if len(mask) > 1 else 1.0
    return float(mask.mean()) if len(mask) else 1.0, rest, bool(mask[0]) if len(mask) else True


def note(fractions: tuple[float, float, bool]) -> str:
    """One phrase for a plan's result message."""
    frac, rest, start_ok = fractions
    if start_ok:
        return f"failsafe stops clear for {frac:.1%} of states"
    return (f"failsafe stops clear for {rest:.1%} of the states after the start "
            f"({frac:.1%} of all: the start's own stop is not clear)")
