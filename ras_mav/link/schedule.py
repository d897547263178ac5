"""When to send setpoint k of a stream: wait, send it, or skip it (pure, no I/O).

Setpoint k is due when the vehicle clock reads t0 + t_s[k]; its due time on the ground
clock comes from the VehicleClock. Each due time is computed from the stream's start, so
no error accumulates. A setpoint whose time has already passed by more than
SKIP_AFTER_PERIODS periods (vehicle time) is skipped, never sent late in a burst; the last
setpoint is always sent, so the stream ends where the plan ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

SKIP_AFTER_PERIODS = 2.0
POLL_S = 0.01  # the longest the sender sleeps before looking again (ground s)


class Action(Enum):
    WAIT = "wait"
    SEND = "send"
    SKIP = "skip"


@dataclass(frozen=True)
class Step:
    action: Action
    sleep_s: float = 0.0  # for WAIT: ground seconds to sleep first
    then_send: bool = False  # for WAIT: the sleep ends at the due time; send right after it


def next_step(due_mono_s: float, now_mono_s: float, rate: float, period_s: float,
              last: bool) -> Step:
    """What to do about a setpoint due at ground time due_mono_s, at ground time now.

    `rate` is vehicle seconds per ground second (the speed factor), `period_s` the stream's
    period in vehicle seconds, `last` whether this is the stream's final setpoint."""
    wait_s = due_mono_s - now_mono_s
    if wait_s > 0:
        # A setpoint due within one poll is sent straight after the sleep, however late
        # the host wakes the thread: lateness is judged before sleeping, not after.
        return Step(Action.WAIT, min(wait_s, POLL_S), then_send=wait_s <= POLL_S)
    late_vehicle_s = -wait_s * rate
    if late_vehicle_s > SKIP_AFTER_PERIODS * period_s and not last:
        return Step(Action.SKIP)
    return Step(Action.SEND)
