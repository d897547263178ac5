"""The flown verdict: one function and one set of tolerances, for `fly` and `analyze` alike.

The flown track (telemetry on the vehicle's clock) is resampled every tau * stretch from
the stream's start t0 to the window's end, mapped back to field units with velocities as
flown, and checked by verify.check_trajectory. Telemetry is noisy and the input is a
difference of two measured velocities, so a flown |u| of 1.04 is not a violation of
u_max = 1 that the vehicle committed: bounds get FLOWN_BOUND_TOL of slack and rest at the
end is |v| <= FLOWN_REST_TOL (half the target's v_tol of 0.1). The window is written into
the verdict's extra fields, so `analyze` judges the same samples `fly` judged.

Avoid covers every airborne second: the boxes are checked on the track resampled at the
same step over the whole armed time (takeoff, the transit to the plan's start, the plan,
the stay and the landing), when the window has one (`air_from_vehicle_s`, `air_to_...`);
reach, stay, field and bounds are judged on the mission part, from t0 on, as before. An
avoid violation in the transit has a negative first time (stream time, 0 at the plan's
start).

Positions are judged on telemetry that carries the declared position noise (`[flight.air]`
noise_pos_m), so the verdict errs on the safe side by POS_TOL_SIGMA times that noise: the
target is shrunk and every unsafe box inflated by it (and the target gets no bound slack),
so that "held" on telemetry means held by the truth (measured over the air campaign: 2
false "held" in 121, README). With `[flight] robust = false` the tolerance is 0 and the
target keeps the old slack.

The acceleration bound is split in two. `u_bound` judges what ras-mav commanded: each
stream setpoint's feed-forward acceleration plus the acceleration the autopilot's position
loop makes of the ground correction (K_p K_v times the correction, the loop of
planning/robust.py), against u_max. What the vehicle did (its measured acceleration, which
includes the wind) is reported, not judged, in the extra fields `u_flown_max` and
`u_flown_beyond_wind_max` (the part the declared wind does not explain).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ras_mav.compiler import ned_track_to_field
from ras_mav.link.telemetry import VehicleState
from ras_mav.mission import Mission
from ras_mav.model import Problem, Target
from ras_mav.verify import Check, Verdict, check_trajectory

FLOWN_REST_TOL = 0.05  # |v| at the end of the stay, field units
FLOWN_BOUND_TOL = 0.05  # slack on field bounds and on |u|, |v| limits
POS_TOL_SIGMA = 3.0  # position tolerance, in declared position-noise sigmas
AIRBORNE_CHECKS = ("avoid_samples", "avoid_between")  # judged over the whole armed span


@dataclass(frozen=True)
class Commanded:
    """The stream setpoints as sent within the judged window: feed-forward acceleration and
    ground correction, both (S, 3) NED."""

    acc_ned_mps2: np.ndarray
    feedback_ned_m: np.ndarray


def position_tolerance(mission: Mission) -> float:
    """Field units by which positions are judged conservatively (0 when not robust)."""
    if not mission.flight.robust:
        return 0.0
    return POS_TOL_SIGMA * mission.flight.air.noise_pos_m / mission.frame.m_per_unit


def rest_tolerance(mission: Mission) -> float:
    """|v| that counts as at rest at the end: the target's v_tol with robust flight (the
    truth's own reach test; gusts keep the vehicle moving), else FLOWN_REST_TOL."""
    return mission.problem.target.v_tol if mission.flight.robust else FLOWN_REST_TOL


def judged_problem(mission: Mission) -> Problem:
    """The problem positions are judged against: target shrunk, boxes inflated by the
    position tolerance (robust), else the mission's own."""
    p, tol = mission.problem, position_tolerance(mission)
    if not mission.flight.robust:
        return p
    tb = p.target.box.inflated(-(tol + FLOWN_BOUND_TOL))
    return replace(p, unsafe=tuple(b.inflated(tol) for b in p.unsafe),
                   target=Target(tb, p.target.v_tol))


def _commanded_check(mission: Mission, cmd: Commanded | None) -> tuple[Check, float | None]:
    """u_bound on what ras-mav commanded, and the largest commanded |a| (m/s², per axis)."""
    if cmd is None or not len(cmd.acc_ned_mps2):
        return Check("u_bound", True, detail="no stream setpoints to judge"), None
    from ras_mav.planning.robust import AUTOPILOT_GAINS

    g = AUTOPILOT_GAINS[mission.flight.autopilot]
    a = cmd.acc_ned_mps2[:, :2] + g.pos_p_per_s * g.vel_p_per_s * cmd.feedback_ned_m[:, :2]
    u_max = mission.problem.dynamics.u_max * mission.frame.m_per_unit
    worst = np.max(np.abs(a), axis=1)
    bad = np.nonzero(worst > u_max * (1 + FLOWN_BOUND_TOL))[0]
    peak = float(worst.max())
    if len(bad):
        return Check("u_bound", False, None, None,
                     f"setpoint {int(bad[0])} commands {worst[bad[0]]:.2f} m/s² (feed-forward "
                     f"+ correction) > u_max {u_max:g}"), peak
    return Check("u_bound", True, detail=f"commanded |a| <= {peak:.2f} m/s²"), peak


@dataclass(frozen=True)
class FlownWindow:
    """Where the judged samples lie on the vehicle clock."""

    t0_vehicle_s: float  # vehicle time of stream t_s = 0
    end_vehicle_s: float  # last instant judged
    step_s: float  # tau times the compiler's stretch
    air_from_vehicle_s: float | None = None  # the armed (airborne) span avoid is judged on
    air_to_vehicle_s: float | None = None

    def air_times_s(self) -> np.ndarray | None:
        """Stream times of the airborne avoid samples (None: judge avoid from t0 only)."""
        if self.air_from_vehicle_s is None or self.air_to_vehicle_s is None:
            return None
        n = max(1, int(math.floor((self.air_to_vehicle_s - self.air_from_vehicle_s)
                                  / self.step_s + 1e-9)))
        return self.air_from_vehicle_s - self.t0_vehicle_s + np.arange(n + 1) * self.step_s

    def sample_times_s(self) -> np.ndarray:
        """Stream times of the samples: 0, step, ... up to the end (at least the first)."""
        n = max(0, int(math.floor((self.end_vehicle_s - self.t0_vehicle_s) / self.step_s
                                  + 1e-9)))
        return np.arange(n + 1) * self.step_s

    def to_extra(self) -> dict[str, float]:
        out = {"t0_vehicle_s": self.t0_vehicle_s, "end_vehicle_s": self.end_vehicle_s,
               "step_s": self.step_s}
        if self.air_from_vehicle_s is not None and self.air_to_vehicle_s is not None:
            out.update(air_from_vehicle_s=self.air_from_vehicle_s,
                       air_to_vehicle_s=self.air_to_vehicle_s)
        return out

    @staticmethod
    def from_extra(d: Mapping[str, Any]) -> FlownWindow | None:
        """The window a recorded flown verdict was judged on, or None if it has none."""
        try:
            air = (float(d["air_from_vehicle_s"]), float(d["air_to_vehicle_s"])) \
                if "air_from_vehicle_s" in d else (None, None)
            return FlownWindow(float(d["t0_vehicle_s"]), float(d["end_vehicle_s"]),
                               float(d["step_s"]), *air)
        except (KeyError, TypeError, ValueError):
            return None


@dataclass
class FlownCheck:
    verdict: Verdict
    samples: np.ndarray  # (N+1, 4) field states at the sample times
    sample_t_s: np.ndarray  # (N+1,) stream time of each sample
    pos_ned_m: np.ndarray  # (N+1, 3) the resampled track
    vel_ned_mps: np.ndarray  # (N+1, 3)
    air: FlownCheck | None = None  # the same over the airborne span (avoid's samples)

    def for_check(self, name: str) -> FlownCheck:
        """The samples check `name` was judged on (its first_step indexes them)."""
        return self.air if self.air is not None and name in AIRBORNE_CHECKS else self


def interp_track(t_s: np.ndarray, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray,
                 at_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Track position and velocity (M, 3) at vehicle times at_s, linear between samples
    (t_s (S,) in any order)."""
    order = np.argsort(t_s, kind="stable")
    t = t_s[order]
    pos = np.column_stack([np.interp(at_s, t, pos_ned_m[order, i]) for i in range(3)])
    vel = np.column_stack([np.interp(at_s, t, vel_ned_mps[order, i]) for i in range(3)])
    return pos, vel


def flown_verdict(mission: Mission, t_s: np.ndarray, pos_ned_m: np.ndarray,
                  vel_ned_mps: np.ndarray, window: FlownWindow,
                  commanded: Commanded | None = None) -> FlownCheck:
    """Judge a flown track (vehicle times t_s (S,), NED pos/vel (S, 3)) over `window`, and
    the setpoints ras-mav commanded in it (robust missions)."""
    sample_t = window.sample_times_s()
    pos, vel = interp_track(t_s, pos_ned_m, vel_ned_mps, window.t0_vehicle_s + sample_t)
    samples = ned_track_to_field(mission.frame, pos, vel)
    verdict = check_trajectory(judged_problem(mission), samples, None, window.step_s,
                               rest_tol=rest_tolerance(mission), bound_tol=FLOWN_BOUND_TOL)
    extra: dict[str, Any] = {}
    if mission.flight.robust:
        flown_u = np.abs(np.diff(samples[:, [1, 3]], axis=0)) / window.step_s \
            * mission.frame.m_per_unit
        wind = mission.flight.air.wind_mps2
        check, peak = _commanded_check(mission, commanded)
        verdict.checks["u_bound"] = check
        extra = {"pos_tol": position_tolerance(mission), "u_commanded_max": peak,
                 "u_flown_max": float(flown_u.max()) if flown_u.size else 0.0,
                 "u_flown_beyond_wind_max": float(max(0.0, flown_u.max() - wind))
                 if flown_u.size else 0.0}
    for c in verdict.checks.values():
        if c.first_step is not None and c.first_step < len(sample_t):
            c.first_time_s = float(sample_t[c.first_step])
    verdict.extra.update({"samples": len(sample_t), "rest_tol": FLOWN_REST_TOL,
                          "bound_tol": FLOWN_BOUND_TOL, **extra, **window.to_extra()})
    air = _avoid_airborne(mission, verdict, t_s, pos_ned_m, vel_ned_mps, window)
    return FlownCheck(verdict, samples, sample_t, pos, vel, air)


def _avoid_airborne(mission: Mission, verdict: Verdict, t_s: np.ndarray,
                    pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray, window: FlownWindow
                    ) -> FlownCheck | None:
    """Replace the avoid checks by the same checks over the whole airborne span; the
    airborne samples they were judged on (None: the window has no airborne span)."""
    air_t = window.air_times_s()
    if air_t is None or len(air_t) < 2:
        return None
    pos, vel = interp_track(t_s, pos_ned_m, vel_ned_mps, window.t0_vehicle_s + air_t)
    field = ned_track_to_field(mission.frame, pos, vel)
    air = check_trajectory(judged_problem(mission), field, None, window.step_s,
                           bound_tol=FLOWN_BOUND_TOL)
    for name in AIRBORNE_CHECKS:
        c = air.checks[name]
        if c.first_step is not None and c.first_step < len(air_t):
            c.first_time_s = float(air_t[c.first_step])
        c.detail = f"{c.detail} (airborne, from t = {air_t[0]:.2f} s)".lstrip()
        verdict.checks[name] = c
    verdict.min_clearance = min(verdict.min_clearance, air.min_clearance)
    verdict.min_clearance_samples = min(verdict.min_clearance_samples,
                                        air.min_clearance_samples)
    verdict.extra["air_samples"] = len(air_t)
    return FlownCheck(air, field, air_t, pos, vel)


def airborne_span(t_s: np.ndarray, armed: np.ndarray) -> tuple[float, float] | None:
    """Vehicle times of the first and last armed state (None if never armed)."""
    idx = np.nonzero(np.asarray(armed, bool))[0]
    if not len(idx):
        return None
    return float(t_s[idx[0]]), float(t_s[idx[-1]])


def judge_flight(mission: Mission, states: Sequence[VehicleState], t0_vehicle_s: float,
                 planned_s: float, step_s: float, commanded: Commanded | None = None,
                 **extra: float) -> Verdict | None:
    """The flown verdict at the end of `fly`: from the stream's start to the end of the stay
    (planned_s after it) or the last state, whichever is first, and avoid over the whole
    armed span of `states`; None with too little track.
    `extra` goes into the verdict's extra fields (the log's /check/results)."""
    if sum(1 for st in states if st.t_s >= t0_vehicle_s - 0.5) < 2:
        return None
    t = np.array([st.t_s for st in states])
    air = airborne_span(t, np.array([st.armed for st in states]))
    window = FlownWindow(t0_vehicle_s, min(states[-1].t_s, t0_vehicle_s + planned_s), step_s,
                         *(air or (None, None)))
    if len(window.sample_times_s()) < 2:
        return None
    pos = np.array([st.pos_ned_m for st in states])
    vel = np.array([st.vel_ned_mps for st in states])
    verdict = flown_verdict(mission, t, pos, vel, window, commanded).verdict
    verdict.extra.update(extra)
    return verdict
