"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np

from ras_mav.errors import UsageError


def parse_floats(option: str, text: str, count: int, what: str) -> np.ndarray:
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise UsageError(option, f"{count} comma-separated numbers ({what})", text) from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise UsageError(option, f"{count} comma-separated finite numbers ({what})", text)
    return np.array(values)


def parse_param(option: str, text: str) -> tuple[str, Any]:
    """KEY=VALUE with VALUE read as TOML-ish: int, float, true/false, else a string."""
    if "=" not in text:
        raise UsageError(option, "KEY=VALUE", text)
    key, raw = text.split("=", 1)
    low = raw.strip().lower()
    if low in ("true", "false"):
        return key.strip(), low == "true"
    for kind in (int, float):
        try:
            return key.strip(), kind(raw)
        except ValueError:
            pass
    return key.strip(), raw


def print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=1, default=_default)
    sys.stdout.write("\n")


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)
