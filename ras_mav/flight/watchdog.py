"""Watchdog: what ends a flight, and the one-line reason why.

A flight ends early when the link falls silent for LINK_LOSS_S of vehicle time (at least
MIN_LOSS_WALL_S of ground time), when the vehicle leaves the offboard mode after the
executive entered it, when the tracking error exceeds the mission's bound, or when a phase
is not done within its time limit. `reason` is the pure decision over one Observation;
`watch` polls a phase's `done` on the injected Clock and raises Abort with that reason.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ras_mav.clock import Clock

LINK_LOSS_S = 1.5  # vehicle seconds without any frame
MIN_LOSS_WALL_S = 0.3
MIN_PHASE_WALL_S = 2.0  # no phase times out sooner than this on the ground clock
POLL_S = 0.01
PROGRESS_EVERY_S = 0.5


class Abort(Exception):
    """A flight abort with its one-line reason."""


@dataclass(frozen=True)
class Observation:
    """What the watchdog looks at, once per poll."""

    silent_s: float  # ground seconds since the last frame received
    mode: str  # the vehicle's mode name ("" before its first heartbeat)
    rate: float  # vehicle seconds per ground second
    track_error_m: float | None = None  # None when tracking is not checked


class Watchdog:
    """`observe(track)` reads the link and vehicle (with the tracking error when `track`);
    `tick` runs every PROGRESS_EVERY_S while a phase is watched."""

    def __init__(self, clock: Clock, observe: Callable[[bool], Observation], offboard_mode: str,
                 track_error_max_m: float, link_loss_s: float = LINK_LOSS_S,
                 tick: Callable[[], None] | None = None) -> None:
        self.clock, self.observe, self.tick = clock, observe, tick
        self.offboard_mode = offboard_mode
        self.track_error_max_m = track_error_max_m
        self.link_loss_s = link_loss_s
        self.in_offboard = False  # set once the vehicle is in offboard, cleared on leaving
        self.max_track_error_m = 0.0

    def loss_s(self, rate: float) -> float:
        """Ground seconds of silence that count as a lost link."""
        return max(MIN_LOSS_WALL_S, self.link_loss_s / rate)

    def reason(self, obs: Observation, what: str) -> str | None:
        """Why the flight must end now (during phase `what`), or None to go on."""
        if obs.silent_s > self.loss_s(obs.rate):
            return f"link lost: nothing received for {obs.silent_s:.1f} s during {what}"
        if self.in_offboard and obs.mode and obs.mode != self.offboard_mode:
            return f"vehicle left {self.offboard_mode} (now {obs.mode}) during {what}"
        if obs.track_error_m is not None:
            self.max_track_error_m = max(self.max_track_error_m, obs.track_error_m)
            if obs.track_error_m > self.track_error_max_m:
                return (f"tracking error {obs.track_error_m:.2f} m exceeds the bound "
                        f"{self.track_error_max_m:g} m")
        return None

    def watch(self, done: Callable[[], bool], limit_s: float, what: str, *,
              track: bool = False, label_s: float | None = None, strict: bool = True) -> None:
        """Poll `done` until it holds; Abort on any reason, or after limit_s ground seconds
        (at least MIN_PHASE_WALL_S) if strict (else return). `label_s` is the limit as the
        message states it (vehicle seconds)."""
        clock = self.clock
        deadline = clock.monotonic_s() + max(limit_s, MIN_PHASE_WALL_S)
        next_tick = 0.0
        while not done():
            now = clock.monotonic_s()
            if now > deadline:
                if strict:
                    shown = limit_s if label_s is None else label_s
                    raise Abort(f"{what}: not done within {shown:.0f} s")
                return
            why = self.reason(self.observe(track), what)
            if why is not None:
                raise Abort(why)
            if self.tick is not None and now >= next_tick:
                self.tick()
                next_tick = now + PROGRESS_EVERY_S
            clock.sleep(POLL_S)
