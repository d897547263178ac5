"""Vehicle: the vehicle as the flight's phases see it.

The link's facades (telemetry, action, offboard) over one Link, the watchdog over them, the
path follower once streaming, and the waits a phase needs: a condition under the watchdog
with a limit in vehicle seconds, a command confirmed by its ACK or by telemetry, landing.
Every wait runs on the link's Clock.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ras_mav.flight.follower import FollowerGains, PathFollower, accel_correction
from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.watchdog import Abort, Observation, Watchdog
from ras_mav.link.action import Action, ActionResult
from ras_mav.link.offboard import Feedback, Offboard
from ras_mav.link.telemetry import Telemetry, VehicleState
from ras_mav.link.transport import Link
from ras_mav.link.vehicle_clock import VehicleClock
from ras_mav.record import schemas
from ras_mav.setpoints import SetpointStream, VehicleLimits


class Vehicle:
    """`speed` is the SITL's speed factor if known (else the vehicle clock estimates it);
    `tick` runs every half second while a phase waits (the operator's progress line);
    `target_system` picks the vehicle when several autopilots share the link (link/lock.py)."""

    def __init__(self, link: Link, topics: FlightTopics, speed: float | None,
                 track_error_max_m: float, tick: Callable[[], None] | None = None,
                 target_system: int | None = None) -> None:
        self.link, self.topics = link, topics
        self.tel = Telemetry(link, VehicleClock(speed, link.clock), on_state=topics.state,
                             on_statustext=topics.statustext, target_system=target_system,
                             on_foreign=topics.foreign)
        self.action = Action(link, self.tel)
        self.off = Offboard(link, self.tel, self.action, on_sent=topics.setpoint)
        self.watchdog = Watchdog(link.clock, self._observe, self.tel.modes.offboard,
                                 track_error_max_m, tick=tick)
        self.follower: PathFollower | None = None  # set when the plan's stream starts
        self.t0_s = 0.0  # vehicle time of the stream's first setpoint

    def state(self, phase: str) -> VehicleState:
        st = self.tel.state
        if st is None:
            raise Abort(f"{phase}: no vehicle state")
        return st

    def follow(self, follower: PathFollower, t0_vehicle_s: float) -> None:
        self.follower, self.t0_s = follower, t0_vehicle_s

    def correction(self, t_stream_s: float, planned_ned_m: np.ndarray) -> np.ndarray:
        """The path follower's term from the last measured position (offboard thread)."""
        st = self.tel.state
        if st is None or self.follower is None:
            return np.zeros(3)
        return self.follower.correction(st.t_s - self.t0_s, st.pos_ned_m)

    def accel_correction(self, ref_pos_ned_m: np.ndarray,
                         ref_vel_ned_mps: np.ndarray) -> np.ndarray:
        """follower.accel_correction from the last measured state (offboard thread)."""
        st = self.tel.state
        if st is None:
            return np.zeros(3)
        return accel_correction(FollowerGains(), ref_pos_ned_m, ref_vel_ned_mps, st.pos_ned_m,
                                st.vel_ned_mps)

    def confirmed(self, r: ActionResult, seen: Callable[[Telemetry], bool],
                  vehicle_s: float) -> ActionResult:
        """`r`, or ACCEPTED if its ACKs were lost but telemetry shows the effect in time."""
        r = self.action.confirm(r, seen, self.tel.clock.wall_s(vehicle_s))
        if r.seen_only:
            self.topics.say(f"{r.what}: no ACK, but telemetry shows it done", schemas.WARNING)
        return r

    def watch(self, done: Callable[[], bool], vehicle_s: float, what: str,
              track: bool = False, strict: bool = True) -> None:
        """Wait for `done` under the watchdog, at most vehicle_s of vehicle time."""
        self.watchdog.watch(done, self.tel.clock.wall_s(vehicle_s), what, track=track,
                            label_s=vehicle_s, strict=strict)

    def stream(self, stream: SetpointStream, t0_vehicle_s: float, phase: str, slack_s: float,
               feedback: Feedback | None = None) -> None:
        """Stream from vehicle time t0 and wait (under the watchdog, tracking the plan if
        `feedback` is given) for its last setpoint, at most its duration + slack_s."""
        self.off.stream(stream, t0_vehicle_s, feedback, phase=phase)
        self.watch(lambda: self.off.wait_stream(0.0), stream.duration_s + slack_s, phase,
                   track=feedback is not None)

    def reached(self, cond: Callable[[VehicleState], bool]) -> Callable[[], bool]:
        """A `done` for watch: the latest vehicle state meets `cond`."""
        return lambda: self.tel.state is not None and cond(self.tel.state)

    def silent(self) -> bool:
        """The link counts as lost (nobody to talk to)."""
        return self.tel.silent_for_s() > self.watchdog.loss_s(self.tel.clock.rate)

    def leave_offboard(self) -> None:
        self.watchdog.in_offboard = False
        self.off.stop()

    def land_and_disarm(self) -> None:
        """After a land command: stop the setpoints, wait to touch down, disarm."""
        self.leave_offboard()
        self.watch(lambda: self.tel.landed, 60.0, "land", strict=False)
        if self.tel.armed:
            self.action.disarm()

    def limits(self) -> VehicleLimits | None:
        """The vehicle's own horizontal limits from its parameters (announced), or None."""
        reported = self.tel.request_limits()
        if reported is None:
            return None
        limits = VehicleLimits(*reported)
        self.topics.say(f"vehicle limits: {limits.accel_max_mps2:g} m/s², "
                        f"{limits.speed_max_mps:g} m/s per axis")
        return limits

    def safe_hold(self, land: bool) -> None:
        """After an abort: the autopilot's hold, then land and disarm if `land`; nothing if
        the link is gone (the autopilot's own failsafe takes over)."""
        if self.silent():
            return
        r = self.action.hold()
        self.leave_offboard()
        self.topics.say(f"hold: {r}")
        if land:
            self.action.land()
            self.land_and_disarm()

    def close(self) -> None:
        self.off.stop()
        self.tel.close()
        self.topics.lock(self.tel.lock.summary())

    def _observe(self, track: bool) -> Observation:
        st, err = self.tel.state, None
        if track and st is not None and self.follower is not None:
            err = self.follower.track_error_m(st.t_s - self.t0_s, st.pos_ned_m)
        return Observation(self.tel.silent_for_s(), self.tel.mode, self.tel.clock.rate, err)
