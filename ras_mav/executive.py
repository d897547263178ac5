"""fly(mission, plan, link, recorder) -> FlightResult: the flight as a sequence of phases.

connect (first vehicle heartbeat) -> preflight (position estimate, health, limits, compile)
-> arm -> takeoff -> prime (setpoints before the mode switch, PX4's rule) -> offboard
(OFFBOARD on PX4, GUIDED on ArduPilot) -> go to the plan's start -> stream the compiled plan
on the vehicle's clock with the path follower's correction -> stay -> land and disarm (or
hold). The watchdog ends any phase early (link lost, vehicle left offboard, tracking error
over the bound, time limit) with a one-line reason; the vehicle then goes to the
autopilot's hold. The flown track is judged last, by the one flown verdict.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ras_mav.flight.follower import PathFollower
from ras_mav.flight.result import FlightResult
from ras_mav.flight.topics import FlightTopics, progress_line
from ras_mav.flight.verdict import judge_flight
from ras_mav.flight.watchdog import Abort, Observation, Watchdog
from ras_mav.link.action import Action, ActionResult
from ras_mav.link.heartbeat import GcsHeartbeat
from ras_mav.link.offboard import Offboard
from ras_mav.link.telemetry import Telemetry, VehicleState
from ras_mav.link.transport import Link
from ras_mav.link.vehicle_clock import VehicleClock
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.record import schemas
from ras_mav.record.writer import Recorder
from ras_mav.setpoints import SetpointStream, VehicleLimits
from ras_mav.trajectory import compile_with_headroom, goto_stream
from ras_mav.verify import Verdict

__all__ = ["Abort", "FlightResult", "fly"]

DEFAULT_LIMITS = VehicleLimits(1.0, 1.0)  # when the vehicle does not report its own
STREAM_LEAD_S = 0.1  # vehicle seconds between scheduling a stream and its first setpoint
_BEFORE_STREAM = ("connect", "preflight", "arm", "takeoff", "prime", "goto")


def fly(mission: Mission, plan: Plan, link: Link, recorder: Recorder, *, hold: bool = False,
        speed: float | None = None, progress: Callable[[str], None] | None = None,
        heartbeat_timeout_s: float = 5.0) -> FlightResult:
    """Fly `plan` for `mission` over `link`, recording to `recorder` (already started).
    Every wait runs on the link's Clock."""
    return _Flight(mission, plan, link, recorder, hold, speed, progress,
                   heartbeat_timeout_s).run()


def _refused(what: str, r: ActionResult) -> Abort:
    return Abort(f"vehicle refused {what}: {r.result.lower().replace('_', ' ')}")


class _Flight:
    def __init__(self, mission: Mission, plan: Plan, link: Link, rec: Recorder, hold: bool,
                 speed: float | None, progress: Callable[[str], None] | None,
                 heartbeat_timeout_s: float) -> None:
        self.m, self.plan, self.link, self.clock = mission, plan, link, link.clock
        self.hold_at_end = hold or not mission.flight.land
        self.hb_timeout = heartbeat_timeout_s
        self.progress = progress or (lambda line: None)
        self.topics = FlightTopics(rec, self.clock, self.progress)
        self.tel = Telemetry(link, VehicleClock(speed, self.clock), on_state=self.topics.state,
                             on_statustext=self.topics.statustext)
        self.action = Action(link, self.tel)
        self.off = Offboard(link, self.tel, self.action, on_sent=self.topics.setpoint)
        self.watchdog = Watchdog(self.clock, self._observe, self.tel.modes.offboard,
                                 mission.flight.track_error_max_m, tick=self._tick)
        self.phase = "connect"
        self.limits = DEFAULT_LIMITS
        self.stream: SetpointStream | None = None
        self.follower: PathFollower | None = None
        self.t0_s = 0.0  # vehicle time of the stream's first setpoint

    def run(self) -> FlightResult:
        self.topics.plan_side(self.m, self.plan, self.link.url)
        heartbeat = GcsHeartbeat(self.link, lambda: self.tel.clock.rate).start()
        interrupted, completed, reason = False, False, ""
        try:
            try:
                for phase in (self._connect, self._preflight, self._arm, self._takeoff,
                              self._prime_and_offboard, self._go_to_start, self._stream,
                              self._stay):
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
            self.off.stop()
            heartbeat.stop()
            self.tel.close()
        verdict = self._flown_verdict() if self.stream is not None else None
        ok = completed and verdict is not None and verdict.ok
        if completed and verdict is not None and not verdict.ok:
            fv = verdict.first_violation
            reason = f"flown track fails the spec: {fv.name} ({fv.detail})" if fv else reason
        persona = self.tel.identity.persona if self.tel.identity else ""
        return FlightResult(ok, completed, reason, verdict, self.stream, persona,
                            self.watchdog.max_track_error_m, self.off.skipped,
                            list(self.off.send_mono_ns), self._flight_time_s(), interrupted)

    # -- the phases ----------------------------------------------------------------------
    def _connect(self) -> None:
        self._enter("connect")
        ident = self.tel.wait_heartbeat(self.hb_timeout)
        self.watchdog.offboard_mode = self.tel.modes.offboard
        self.topics.vehicle(ident.sysid, ident.compid, ident.persona, ident.vehicle_type)
        self.topics.say(f"connected: {ident.persona} vehicle sysid {ident.sysid} on "
                        f"{self.link.url}")

    def _preflight(self) -> None:
        self._enter("preflight")
        if not self.tel.wait(lambda t: t.state is not None and t.clock.ready, 5.0):
            raise Abort("preflight: no position estimate (LOCAL_POSITION_NED) within 5 s")
        if self.tel.sensors_ok is False:
            raise Abort("preflight: the vehicle reports unhealthy sensors (SYS_STATUS)")
        self.action.request_home_position()
        reported = self.tel.request_limits()
        if reported is not None:
            self.limits = VehicleLimits(*reported)
            self.topics.say(f"vehicle limits: {self.limits.accel_max_mps2:g} m/s², "
                            f"{self.limits.speed_max_mps:g} m/s per axis")
        self.stream = compile_with_headroom(self.plan, self.m.frame, self.limits,
                                            self.m.flight.headroom)
        self.topics.stream(self.stream.to_dict())
        for note in self.stream.notes:
            self.topics.say(note, schemas.WARNING)

    def _arm(self) -> None:
        if self.tel.modes.offboard == "GUIDED":  # ArduPilot arms in the mode it flies in
            r = self.action.set_mode("GUIDED")
            if not r.ok:
                raise _refused("GUIDED", r)
        self._enter("arm")
        r = self._confirmed(self.action.arm(), lambda t: t.armed, 2.0)
        if not r.ok:
            raise _refused("to arm", r)

    def _takeoff(self) -> None:
        self._enter("takeoff")
        alt = self.m.frame.alt_m
        r = self._confirmed(self.action.takeoff(alt), lambda t: t.state is not None
                            and t.state.pos_ned_m[2] < -0.1, 3.0)
        if not r.ok:
            raise _refused("to take off", r)
        self._watch(self._reached(lambda st: abs(st.pos_ned_m[2] + alt) < 0.15
                                  and abs(st.vel_ned_mps[2]) < 0.2), 40.0, "takeoff")

    def _prime_and_offboard(self) -> None:
        st = self._state()
        self._enter("prime")
        self.off.prime(st.pos_ned_m, 1.0)
        r = self.off.start()
        if not r.ok:
            raise _refused(self.tel.modes.offboard, r)
        self.watchdog.in_offboard = True

    def _go_to_start(self) -> None:
        stream = self._compiled()
        self._enter("goto", "to the plan's start")
        go = goto_stream(self._state().pos_ned_m, stream.pos_ned_m[0], self.limits,
                         stream.rate_hz)
        self.off.stream(go, self.tel.clock.now() + STREAM_LEAD_S, phase="goto")
        self._watch(lambda: self.off.wait_stream(0.0), go.duration_s + 20.0, "goto")
        start = stream.pos_ned_m[0]
        self._watch(self._reached(lambda s: bool(np.linalg.norm(s.pos_ned_m - start) < 0.05
                                                 and np.linalg.norm(s.vel_ned_mps) < 0.05)),
                    20.0, "goto")

    def _stream(self) -> None:
        stream = self._compiled()
        self._enter("stream")
        self.follower = PathFollower(stream)
        self.t0_s = self.tel.clock.now() + STREAM_LEAD_S
        self.off.stream(stream, self.t0_s, self._correction)
        self._watch(lambda: self.off.wait_stream(0.0), stream.duration_s + 10.0, "stream",
                    track=True)

    def _stay(self) -> None:
        self._enter("stay")
        end = self.t0_s + self._compiled().duration_s + self.m.flight.stay_s
        self._watch(lambda: self.tel.clock.now() >= end, self.m.flight.stay_s + 10.0, "stay",
                    track=True)

    def _land_or_hold(self) -> None:
        if self.hold_at_end:
            self._enter("hold")
            self.topics.say(f"holding ({self.action.hold()})")
            return
        self._enter("land")
        r = self.action.land()
        if not r.ok:
            self.topics.say(f"land: {r}", schemas.WARNING)
            return
        self._land_and_disarm()
        self._enter("done")
        self.topics.say("landed and disarmed")

    def _safe_hold(self, land: bool) -> None:
        self._enter("abort")
        if self.link.silent_for_s() > self.watchdog.loss_s(self.tel.clock.rate):
            return  # nobody to talk to; the autopilot's own failsafe takes over
        r = self.action.hold()
        self.watchdog.in_offboard = False
        self.off.stop()
        self.topics.say(f"hold: {r}")
        if land:
            self.action.land()
            self._land_and_disarm()

    def _land_and_disarm(self) -> None:
        self.watchdog.in_offboard = False
        self.off.stop()
        self._watch(lambda: self.tel.landed, 60.0, "land", strict=False)
        if self.tel.armed:
            self.action.disarm()

    # -- helpers -------------------------------------------------------------------------
    def _enter(self, phase: str, detail: str = "") -> None:
        self.phase = phase
        self.topics.phase(phase, detail)

    def _state(self) -> VehicleState:
        st = self.tel.state
        if st is None:
            raise Abort(f"{self.phase}: no vehicle state")
        return st

    def _compiled(self) -> SetpointStream:
        assert self.stream is not None, "preflight compiles the stream"
        return self.stream

    def _correction(self, t_stream_s: float, planned_ned_m: np.ndarray) -> np.ndarray:
        """The path follower's term from the last measured position (offboard thread)."""
        st = self.tel.state
        if st is None or self.follower is None:
            return np.zeros(3)
        return self.follower.correction(st.t_s - self.t0_s, st.pos_ned_m)

    def _confirmed(self, r: ActionResult, seen: Callable[[Telemetry], bool],
                   vehicle_s: float) -> ActionResult:
        r = self.action.confirm(r, seen, self.tel.clock.wall_s(vehicle_s))
        if r.seen_only:
            self.topics.say(f"{r.what}: no ACK, but telemetry shows it done", schemas.WARNING)
        return r

    def _observe(self, track: bool) -> Observation:
        st, err = self.tel.state, None
        if track and st is not None and self.follower is not None:
            err = self.follower.track_error_m(st.t_s - self.t0_s, st.pos_ned_m)
        return Observation(self.link.silent_for_s(), self.tel.mode, self.tel.clock.rate, err)

    def _tick(self) -> None:
        self.progress(progress_line(self.phase, self.tel.state, self.t0_s, self.m))

    def _watch(self, done: Callable[[], bool], vehicle_s: float, what: str,
               track: bool = False, strict: bool = True) -> None:
        """Wait for `done` under the watchdog, at most vehicle_s of vehicle time."""
        self.watchdog.watch(done, self.tel.clock.wall_s(vehicle_s), what, track=track,
                            label_s=vehicle_s, strict=strict)

    def _reached(self, cond: Callable[[VehicleState], bool]) -> Callable[[], bool]:
        return lambda: self.tel.state is not None and cond(self.tel.state)

    # -- the verdict ---------------------------------------------------------------------
    def _flight_time_s(self) -> float:
        states = self.topics.states
        return max(0.0, states[-1].t_s - self.t0_s) if states and self.stream else 0.0

    def _flown_verdict(self) -> Verdict | None:
        if self.phase in _BEFORE_STREAM:
            return None
        s = self._compiled()
        v = judge_flight(self.m, self.topics.states, self.t0_s, s.duration_s + self.m.flight.stay_s,
                         self.plan.tau_s * s.stretch, stretch=s.stretch,
                         max_track_error_m=self.watchdog.max_track_error_m)
        if v is not None:
            self.topics.flown_verdict(v)
        return v
