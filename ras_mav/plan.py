"""The Plan value and its file format, `plan.json` with tag "ras-mav.plan/1" (DESIGN.md §3)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav.errors import PlanFormatError

FORMAT_TAG = "ras-mav.plan/1"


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
        return write_json_atomic(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: Any, source: str = "<plan>") -> Plan:
        if not isinstance(data, dict):
            raise PlanFormatError(source, "(top level)", "a JSON object", type(data).__name__)
        if data.get("format") != FORMAT_TAG:
            raise PlanFormatError(source, "format", f'"{FORMAT_TAG}"', data.get("format"))
        tau = _number(data, "tau", source)
        if not tau > 0:
            raise PlanFormatError(source, "tau", "a positive number", tau)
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
            mission=data.get("mission"),
        )

    @classmethod
    def read(cls, path: str | Path) -> Plan:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise PlanFormatError(source, "(file)", "an existing plan file",
                                  "no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise PlanFormatError(source, "(file)", "a readable UTF-8 file", str(exc)) from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            where = f"line {exc.lineno} column {exc.colno}"
            raise PlanFormatError(source, where, "valid JSON", exc.msg) from None
        return cls.from_dict(data, source)


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """Write JSON to a temporary file beside `path`, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _number(data: dict[str, Any], key: str, source: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PlanFormatError(source, key, "a finite number", value)
    return float(value)


def _array(data: dict[str, Any], key: str, shape: tuple[int, ...], source: str) -> np.ndarray:
    value = data.get(key)
    want = "×".join("N" if s < 0 else str(s) for s in shape)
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
