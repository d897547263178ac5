"""The Plan value and its file format, `plan.json` with tag "ras-mav.plan/1" (DESIGN.md §3)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav import fileio
from ras_mav.errors import PlanFormatError

FORMAT_TAG = "ras-mav.plan/1"
MAX_STEPS = 100_000  # steps in a plan file; checked before any array is built
TAU_RANGE_S = (1e-3, 10.0)  # as a mission's dynamics.tau_s


@dataclass
class Plan:
    """A planned flight in field units.

    inputs (N, 2) are piecewise constant over tau_s; states (N+1, 4) with
    states[k+1] = A states[k] + B inputs[k]; states from reach_index on are the stay segment.
    """

    tau_s: float
    x0: np.ndarray  # (4,)
    inputs: np.ndarray  # (N, 2)
    states: np.ndarray  # (N+1, 4)
    reach_index: int
    planner: str
    params: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    mission: str | None = None  # the mission's name, to catch a plan flown on another mission

    @property
    def n_steps(self) -> int:
        return len(self.inputs)

    @property
    def duration_s(self) -> float:
        """Time until the vehicle is at rest in the target (end of the plan)."""
        return self.n_steps * self.tau_s

    @property
    def reach_time_s(self) -> float:
        return self.reach_index * self.tau_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT_TAG,
            "mission": self.mission,
            "planner": self.planner,
            "params": self.params,
            "seed": self.seed,
            "tau": self.tau_s,
            "x0": [float(v) for v in self.x0],
            "reach_index": int(self.reach_index),
            "n_steps": self.n_steps,
            "duration_s": self.duration_s,
            "inputs": self.inputs.tolist(),
            "states": self.states.tolist(),
            "stats": self.stats,
        }

    def write(self, path: str | Path) -> Path:
        """Write atomically: a crash never leaves a half-written plan.json."""
        return fileio.write_json_atomic(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: Any, source: str = "<plan>") -> Plan:
        if not isinstance(data, dict):
            raise PlanFormatError(source, "(top level)", "a JSON object", type(data).__name__)
        if data.get("format") != FORMAT_TAG:
            raise PlanFormatError(source, "format", f'"{FORMAT_TAG}"', data.get("format"))
        tau = _number(data, "tau", source)
        if not TAU_RANGE_S[0] <= tau <= TAU_RANGE_S[1]:
            raise PlanFormatError(source, "tau", f"a number in [{TAU_RANGE_S[0]:g}, "
                                  f"{TAU_RANGE_S[1]:g}] s", tau)
        for key, most in (("inputs", MAX_STEPS), ("states", MAX_STEPS + 1)):
            value = data.get(key)
            if isinstance(value, list) and len(value) > most:
                raise PlanFormatError(source, key, f"at most {MAX_STEPS} steps",
                                      f"{len(value)} rows")
        x0 = _array(data, "x0", (4,), source)
        inputs = _array(data, "inputs", (-1, 2), source)
        states = _array(data, "states", (len(inputs) + 1, 4), source)
        reach = data.get("reach_index")
        if not isinstance(reach, int) or isinstance(reach, bool) or not 0 <= reach <= len(inputs):
            raise PlanFormatError(source, "reach_index", f"an integer in [0, {len(inputs)}]", reach)
        planner = data.get("planner")
        if not isinstance(planner, str):
            raise PlanFormatError(source, "planner", "a string", planner)
        seed = data.get("seed")
        if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
            raise PlanFormatError(source, "seed", "an integer or null", seed)
        for key in ("params", "stats"):
            if data.get(key) is not None and not isinstance(data[key], dict):
                raise PlanFormatError(source, key, "a JSON object or null",
                                      type(data[key]).__name__)
        mission = data.get("mission")
        if mission is not None and not isinstance(mission, str):
            raise PlanFormatError(source, "mission", "a string or null", mission)
        return cls(
            tau_s=tau,
            x0=x0,
            inputs=inputs,
            states=states,
            reach_index=reach,
            planner=planner,
            params=dict(data.get("params") or {}),
            seed=seed,
            stats=dict(data.get("stats") or {}),
            mission=mission,
        )

    @classmethod
    def read(cls, path: str | Path) -> Plan:
        source = str(path)
        text = fileio.read_text(path, "plan",
                                lambda want, found: PlanFormatError(source, "(file)", want, found))
        data = fileio.loads_json(text, lambda where, want, found: PlanFormatError(
            source, where, want, found))
        return cls.from_dict(data, source)


def _number(data: dict[str, Any], key: str, source: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PlanFormatError(source, key, "a finite number", value)
    return float(value)


def _array(data: dict[str, Any], key: str, shape: tuple[int, ...], source: str) -> np.ndarray:
    value = data.get(key)
    want = "×".join("N" if s < 0 else str(s) for s in shape)
    if not _numbers_only(value, len(shape)):
        raise PlanFormatError(source, key, f"a {want} array of numbers", value)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PlanFormatError(source, key, f"a {want} array of numbers", value) from None
    if arr.ndim == 1 and len(shape) == 2 and arr.size == 0:
        arr = arr.reshape(0, shape[1])
    ok_shape = arr.ndim == len(shape) and all(s < 0 or s == a for s, a in zip(shape, arr.shape))
    if not ok_shape:
        raise PlanFormatError(source, key, f"a {want} array", f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlanFormatError(source, key, "finite numbers", "NaN or infinity")
    return arr


def _numbers_only(value: Any, ndim: int) -> bool:
    """Lists nested `ndim` deep of JSON numbers only: no strings or booleans that numpy
    would quietly turn into floats."""
    if not isinstance(value, list):
        return False
    if ndim == 1:
        return all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    return all(_numbers_only(v, ndim - 1) for v in value)
