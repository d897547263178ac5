"""fly(mission, plan, link, recorder) -> FlightResult: the flight as a sequence of phases.

connect (first vehicle heartbeat) -> preflight (stream rates asked and measured, position
estimate, health, home, limits, on PX4 the takeoff floor and the stream-loss failsafe
(flight/preflight.py), the
transit from the vehicle's position to the plan's start planned and verified (transit.py),
compile) -> arm (from a mode that allows it) -> takeoff -> prime (setpoints before the mode
switch, PX4's rule) -> offboard (OFFBOARD on PX4, GUIDED on ArduPilot) -> air (robust
flight: a hover that measures the air; stronger than declared, the mission is planned again
for it or the flight lands there, flight/air_phase.py) -> transit and plan
as one stream on the vehicle's clock with the path follower's correction (the transit's
setpoints have negative stream times, the plan's start at 0) -> stay -> land and disarm (or
hold). The watchdog ends any phase early (link lost, vehicle left offboard, tracking error
over the bound, time limit) with a one-line reason; the vehicle then goes to the
autopilot's hold. The flown track is judged last, by the one flown verdict.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ras_mav.flight import arming, ending, preflight, setup
from ras_mav.flight.air_phase import measured_air
from ras_mav.flight.arming import refused as _refused
from ras_mav.flight.conclusion import conclude
from ras_mav.flight.feedforward import shaped
from ras_mav.flight.follower import PathFollower
from ras_mav.flight.replanning import stream_phase
from ras_mav.flight.result import FlightResult
from ras_mav.flight.topics import FlightTopics, progress_line
from ras_mav.flight.transit_phase import planned_stream, replanned_if_drifted
from ras_mav.flight.vehicle import Vehicle
from ras_mav.flight.watchdog import Abort
from ras_mav.link.heartbeat import GcsHeartbeat
from ras_mav.link.telemetry import Telemetry, VehicleState
from ras_mav.link.transport import Link
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.planning.robust import budget_for
from ras_mav.record import schemas
from ras_mav.record.writer import Recorder
from ras_mav.setpoints import SetpointStream
from ras_mav.trajectory import stay_point
from ras_mav.transit import Transit

__all__ = ["Abort", "FlightResult", "fly"]

STREAM_LEAD_S = 0.1  # vehicle seconds between scheduling a stream and its first setpoint


def fly(mission: Mission, plan: Plan, link: Link, recorder: Recorder, *, hold: bool = False,
        speed: float | None = None, progress: Callable[[str], None] | None = None,
        heartbeat_timeout_s: float = 5.0, target_system: int | None = None,
        failsafe_hold: bool = False, as_gcs: bool = False) -> FlightResult:
    """Fly `plan` for `mission` over `link`, recording to `recorder` (already started).
    Every wait runs on the link's Clock; `target_system` picks the vehicle among several.
    `failsafe_hold` sets PX4's stream-loss failsafe to Hold for the flight; `as_gcs` sends
    the ground's heartbeat as a GCS (what PX4's data-link-loss failsafe counts)."""
    flight = _Flight(mission, plan, link, recorder, hold, speed, progress,
                     heartbeat_timeout_s, target_system)
    flight.failsafe_hold, flight.as_gcs = failsafe_hold, as_gcs
    return flight.run()


def _climbing(t: Telemetry) -> bool:
    """The takeoff shows in telemetry: 0.1 m up."""
    return t.state is not None and t.state.pos_ned_m[2] < -0.1


def _level_at(alt_m: float) -> Callable[[VehicleState], bool]:
    """Climbed to alt_m above home (within 0.15 m) and no longer climbing."""
    return lambda st: abs(st.pos_ned_m[2] + alt_m) < 0.15 and abs(st.vel_ned_mps[2]) < 0.2


def _air(f: _Flight, enter: Callable[[str], None]) -> None:
    """The air phase (robust flight): hover and measure the air; stronger than declared, the
    flight goes on planned for it (flight/air_phase.py), or Abort before the transit."""
    new = measured_air(f.m, f.budget, f.plan, f.limits, f.v, f.topics, enter)
    if new is not None:
        f.budget, f.m, f.plan = new.budget, new.mission, new.plan
        f.transit, f.stream = planned_stream(f.m, f.plan, f.v.state("air"), f.limits,
                                             f.topics, moving=True)


class _Flight:
    def __init__(self, mission: Mission, plan: Plan, link: Link, rec: Recorder, hold: bool,
                 speed: float | None, progress: Callable[[str], None] | None,
                 heartbeat_timeout_s: float, target_system: int | None = None) -> None:
        self.m, self.plan, self.link = mission, plan, link
        self.hold_at_end = hold or not mission.flight.land
        self.hb_timeout, self.progress = heartbeat_timeout_s, progress or (lambda line: None)
        self.topics = FlightTopics(rec, link.clock, self.progress)
        self.v = Vehicle(link, self.topics, speed, mission.flight.track_error_max_m,
                         tick=self._tick, target_system=target_system)
        self.tel, self.action, self.off = self.v.tel, self.v.action, self.v.off
        self.phase = "connect"
        self.limits = setup.DEFAULT_LIMITS
        self.stream: SetpointStream | None = None
        self.transit: Transit | None = None
        self.streamed = False  # the stream (transit, then plan) began: the vehicle flew
        self.budget = budget_for(mission)
        self.failsafe_hold, self.as_gcs = False, False
        self.guard = preflight.ParamGuard()
        self.takeoff_alt_m = mission.frame.alt_m

    def run(self) -> FlightResult:
        self.topics.plan_side(self.m, self.plan, self.link.url)
        heartbeat = GcsHeartbeat(self.link, lambda: self.tel.clock.rate,
                                 as_gcs=self.as_gcs).start()
        interrupted, completed, reason = False, False, ""
        try:
            try:
                for phase in (self._connect, self._preflight, self._arm, self._takeoff,
                              self._prime_and_offboard, lambda: _air(self, self._enter),
                              self._transit, self._stream, self._stay):
                    phase()
                completed, reason = True, "flew the plan and held the target"
                self._land_or_hold()
            except KeyboardInterrupt:
                interrupted, reason = True, "interrupted by the user (Ctrl-C)"
                self.topics.say(f"abort: {reason}", schemas.WARNING)
                self._safe_hold(land=True)
            except Abort as exc:
                reason = str(exc)
                self.topics.say(f"abort: {reason}", schemas.ERROR)
                if completed:
                    reason = f"flew the plan, then {reason}"
                self._safe_hold(land=not self.hold_at_end)
        finally:
            if self.guard.changed and not self.v.silent():
                self.guard.restore(self.topics)
            heartbeat.stop()
            self.v.close()
        return conclude(self.m, self.plan, self.topics, self.v, self.stream, self.streamed,
                        completed, reason, interrupted)

    # -- the phases ----------------------------------------------------------------------
    def _connect(self) -> None:
        self._enter("connect")
        ident = self.tel.wait_heartbeat(self.hb_timeout)
        self.v.watchdog.offboard_mode = self.tel.modes.offboard
        self.topics.vehicle(ident.sysid, ident.compid, ident.persona, ident.vehicle_type)
        self.topics.say(f"connected: {ident.persona} vehicle sysid {ident.sysid} on "
                        f"{self.link.url}")

    def _preflight(self) -> None:
        self._enter("preflight")
        preflight.ask_rates(self.link, self.tel, self.action, self.topics)
        if not self.tel.wait(lambda t: t.state is not None and t.clock.ready, 5.0):
            raise Abort("preflight: no position estimate (LOCAL_POSITION_NED) within 5 s")
        if self.tel.sensors_ok is False:
            raise Abort("preflight: the vehicle reports unhealthy sensors (SYS_STATUS)")
        setup.use_home(self.v, self.topics)
        self.limits, self.takeoff_alt_m = setup.limits_and_params(
            self.link, self.v, self.m, self.guard, self.failsafe_hold, self.topics)
        self.budget, self.m = setup.flight_budget(self.link, self.v, self.m, self.limits,
                                                  self.topics)
        self.transit, self.stream = planned_stream(
            self.m, self.plan, self.v.state("preflight"), self.limits, self.topics)

    def _arm(self) -> None:
        arming.arm(self.v, self.topics, self._enter)

    def _takeoff(self) -> None:
        self._enter("takeoff")
        alt = self.takeoff_alt_m
        r = self.v.confirmed(self.action.takeoff(alt, seen=_climbing), _climbing, 3.0)
        if not r.ok:
            raise _refused("to take off", r)
        self.v.watch(self.v.reached(_level_at(alt)), 40.0, "takeoff")

    def _prime_and_offboard(self) -> None:
        st = self.v.state("prime")
        self._enter("prime")
        self.off.prime(st.pos_ned_m, 1.0)
        r = self.off.start()
        if not r.ok:
            raise _refused(self.tel.modes.offboard, r)
        self.v.watchdog.in_offboard = True

    def _transit(self) -> None:
        """Stream from the transit's first setpoint; the plan's start is stream time 0."""
        again = replanned_if_drifted(self.m, self.plan, self.v.state("transit"),
                                     self._compiled(), self.limits, self.topics)
        if again is not None:
            self.transit, self.stream = again
        stream = self.stream = shaped(self._compiled(), self.budget.loop)
        if self.budget.robust:  # from the transit on, through the stay and the descent
            self.off.accel_feedback = self.v.accel_correction
        lead_s = -float(stream.t_s[0])
        self._enter("transit", f"{lead_s:.2f} s to the plan's start")
        self.v.follow(PathFollower(stream), self.tel.clock.now() + STREAM_LEAD_S + lead_s)
        self.off.stream(stream, self.v.t0_s, self.v.correction, phase="stream")
        self.streamed = True
        self.v.watch(lambda: self.tel.clock.now() >= self.v.t0_s, lead_s + 10.0, "transit",
                     track=True)

    def _stream(self) -> None:
        self._enter("stream")
        stream_phase(self.m, self.budget, self.limits, self.v, self.topics, self._compiled(),
                     lambda flown: setattr(self, "stream", flown))

    def _stay(self) -> None:
        self._enter("stay")
        self.off.set_hold(self._stay_point(), "stay")
        end = self.v.t0_s + self._compiled().duration_s + self.m.flight.stay_s
        # the hold is the autopilot's: the plan's tracking bound ends with the stream (the
        # stay point is up to STAY_INSET_M from the plan's end); the verdict judges the stay
        self.v.watch(lambda: self.tel.clock.now() >= end, self.m.flight.stay_s + 10.0, "stay")

    def _land_or_hold(self) -> None:
        over = self._stay_point() if self.budget.robust else None
        ending.land_or_hold(self.v, self.topics, self.hold_at_end, self._enter, over)

    def _safe_hold(self, land: bool) -> None:
        self._enter("abort")
        self.v.safe_hold(land)

    # -- helpers -------------------------------------------------------------------------
    def _enter(self, phase: str, detail: str = "") -> None:
        self.phase = phase
        self.topics.phase(phase, detail)

    def _compiled(self) -> SetpointStream:
        assert self.stream is not None, "preflight compiles the stream"
        return self.stream

    def _stay_point(self) -> np.ndarray:
        final = self.plan.states[-1]
        return stay_point(final[[0, 2]], self.m.problem.target.box, self.m.frame)

    def _tick(self) -> None:
        self.progress(progress_line(self.phase, self.tel.state, self.v.t0_s, self.m))
