"""Planners by name: backs `--planner NAME`, mission files and the parametrized tests.

An explicit table: each planner module exports its `SPEC`, and this module lists them. The
planner modules never import this one, so nothing registers itself at import time.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from ras_mav.planning import apf, astar, multirate, optimal, prm, routelp, rrt_paper
from ras_mav.planning.base import PlannerParams, PlannerSpec

__all__ = ["DEFAULT_PLANNER", "PLANNERS", "PlannerSpec", "get", "names"]

PLANNERS: Mapping[str, PlannerSpec[PlannerParams]] = MappingProxyType({
    spec.name: spec
    for spec in (multirate.SPEC, optimal.SPEC, routelp.SPEC, rrt_paper.SPEC,
                 astar.SPEC, prm.SPEC, apf.SPEC)  # the paper's other baselines (issue 14)
})
DEFAULT_PLANNER = routelp.NAME


def get(name: str) -> PlannerSpec[PlannerParams]:
    """The planner called `name`; KeyError when there is none."""
    return PLANNERS[name]


def names() -> list[str]:
    return sorted(PLANNERS)
