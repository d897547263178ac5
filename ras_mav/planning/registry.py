"""Planners by name: backs `--planner NAME`, mission files and the parametrized tests."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ras_mav.planning.base import Planner


@dataclass(frozen=True)
class PlannerSpec:
    name: str
    solve: Planner
    params_type: type  # a dataclass whose fields are the planner's parameters, with defaults
    summary: str

    def make_params(self, values: dict[str, Any]) -> Any:
        """Params from a mapping; unknown keys raise KeyError naming the key."""
        names = {f.name for f in dataclasses.fields(self.params_type)}
        for key in values:
            if key not in names:
                raise KeyError(key)
        return self.params_type(**values)


_REGISTRY: dict[str, PlannerSpec] = {}
DEFAULT_PLANNER = "route-lp"


def register(spec: PlannerSpec) -> None:
    _REGISTRY[spec.name] = spec


def get(name: str) -> PlannerSpec:
    _load_builtin()
    return _REGISTRY[name]


def names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def _load_builtin() -> None:
    # Imported here so that registering a planner never needs an import cycle.
    import ras_mav.planning.apf  # noqa: F401  (the baselines, issue 14)
    import ras_mav.planning.astar  # noqa: F401
    import ras_mav.planning.prm  # noqa: F401
    from ras_mav.planning import multirate, optimal, routelp, rrt_paper  # noqa: F401
