"""After the flight: the outcome and the one flown verdict recorded, and the FlightResult."""

from __future__ import annotations

import numpy as np

from ras_mav.flight.result import FlightResult, concluded
from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.vehicle import Vehicle
from ras_mav.flight.verdict import Commanded, judge_flight
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.setpoints import SetpointStream
from ras_mav.verify import Verdict


def flown_verdict(m: Mission, plan: Plan, s: SetpointStream, topics: FlightTopics,
                  v: Vehicle) -> Verdict | None:
    """The one flown verdict on the recorded states, written to the log's /check/results."""
    cmd = Commanded(np.array([a for a, _ in topics.commanded]).reshape(-1, 3),
                    np.array([f for _, f in topics.commanded]).reshape(-1, 3))
    verdict = judge_flight(m, topics.states, v.t0_s, s.duration_s + m.flight.stay_s,
                           plan.tau_s * s.stretch, cmd, stretch=s.stretch,
                           max_track_error_m=v.watchdog.max_track_error_m)
    if verdict is not None:
        topics.flown_verdict(verdict)
    return verdict


def conclude(m: Mission, plan: Plan, topics: FlightTopics, v: Vehicle,
             stream: SetpointStream | None, streamed: bool, completed: bool, reason: str,
             interrupted: bool) -> FlightResult:
    """The outcome and the flown verdict recorded (a flight that never streamed is "not
    flown" and gets no verdict), and the FlightResult."""
    topics.outcome(streamed, completed, reason)
    verdict = None
    if stream is not None and streamed:
        verdict = flown_verdict(m, plan, stream, topics, v)
    ok, reason = concluded(completed, reason, verdict)
    tel, off = v.tel, v.off
    persona = tel.identity.persona if tel.identity else ""
    states, t0 = topics.states, v.t0_s
    flight_s = max(0.0, states[-1].t_s - t0) if states and stream else 0.0
    return FlightResult(ok, completed, reason, verdict, stream, persona,
                        v.watchdog.max_track_error_m, off.skipped,
                        list(off.send_mono_ns), flight_s, interrupted,
                        foreign_frames=tel.lock.foreign(), flown=streamed)
