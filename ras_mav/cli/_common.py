"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ras_mav.errors import TimeLimitError, UsageError


def number(lo: float, hi: float, unit: str = "",
           integer: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number (or whole number) in [lo, hi], the range in the
    message. nan, inf and anything outside are refused in one line (exit 2)."""
    kind = "a whole number" if integer else "a number"
    span = f"[{int(lo)}, {int(hi)}]" if integer else f"[{lo:g}, {hi:g}]"
    want = f"{kind} in {span}{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, found {text!r}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"expected {want}, found {text!r}")
        return value

    return parse


def in_range(option: str, value: float | None, lo: float, hi: float,
             unit: str = "") -> float | None:
    """The same check as `number`, after parsing (for options whose parser is not ours)."""
    if value is not None and not (math.isfinite(value) and lo <= value <= hi):
        raise UsageError(option, f"a number in [{lo:g}, {hi:g}]{' ' + unit if unit else ''}",
                         value)
    return value


SEED = number(0, 2**63 - 1, integer=True)
TIME_LIMIT_S = number(1e-3, 86400, "s")


@contextlib.contextmanager
def hard_deadline(limit_s: float | None, what: str, hint: str) -> Iterator[None]:
    """A backstop behind a planner's own time checks (made between its stages): past
    limit_s plus a grace of 10 % (at least 1 s), TimeLimitError (exit 1). Main thread only."""
    if limit_s is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    grace_s = limit_s + max(1.0, 0.1 * limit_s)

    def expire(*_: object) -> None:
        raise TimeLimitError(f"{what} stopped: past its time limit of {limit_s:g} s ({hint})")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, grace_s)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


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


def add_target_system(p: argparse.ArgumentParser, what: str) -> None:
    """`--target-system N`: the vehicle's MAVLink system id, where several share a link."""
    p.add_argument("--target-system", type=number(1, 255, integer=True), default=None,
                   metavar="N", help=f"{what} the vehicle with MAVLink system id N (1-255); "
                   "without it, more than one autopilot heartbeating on the link is refused")
