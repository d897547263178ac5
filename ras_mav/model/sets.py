"""Closed position boxes and the exact test of a sampled step's parabola against them.

Between samples k and k+1 the position is p(t) = p + v t + u t²/2 for t in [0, tau]
(per axis), so "the step touches a box" has an exact answer: each axis's membership set is
a union of closed intervals whose ends are roots of p(t) = lo or p(t) = hi, so the two
sets meet if and only if they meet at one of those roots or at t = 0 or t = tau.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_EPS = 1e-12


@dataclass(frozen=True)
class Box:
    """Closed axis-aligned position box [x_lo, x_hi] × [y_lo, y_hi] (field units)."""

    x_lo: float
    x_hi: float
    y_lo: float
    y_hi: float

    def __post_init__(self) -> None:
        if not (self.x_lo <= self.x_hi and self.y_lo <= self.y_hi):
            raise ValueError(f"box bounds out of order: {self}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.x_lo, self.x_hi, self.y_lo, self.y_hi)

    def inflated(self, margin: float) -> Box:
        return Box(self.x_lo - margin, self.x_hi + margin, self.y_lo - margin, self.y_hi + margin)

    def contains(self, px: float, py: float) -> bool:
        return self.x_lo <= px <= self.x_hi and self.y_lo <= py <= self.y_hi

    def distance(self, px: float, py: float) -> float:
        """Euclidean distance from a point to the box (0 on or inside it)."""
        dx = max(self.x_lo - px, 0.0, px - self.x_hi)
        dy = max(self.y_lo - py, 0.0, py - self.y_hi)
        return math.hypot(dx, dy)

    def distances(self, p: np.ndarray) -> np.ndarray:
        """Vectorised distance for positions p (..., 2)."""
        dx = np.maximum(np.maximum(self.x_lo - p[..., 0], p[..., 0] - self.x_hi), 0.0)
        dy = np.maximum(np.maximum(self.y_lo - p[..., 1], p[..., 1] - self.y_hi), 0.0)
        return np.hypot(dx, dy)

    def step_touches(
        self, px: float, vx: float, py: float, vy: float, ux: float, uy: float, tau_s: float
    ) -> bool:
        """Does the parabola of one sampled step, t in [0, tau], touch this closed box?"""
        # Cheap reject: the step's bounding box misses this box.
        x_min, x_max = _axis_range(px, vx, ux, tau_s)
        if x_max < self.x_lo - _EPS or x_min > self.x_hi + _EPS:
            return False
        y_min, y_max = _axis_range(py, vy, uy, tau_s)
        if y_max < self.y_lo - _EPS or y_min > self.y_hi + _EPS:
            return False
        times = [0.0, tau_s]
        for lo, hi, p, v, u in (
            (self.x_lo, self.x_hi, px, vx, ux),
            (self.y_lo, self.y_hi, py, vy, uy),
        ):
            for level in (lo, hi):
                times.extend(_roots_in(p - level, v, 0.5 * u, tau_s))
        for t in times:
            x = px + vx * t + 0.5 * ux * t * t
            y = py + vy * t + 0.5 * uy * t * t
            if (
                self.x_lo - _EPS <= x <= self.x_hi + _EPS
                and self.y_lo - _EPS <= y <= self.y_hi + _EPS
            ):
                return True
        return False


@dataclass(frozen=True)
class Target:
    """Target set Xt: a closed position box and a per-axis velocity bound."""

    box: Box
    v_tol: float = 0.1

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool:
        """x (4,) in Xt; `tol` absorbs round-off (a braking step lands on 0.1 + 1e-17)."""
        b = self.box
        return (
            b.x_lo - tol <= x[0] <= b.x_hi + tol
            and b.y_lo - tol <= x[2] <= b.y_hi + tol
            and abs(x[1]) <= self.v_tol + tol
            and abs(x[3]) <= self.v_tol + tol
        )


def axis_range(p: float, v: float, u: float, tau_s: float) -> tuple[float, float]:
    """The smallest and largest value of p + v t + u t²/2 over t in [0, tau]."""
    return _axis_range(p, v, u, tau_s)


def _axis_range(p: float, v: float, u: float, tau_s: float) -> tuple[float, float]:
    end = p + v * tau_s + 0.5 * u * tau_s * tau_s
    lo, hi = (p, end) if p <= end else (end, p)
    if u != 0.0:
        t_star = -v / u
        if 0.0 < t_star < tau_s:
            peak = p + v * t_star + 0.5 * u * t_star * t_star
            lo, hi = min(lo, peak), max(hi, peak)
    return lo, hi


def _roots_in(c: float, b: float, a: float, t_max: float) -> list[float]:
    """Real roots of a t² + b t + c = 0 within [0, t_max]."""
    if abs(a) < 1e-15:
        if abs(b) < 1e-15:
            return []
        roots = [-c / b]
    else:
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return []
        s = math.sqrt(disc)
        q = -0.5 * (b + math.copysign(s, b))  # numerically stable pair
        roots = [q / a] + ([c / q] if q != 0.0 else [])
    return [min(max(t, 0.0), t_max) for t in roots if -1e-12 <= t <= t_max + 1e-12]
