"""Progress of a campaign on stderr: a redrawn bar on a terminal, a plain line every few
seconds otherwise (logs, CI). Cases done/total, rate, ETA, failures so far."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

FAILED = {"failed", "error", "worker_died", "timeout"}


def is_failure(row: dict[str, Any]) -> bool:
    """A case that should have worked and did not (infeasible/invalid starts are not)."""
    if row.get("status") in FAILED:
        return True
    return row.get("mode") == "fly" and row.get("status") == "solved" and not row.get("passed")


class Progress:
    def __init__(self, total: int, already: int = 0, stream: TextIO | None = None,
                 tty: bool | None = None, period_s: float = 5.0) -> None:
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.total, self.done, self.failures = total, already, 0
        self.started = already
        self.period_s = period_s if not self.tty else 0.2
        self.t0 = self._last = time.monotonic()

    def row(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failures += is_failure(row)

    def line(self) -> str:
        el = time.monotonic() - self.t0
        ran = self.done - self.started
        rate = ran / el if el > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        return (f"{self.done}/{self.total} cases, {rate:.1f}/s, ETA {eta}, "
                f"{self.failures} failed")

    def tick(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.period_s:
            return
        self._last = now
        if self.tty:
            frac = self.done / self.total if self.total else 1.0
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r[{bar:<30}] {self.line()}   ")
        else:
            self.stream.write(f"campaign: {self.line()}\n")
        self.stream.flush()

    def finish(self) -> None:
        self.tick(force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
