"""The planning options shared by `plan` and `fly`: --planner, --seed, --start, --param,
--max-iterations, --contingency, and the mission they select."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from ras_mav.cli._common import SEED, number, parse_floats, parse_param
from ras_mav.errors import MissionError, UsageError
from ras_mav.mission import Mission, make_planner_params
from ras_mav.planning import registry
from ras_mav.planning.base import start_problem


def add_planning_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--planner", help=f"planner name: {', '.join(registry.names())}")
    p.add_argument("--seed", type=SEED, help="random seed (default: the mission's)")
    p.add_argument("--start", metavar="X,VX,Y,VY", help="start state, overrides the mission's "
                   "(fly with a plan file: the start the plan was made for, or 'plan' for "
                   "its own x0)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="planner parameter, repeatable (e.g. --param goal_bias=0.1)")
    p.add_argument("--max-iterations", type=number(1, 1_000_000, integer=True),
                   help="shorthand for --param max_iterations=N")
    p.add_argument("--contingency", action="store_true",
                   help="every plan state keeps a clear failsafe stop (1 s coast, then full "
                   "braking); shorthand for --param contingency=true")


@dataclasses.dataclass(frozen=True)
class PlanningChoice:
    """What the options select: planner name, its params dataclass, seed, start (4,)."""

    name: str
    params: Any
    seed: int | None
    x0: Any  # np.ndarray (4,) or None: the mission's start

    def mission(self, mission: Mission) -> Mission:
        """The mission as flown: its start and planner replaced by the options'."""
        problem = mission.problem if self.x0 is None else mission.problem.with_start(self.x0)
        planner = dataclasses.replace(
            mission.planner, name=self.name, params=self.params,
            seed=mission.planner.seed if self.seed is None else self.seed)
        return dataclasses.replace(mission, problem=problem, planner=planner)


def planning_choice(args: argparse.Namespace, mission: Mission) -> PlanningChoice:
    """Check the planning options against `mission`; bad ones raise UsageError."""
    name = args.planner or mission.planner.name
    if name not in registry.names():
        raise UsageError("--planner", f"one of {registry.names()}", name)
    if args.seed is not None and args.seed < 0:
        raise UsageError("--seed", "a whole number >= 0", args.seed)
    values = dict(parse_param("--param", t) for t in args.param)
    if args.max_iterations is not None:
        values["max_iterations"] = args.max_iterations
    if args.contingency:
        values["contingency"] = True
    base = mission.planner.params_for(name)
    if dataclasses.is_dataclass(base) and not isinstance(base, type):
        values = {**dataclasses.asdict(base), **values}
    try:
        params = make_planner_params(name, values, "command line", "--param")
    except MissionError as exc:
        raise UsageError(exc.key_path, exc.expected, exc.found) from None
    x0 = None
    if args.start is not None:
        x0 = parse_floats("--start", args.start, 4, "x, vx, y, vy")
        reason = start_problem(mission.problem.with_start(x0))
        if reason:
            raise UsageError("--start", "a start in the domain and outside every box", reason)
    return PlanningChoice(name, params, args.seed, x0)


PLAN_START = "plan"  # `--start plan`: the plan's own x0 is meant


def mission_for_plan_start(start: str | None, mission: Mission, plan_x0: Any,
                           source: str) -> Mission:
    """The mission a plan file is checked against: as written without --start; with
    `--start X,VX,Y,VY` (which must be the plan's x0) or `--start plan` (the plan's own x0),
    the mission's geometry from that start. Anything else raises UsageError."""
    if start is None:
        return mission
    x0 = np.asarray(plan_x0, float)
    if start != PLAN_START:
        given = parse_floats("--start", start, 4, "x, vx, y, vy or 'plan'")
        if float(np.max(np.abs(given - x0))) > 1e-6:
            raise UsageError("--start", f"the start {source} was made for ({x0.tolist()}), "
                             "or 'plan'", given.tolist())
    reason = start_problem(mission.problem.with_start(x0))
    if reason:
        raise UsageError("--start", "a start in the domain and outside every box", reason)
    return dataclasses.replace(mission, problem=mission.problem.with_start(x0))
