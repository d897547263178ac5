"""Cases: one (mission, planner, start, air level, seed, fault) tuple each, with a stable id.

A case carries its mission's TOML text (not a path), so that a worker on another machine
needs no shared files to plan it. `case_id` is a hash of the case's parameters only (never of
where its results go), so the same spec gives the same ids on every run and every backend.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from ras_mav.campaign.flight import timeless
from ras_mav.campaign.spec import NO_FAULT, AirLevel, CampaignSpec, FaultLevel, Starts
from ras_mav.mission import Mission
from ras_mav.model import Box


@dataclass(frozen=True)
class Case:
    case_id: str
    mode: str  # "plan" | "fly"
    mission: str  # the mission's name
    mission_file: str  # as written in the spec
    mission_text: str
    planner: str
    planner_seed: int  # the mission's planner seed + repeat
    repeat: int
    start: tuple[float, float, float, float]  # x, vx, y, vy (field units)
    air: AirLevel | None  # None in plan mode
    seed: int  # the air seed (SITL disturbances, wind direction); 0 in plan mode
    fault: FaultLevel
    speed: float  # fly mode: the SITL's speed factor (wall clock; unused in lockstep)
    lockstep: bool = False  # fly mode: on the lockstep SITL

    @property
    def wind_ne_mps2(self) -> tuple[float, float]:
        return self.air.wind_for_seed(self.seed) if self.air is not None else (0.0, 0.0)

    @property
    def clock(self) -> str:
        return "lockstep" if self.lockstep else f"wall x{self.speed:g}"


def start_states(starts: Starts, field: Box) -> np.ndarray:
    """(S, 4) start states [x, vx, y, vy] over the field, in a fixed order."""
    if starts.kind == "grid":
        nx, ny = starts.grid
        xs = field.x_lo + (np.arange(nx) + 0.5) * (field.x_hi - field.x_lo) / nx
        ys = field.y_lo + (np.arange(ny) + 0.5) * (field.y_hi - field.y_lo) / ny
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        zeros = np.zeros(gx.size)
        return np.column_stack([gx.ravel(), zeros, gy.ravel(), zeros])
    if starts.kind == "random":
        rng = np.random.default_rng(starts.seed)
        n, v = starts.count, starts.speed_max
        pos = rng.uniform([field.x_lo, field.y_lo], [field.x_hi, field.y_hi], size=(n, 2))
        vel = rng.uniform(-v, v, size=(n, 2)) if v > 0 else np.zeros((n, 2))
        return np.column_stack([pos[:, 0], vel[:, 0], pos[:, 1], vel[:, 1]])
    return np.array(starts.states, float).reshape(-1, 4)


def case_id(params: dict[str, object]) -> str:
    blob = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def expand(spec: CampaignSpec) -> list[Case]:
    """Every case of the spec, in a fixed order (mission, planner, start, repeat, air, seed,
    fault). Plan mode ignores air and faults."""
    out: list[Case] = []
    fly = spec.mode == "fly"
    airs: tuple[AirLevel | None, ...] = spec.air if fly else (None,)
    faults = spec.faults if fly else (NO_FAULT,)
    for written, mission in spec.missions:
        digest = hashlib.sha256(mission.text.encode()).hexdigest()[:16]
        for planner in spec.planners or (mission.planner.name,):
            for s in start_states(spec.starts, mission.problem.field):
                start = (float(s[0]), float(s[1]), float(s[2]), float(s[3]))
                for repeat in range(spec.repeats):
                    for air in airs:
                        for seed in range(air.seeds if air is not None else 1):
                            for fault in faults:
                                out.append(_case(spec, mission, written, digest, planner,
                                                 start, repeat, air, seed, fault))
    return out


def _case(spec: CampaignSpec, mission: Mission, written: str, digest: str, planner: str,
          start: tuple[float, float, float, float], repeat: int, air: AirLevel | None,
          seed: int, fault: FaultLevel) -> Case:
    pseed = mission.planner.seed + repeat
    lockstep = spec.mode == "fly" and spec.lockstep and timeless(fault.relay)
    params: dict[str, object] = {
        "mode": spec.mode, "mission": mission.name, "mission_sha": digest, "planner": planner,
        "planner_seed": pseed, "start": [repr(v) for v in start]}
    if spec.mode == "fly":
        assert air is not None
        params.update(air=repr(air), seed=seed, fault=list(fault.relay),
                      clock="lockstep" if lockstep else f"wall x{spec.speed!r}")
    return Case(case_id=case_id(params), mode=spec.mode, mission=mission.name,
                mission_file=written, mission_text=mission.text, planner=planner,
                planner_seed=pseed, repeat=repeat, start=start, air=air, seed=seed, fault=fault,
                speed=spec.speed, lockstep=lockstep)
