"""Clock: the one source of ground time and waiting for the flight path.

Every time read and every sleep or wait in the flight (executive, watchdog, offboard
scheduling, telemetry and ACK waits, the GCS heartbeat) goes through a Clock, and so do the
flight's own threads (started and joined through it), so that a lockstep SITL can drive
the ground side with simulated time instead of the wall (ras_mav/lockstep.py).
`WallClock` is the default: the host's monotonic clock and real sleeps.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """Ground monotonic time and the ways the flight path waits on it."""

    def monotonic_ns(self) -> int:
        """Monotonic ground time, ns (the time base of every frame and log message)."""
        ...

    def monotonic_s(self) -> float:
        """Monotonic ground time, s."""
        ...

    def sleep(self, dt_s: float) -> None:
        """Pause about dt_s (a poll interval; may return a little late)."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return once monotonic_s() >= t_s (at once if it already is)."""
        ...

    def wait(self, event: threading.Event, timeout_s: float) -> bool:
        """Wait until `event` is set or timeout_s passed; True if it is set."""
        ...

    def wait_cond(self, cond: threading.Condition, timeout_s: float) -> None:
        """Wait on `cond` (held by the caller) for a notification or timeout_s."""
        ...

    def unix_s(self) -> float:
        """Calendar time, s since the epoch (for log metadata only)."""
        ...

    def start_thread(self, target: Callable[[], None], name: str) -> threading.Thread:
        """Start a daemon thread of the flight (one that waits on this clock)."""
        ...

    def join(self, thread: threading.Thread, timeout_s: float) -> None:
        """Wait until `thread` (started by start_thread) ended, at most timeout_s."""
        ...


def start_daemon(target: Callable[[], None], name: str) -> threading.Thread:
    """A started daemon thread (the wall and manual clocks' start_thread)."""
    thread = threading.Thread(target=target, name=name, daemon=True)
    thread.start()
    return thread


class WallClock:
    """The host's clocks: time.monotonic_ns and real sleeps (the last millisecond spun, so
    that a setpoint is sent on time rather than one scheduler tick late)."""

    def monotonic_ns(self) -> int:
        return time.monotonic_ns()

    def monotonic_s(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        left = t_s - time.monotonic()
        if left > 0.002:
            time.sleep(left - 0.001)
        while time.monotonic() < t_s:
            pass

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            time.sleep(dt_s)

    def wait(self, event: threading.Event, timeout_s: float) -> bool:
        return event.wait(max(0.0, timeout_s))

    def wait_cond(self, cond: threading.Condition, timeout_s: float) -> None:
        cond.wait(max(0.0, timeout_s))

    def unix_s(self) -> float:
        return time.time()

    def start_thread(self, target: Callable[[], None], name: str) -> threading.Thread:
        return start_daemon(target, name)

    def join(self, thread: threading.Thread, timeout_s: float) -> None:
        thread.join(max(0.0, timeout_s))


WALL = WallClock()


class ManualClock:
    """A clock that moves only when asked: each sleep or unmet wait advances it by the time
    slept. For tests now and the lockstep SITL later; single-threaded use."""

    def __init__(self, start_s: float = 0.0) -> None:
        self.t_s = start_s

    def monotonic_ns(self) -> int:
        return int(round(self.t_s * 1e9))

    def monotonic_s(self) -> float:
        return self.t_s

    def advance(self, dt_s: float) -> None:
        self.t_s += max(0.0, dt_s)

    def sleep(self, dt_s: float) -> None:
        self.advance(dt_s)

    def sleep_until(self, t_s: float) -> None:
        self.t_s = max(self.t_s, t_s)

    def wait(self, event: threading.Event, timeout_s: float) -> bool:
        if not event.is_set():
            self.advance(timeout_s)
        return event.is_set()

    def wait_cond(self, cond: threading.Condition, timeout_s: float) -> None:
        self.advance(timeout_s)

    def unix_s(self) -> float:
        return self.t_s

    def start_thread(self, target: Callable[[], None], name: str) -> threading.Thread:
        return start_daemon(target, name)

    def join(self, thread: threading.Thread, timeout_s: float) -> None:
        thread.join(max(0.0, timeout_s))
