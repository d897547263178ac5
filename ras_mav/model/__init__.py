"""The problem model: dynamics, sets and the problem definition (DESIGN.md §2)."""

from ras_mav.model.dynamics import DoubleIntegrator
from ras_mav.model.problem import AvoidStrength, Problem
from ras_mav.model.sets import Box, Target

__all__ = ["AvoidStrength", "Box", "DoubleIntegrator", "Problem", "Target"]
