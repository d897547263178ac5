"""The stream phase with replanning: stream the plan, check each new vehicle state with
flight/replan.py, splice a new plan in when it says so, abort (to the executive's safe
hold) when it says the vehicle cannot follow or no safe plan exists. Every decision other
than "go" is logged on /plan/replan and said on /log."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ras_mav.flight.ending import descend_over
from ras_mav.flight.replan import (
    NoPlan,
    ReplanConfig,
    Splice,
    clearance_m,
    decide,
    replan_config,
    safe_point,
    splice,
)
from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.vehicle import Vehicle
from ras_mav.flight.watchdog import Abort
from ras_mav.link.telemetry import VehicleState
from ras_mav.lockstep import LockstepClock
from ras_mav.mission import Mission
from ras_mav.planning.robust import Budget
from ras_mav.record import schemas
from ras_mav.setpoints import SetpointStream, VehicleLimits

SLACK_S = 10.0  # vehicle seconds beyond the stream's end before the phase times out
STALE_S = 2.0  # vehicle seconds: a newest state older than this means the loop is blind
RETREAT_S = 4.0  # vehicle seconds an abort holds at the safe point before the executive's hold


class ReplanningStream:
    def __init__(self, mission: Mission, budget: Budget, limits: VehicleLimits,
                 config: ReplanConfig, v: Vehicle, topics: FlightTopics) -> None:
        self.m, self.budget, self.limits, self.cfg = mission, budget, limits, config
        self.v, self.topics = v, topics
        self.history_s: list[float] = []
        self._last_state_t: float | None = None
        self._due: tuple[str, str, VehicleState] | None = None
        self.flown: SetpointStream | None = None  # the stream with every splice so far
        self.drift_seen_m = 0.0  # the largest path error of the stream so far
        self.work_budget = isinstance(v.link.clock, LockstepClock)  # replan.splice

    def fly(self, stream: SetpointStream, started: bool = False) -> SetpointStream:
        """Stream from the vehicle's t0_s (set by follow; `started`: already streaming)
        until the last setpoint; returns the stream as finally flown (with every splice)."""
        v = self.v
        self.flown = stream
        if not started:
            v.off.stream(stream, v.t0_s, v.correction, phase="stream")
        while True:
            self._due = None
            v.watch(self._done, stream.duration_s - self._t_now() + SLACK_S, "stream",
                    track=True)
            if self._due is None:
                return stream
            action, reason, st = self._due
            t_s = st.t_s - v.t0_s
            if action == "abort":
                self._log(t_s, "abort", reason)
                self._retreat(stream, st)
                raise Abort(f"replan: {reason}")
            clock = v.tel.clock
            earliest = clock.now() - v.t0_s + self.cfg.lead_at(clock.rate)
            result = splice(self.m, self.budget, self.limits, stream, t_s, st.pos_ned_m,
                            st.vel_ned_mps, earliest, self.cfg.blend_accel_mps2,
                            self.drift_seen_m, self.work_budget)
            self.history_s.append(t_s)
            if isinstance(result, Splice) and clock.now() - v.t0_s >= result.splice_t_s:
                result = NoPlan("planned too late for its splice instant", True)
            if isinstance(result, NoPlan):
                near = clearance_m(self.m, st.pos_ned_m)
                if result.retry and near >= self.cfg.near_box_m or "stream ends" in result.why:
                    self._log(t_s, "skip", f"{reason}; {result.why}")
                    continue
                self._log(t_s, "abort", f"{reason}; {result.why}")
                self._retreat(stream, st)
                raise Abort(f"replan ({reason}): {result.why}; holding")
            assert v.follower is not None
            v.follower = v.follower.carried_to(result.stream)
            v.off.stream(result.stream, v.t0_s, v.correction, phase="stream",
                         start_index=result.start_index)
            stream = self.flown = result.stream
            self._log(t_s, "replan", reason, result)

    def _retreat(self, stream: SetpointStream, st: VehicleState) -> None:
        """Before the executive's hold: hold (offboard) at the nearest stream point clear of
        the boxes for RETREAT_S and descend there, so that the hold and landing happen away
        from them (the autopilot's own hold would stop where the vehicle is, maybe at a
        box's edge)."""
        v = self.v
        if v.tel.clock.now() - st.t_s > STALE_S:
            return  # blind: nothing to steer by
        point = safe_point(self.m, stream, st.pos_ned_m)
        self.topics.say(f"abort: holding at N {point[0]:.2f} E {point[1]:.2f} m, clear of "
                        f"the boxes, then the autopilot's hold", schemas.WARNING)
        v.follower = None
        v.off.set_hold(point, "abort")
        end = v.tel.clock.now() + RETREAT_S
        v.watch(lambda: v.tel.clock.now() >= end, RETREAT_S + 2.0, "abort hold", strict=False)
        if self.m.flight.land:  # the autopilot's land from low over the point, not from its
            #                     altitude (LAND drifts with the gusts: measured into a box)
            descend_over(v, self.topics, point, lambda phase: self.topics.phase(phase, ""))

    def _t_now(self) -> float:
        st = self.v.tel.state
        return 0.0 if st is None else st.t_s - self.v.t0_s

    def _done(self) -> bool:
        """The stream has ended, or a new state asks for a replan (or an abort)."""
        v = self.v
        if v.off.wait_stream(0.0):
            return True
        st = v.tel.state
        if st is None or v.follower is None:
            return False
        age = v.tel.clock.now() - st.t_s
        frames_s = v.link.silent_for_s() * v.tel.clock.rate  # vehicle s since any frame
        if age > STALE_S and frames_s < age / 2:  # frames, but no state: blind; a silent
            #                                       link is the watchdog's to report
            self._due = ("abort", f"no vehicle state for {age:.1f} s: the loop is blind", st)
            return True
        if st.t_s == self._last_state_t:
            return False
        self._last_state_t = st.t_s
        t_s = st.t_s - v.t0_s
        if t_s < 0.0:
            return False
        drift = float(np.linalg.norm(v.follower.path_error(t_s, st.pos_ned_m)))
        self.drift_seen_m = max(self.drift_seen_m, drift)
        d = decide(self.cfg, t_s, drift, clearance_m(self.m, st.pos_ned_m), self.history_s)
        if d.action == "go":
            return False
        self._due = (d.action, d.reason, st)
        return True

    def _log(self, t_s: float, action: str, reason: str, s: Splice | None = None) -> None:
        msg: dict = {"t_s": t_s, "t_mono_ns": self.topics.clock.monotonic_ns(),
                     "action": action, "reason": reason}
        if s is not None:
            msg.update(splice_t_s=s.splice_t_s, blend_s=s.blend_s, planner=s.plan.planner,
                       planning_time_s=s.planning_time_s, start=s.plan.states[0],
                       states=s.plan.states, reach_index=s.plan.reach_index,
                       pos_ned_m=self.m.frame.to_ned(s.plan.states[:, [0, 2]]))
        self.topics.rec.message(schemas.PLAN_REPLAN, msg)
        level = schemas.ERROR if action == "abort" else schemas.WARNING
        what = (f"replanned at t {t_s:.2f} s ({reason}): {s.plan.n_steps} steps in "
                f"{1000 * s.planning_time_s:.0f} ms, blend {s.blend_s:.1f} s"
                if s is not None else f"replan: {action} at t {t_s:.2f} s: {reason}")
        self.topics.say(what, level)


def stream_phase(m: Mission, budget: Budget, limits: VehicleLimits, v: Vehicle,
                 topics: FlightTopics, stream: SetpointStream,
                 flown: Callable[[SetpointStream], None]) -> None:
    """The executive's stream phase on the started stream: watched to its end (robust flight
    off), or with replanning; `flown` gets the stream as flown (with every splice), also
    when an abort ends the phase."""
    if not budget.robust:
        v.watch(lambda: v.off.wait_stream(0.0), stream.duration_s + 10.0, "stream",
                track=True)
        return
    cfg = replan_config(budget, limits.accel_max_mps2)
    topics.say(cfg.describe())
    flight = ReplanningStream(m, budget, limits, cfg, v, topics)
    try:
        flight.fly(stream, started=True)
    finally:
        flown(flight.flown or stream)
