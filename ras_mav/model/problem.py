"""The planning problem: dynamics, field, unsafe boxes, target and start, composed in one value.

This is OMPL's SpaceInformation + ProblemDefinition in one frozen dataclass; the validity
checks at and between samples live here so that every planner and the verifier share them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from ras_mav.model.dynamics import DoubleIntegrator
from ras_mav.model.sets import Box, Target, axis_range

_TOL = 1e-9


class AvoidStrength(StrEnum):
    """How strictly "avoid" is read (DESIGN.md §2)."""

    SAMPLE = "sample"  # the paper's spec: samples only
    CONTINUOUS = "continuous"  # also the parabola between samples


@dataclass(frozen=True)
class Problem:
    """A reach-avoid-stay problem instance; positions in field units."""

    dynamics: DoubleIntegrator
    field: Box
    unsafe: tuple[Box, ...]
    target: Target
    x0: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(4))
    avoid: AvoidStrength = AvoidStrength.CONTINUOUS
    margin: float = 0.0  # clearance (field units) the planner keeps from every box

    def with_start(self, x0: np.ndarray) -> Problem:
        return replace(self, x0=np.asarray(x0, float).reshape(4))

    def with_margin(self, margin: float) -> Problem:
        return replace(self, margin=float(margin))

    @property
    def planning_boxes(self) -> tuple[Box, ...]:
        """Unsafe boxes inflated by the clearance margin."""
        if self.margin == 0.0:
            return self.unsafe
        return tuple(b.inflated(self.margin) for b in self.unsafe)

    def in_domain(self, x: np.ndarray) -> bool:
        f, vmax = self.field, self.dynamics.v_max + _TOL
        return (
            f.x_lo - _TOL <= x[0] <= f.x_hi + _TOL
            and f.y_lo - _TOL <= x[2] <= f.y_hi + _TOL
            and abs(x[1]) <= vmax
            and abs(x[3]) <= vmax
        )

    def in_unsafe(self, x: np.ndarray, boxes: tuple[Box, ...] | None = None) -> bool:
        px, py = float(x[0]), float(x[2])
        return any(b.contains(px, py) for b in (self.planning_boxes if boxes is None else boxes))

    def state_valid(self, x: np.ndarray) -> bool:
        """In the domain and outside every (margin-inflated) unsafe box."""
        return self.in_domain(x) and not self.in_unsafe(x)

    def step_valid(self, x: np.ndarray, u: np.ndarray) -> bool:
        """Is the step from x under u valid for this problem's avoid strength?

        Checks the next state; with CONTINUOUS also the parabola between the two samples
        (field and boxes). x (4,), u (2,). The caller ensures x itself is valid.
        """
        tau = self.dynamics.tau_s
        px, vx, py, vy = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        ux, uy = float(u[0]), float(u[1])
        nvx, nvy = vx + tau * ux, vy + tau * uy
        vmax = self.dynamics.v_max + _TOL
        if abs(nvx) > vmax or abs(nvy) > vmax:
            return False
        if self.avoid is AvoidStrength.SAMPLE:
            h = 0.5 * tau * tau
            return self.state_valid(
                np.array([px + vx * tau + h * ux, nvx, py + vy * tau + h * uy, nvy])
            )
        return step_clear(self.field, self.planning_boxes, px, vx, py, vy, ux, uy, tau)

    def in_target(self, x: np.ndarray) -> bool:
        return self.target.contains(x)


def step_clear(
    field_box: Box,
    boxes: tuple[Box, ...],
    px: float,
    vx: float,
    py: float,
    vy: float,
    ux: float,
    uy: float,
    tau_s: float,
) -> bool:
    """Does the whole parabola of one step stay in the field and off every box?"""
    x_lo, x_hi = axis_range(px, vx, ux, tau_s)
    y_lo, y_hi = axis_range(py, vy, uy, tau_s)
    f = field_box
    if x_lo < f.x_lo - _TOL or x_hi > f.x_hi + _TOL or y_lo < f.y_lo - _TOL or y_hi > f.y_hi + _TOL:
        return False
    return not any(b.step_touches(px, vx, py, vy, ux, uy, tau_s) for b in boxes)
