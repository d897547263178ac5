"""The search tree a planner exports for figures and debugging (OMPL's PlannerData)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PlannerTree:
    """states (M, 4); parent (M,) with -1 at roots. Edge i joins parent[i] to i."""

    states: np.ndarray
    parent: np.ndarray

    @property
    def size(self) -> int:
        return len(self.states)

    def segments(self) -> np.ndarray:
        """Edges as position segments (E, 2, 2): [[x0, y0], [x1, y1]]."""
        child = np.nonzero(self.parent >= 0)[0]
        a = self.states[self.parent[child]][:, [0, 2]]
        b = self.states[child][:, [0, 2]]
        return np.stack([a, b], axis=1)
