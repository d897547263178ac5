"""run_case(case) -> row: plan and verify (plan mode), and then fly and judge (fly mode).

This is what a worker runs, on the local pool or on a Dask worker. It never raises: an
infeasible or invalid start is a row with its status and reason, and an unexpected error is a
row with status "error" and the exception in `message`.
"""

from __future__ import annotations

import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.campaign.cases import Case
from ras_mav.campaign.columns import empty_row
from ras_mav.mission import Mission, parse_mission
from ras_mav.plan import Plan
from ras_mav.planning import PlanStatus, solve_mission
from ras_mav.planning.base import start_problem
from ras_mav.verify import verify

_MISSIONS: dict[str, Mission] = {}  # per worker process: parsed once per mission text

_STATUS = {PlanStatus.INFEASIBLE: "infeasible", PlanStatus.INVALID_START: "invalid",
           PlanStatus.TIMEOUT: "timeout"}


def mission_of(case: Case) -> Mission:
    key = case.mission_text
    if key not in _MISSIONS:
        _MISSIONS[key] = parse_mission(tomllib.loads(key), case.mission_file, key,
                                       Path(case.mission_file))
    return _MISSIONS[key]


def base_row(case: Case) -> dict[str, Any]:
    row = empty_row()
    x, vx, y, vy = case.start
    wind = case.wind_ne_mps2
    row.update(case_id=case.case_id, mode=case.mode, mission=case.mission,
               mission_file=case.mission_file, planner=case.planner,
               planner_seed=case.planner_seed, repeat=case.repeat, start_x=x, start_vx=vx,
               start_y=y, start_vy=vy, air=case.air.name if case.air else "none",
               seed=case.seed, wind_n_mps2=wind[0], wind_e_mps2=wind[1], fault=case.fault.name,
               clock=case.clock if case.mode == "fly" else None, passed=False, verified=False,
               attempts=1)
    return row


def run_case(case: Case, out_dir: str | None = None) -> dict[str, Any]:
    """One row. `out_dir` is the campaign folder (fly mode writes DIR/logs/<case_id>/)."""
    t0 = time.perf_counter()
    row = base_row(case)
    try:
        plan = _plan(case, row)
        if case.mode == "fly" and plan is not None:
            from ras_mav.campaign.flycase import fly_row

            fly_row(case, mission_of(case), plan, Path(out_dir or "."), row)
    except Exception as exc:  # a case's failure is a row, never a lost case
        row.update(status="error", passed=False, message=f"{type(exc).__name__}: {exc}"[:500])
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_cases(cases: list[Case], out_dir: str | None = None) -> list[dict[str, Any]]:
    """Several cases in one task (the Dask backend's unit of work)."""
    return [run_case(c, out_dir) for c in cases]


def _plan(case: Case, row: dict[str, Any]) -> Plan | None:
    """Plan and verify into `row`; the plan when it is solved and verified."""
    mission = mission_of(case)
    x0 = np.array(case.start, float)
    reason = start_problem(mission.problem.with_start(x0))
    if reason:
        row.update(status="invalid", message=reason)
        return None
    result = solve_mission(mission, planner=case.planner, seed=case.planner_seed, x0=x0)
    row["planning_time_s"] = float(result.stats.get("planning_time_s", 0.0))
    if result.plan is None or not result.status.solved:
        row.update(status=_STATUS.get(result.status, "failed"),
                   message=result.message or result.status.value)
        return None
    plan = result.plan
    verdict = verify(mission.problem.with_start(x0), plan)
    margin = plan.stats.get("margin_used", mission.problem.margin)
    row.update(verified=bool(verdict.ok), margin_used=float(margin),
               flight_duration_s=plan.duration_s, reach_time_s=plan.reach_time_s,
               min_clearance=float(verdict.min_clearance))
    if not verdict.ok:
        fv = verdict.first_violation
        row.update(status="failed", message=f"verifier: {fv.name} ({fv.detail})" if fv
                   else "verifier rejects the plan")
        return None
    row.update(status="solved", passed=case.mode == "plan",
               message=result.message or "planned and verified")
    return plan
