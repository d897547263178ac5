"""fly(mission, plan, link, recorder) -> FlightResult: the flight, step by step, closed loop.

Heartbeat, preflight (position estimate, health, limits, persona), arm, take off, go to the
plan's start, prime, OFFBOARD (PX4) / GUIDED (ArduPilot), stream the compiled plan on the
vehicle's clock with a ground-side position feedback term, stay, then land and disarm (or
hold). Any abort (link lost, vehicle left offboard, tracking error over the bound, Ctrl-C)
goes to the autopilot's hold with a one-line reason. The flown track, resampled at tau and
mapped back to field units, is then checked against the spec.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ras_mav import __version__
from ras_mav.compiler import compile_plan, ned_track_to_field
from ras_mav.link import _protocol as P
from ras_mav.link.action import Action, ActionResult
from ras_mav.link.offboard import Offboard, Sent
from ras_mav.link.telemetry import Telemetry, VehicleClock, VehicleState
from ras_mav.link.transport import Link
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.record import schemas as S
from ras_mav.record.writer import Recorder
from ras_mav.setpoints import SetpointStream, VehicleLimits
from ras_mav.verify import Verdict, check_trajectory, verify

# Flown-verdict tolerances (field units): a real vehicle is never exactly at rest.
FLOWN_REST_TOL = 0.05  # |v| at the end of the stay (half the target's v_tol of 0.1)
FLOWN_BOUND_TOL = 0.05  # slack on field/target bounds and on |u|, |v| limits
FEEDBACK_KP = 0.3  # ground-side position feedback, per unit error (on top of the autopilot's)
FEEDBACK_KI_PER_S = 0.8
FEEDBACK_MAX_M = 0.5
FEEDBACK_WINDOW_S = 1.0  # how far back along the plan the path-following feedback looks (s)
LINK_LOSS_S = 1.5  # vehicle seconds without any frame (at least 0.3 s of wall time)


@dataclass
class FlightResult:
    ok: bool  # flew to the end and the flown track meets the spec
    completed: bool  # the plan was streamed to its end and the stay held
    reason: str  # one line: what happened
    verdict: Verdict | None = None
    stream: SetpointStream | None = None
    persona: str = ""
    max_track_error_m: float = 0.0
    skipped_setpoints: int = 0
    send_mono_ns: list[int] = field(default_factory=list)
    flight_time_s: float = 0.0  # vehicle time from stream start to end of stay
    interrupted: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "completed": self.completed, "reason": self.reason,
                "persona": self.persona, "max_track_error_m": self.max_track_error_m,
                "skipped_setpoints": self.skipped_setpoints,
                "flight_time_s": self.flight_time_s, "interrupted": self.interrupted,
                "stretch": self.stream.stretch if self.stream else None,
                "verdict": self.verdict.to_dict() if self.verdict else None}


class Abort(Exception):
    """A flight abort with its one-line reason."""


def fly(mission: Mission, plan: Plan, link: Link, recorder: Recorder, *, hold: bool = False,
        speed: float | None = None, progress: Callable[[str], None] | None = None,
        heartbeat_timeout_s: float = 5.0) -> FlightResult:
    """Fly `plan` for `mission` over `link`, recording to `recorder` (already started)."""
    return _Flight(mission, plan, link, recorder, hold, speed, progress,
                   heartbeat_timeout_s).run()


class _Flight:
    def __init__(self, mission: Mission, plan: Plan, link: Link, rec: Recorder, hold: bool,
                 speed: float | None, progress: Callable[[str], None] | None,
                 heartbeat_timeout_s: float) -> None:
        self.m, self.plan, self.link, self.rec = mission, plan, link, rec
        self.hold_at_end = hold or not mission.flight.land
        self.progress = progress or (lambda line: None)
        self.hb_timeout = heartbeat_timeout_s
        self.states: list[VehicleState] = []
        self.tel = Telemetry(link, VehicleClock(speed), on_state=self._on_state,
                             on_statustext=self._on_text)
        self.action = Action(link, self.tel)
        self.off = Offboard(link, self.tel, self.action, on_sent=self._on_sent)
        self.phase = "connect"
        self.stream: SetpointStream | None = None
        self.t0_s = 0.0
        self.in_offboard = False
        self.max_err = 0.0
        self._integral = np.zeros(3)
        self._fb_last_t: float | None = None
        self._stop_hb = threading.Event()

    # -- recording -----------------------------------------------------------------------
    def _on_state(self, st: VehicleState) -> None:
        self.states.append(st)
        self.rec.message(S.VEHICLE_STATE, st.to_dict(), st.t_mono_ns)
        wall = st.t_mono_ns + self.rec.wall_minus_mono_ns
        self.rec.message(S.VEHICLE_POSE, {"timestamp": S.stamp(wall), "frame_id": S.NED_FRAME,
                                          "pose": S.pose(st.pos_ned_m)}, st.t_mono_ns)

    def _on_text(self, text: str, severity: int) -> None:
        level = S.ERROR if severity <= 3 else S.WARNING if severity == 4 else S.INFO
        self.rec.log(text, level, name="vehicle")

    def _on_sent(self, s: Sent) -> None:
        self.rec.message(S.SETPOINT, {
            "index": s.index, "phase": s.phase, "t_s": s.t_s, "t_mono_ns": s.frame.t_mono_ns,
            "tx_index": s.frame.index, "pos_ned_m": s.pos_ned_m, "vel_ned_mps": s.vel_ned_mps,
            "acc_ned_mps2": s.acc_ned_mps2, "feedback_ned_m": s.feedback_ned_m,
            "type_mask": s.type_mask}, s.frame.t_mono_ns)

    def _say(self, text: str, level: int = S.INFO) -> None:
        self.rec.log(text, level)
        self.progress(text)

    def _enter(self, phase: str, detail: str = "") -> None:
        self.phase = phase
        self.rec.message(S.PHASE, {"t_mono_ns": time.monotonic_ns(), "phase": phase,
                                   "detail": detail})

    # -- the flight ----------------------------------------------------------------------
    def run(self) -> FlightResult:
        self._record_plan()
        hb = threading.Thread(target=self._gcs_heartbeat, daemon=True)
        hb.start()
        interrupted = False
        reason = ""
        completed = False
        try:
            try:
                self._preflight()
                self._takeoff_and_go()
                self._stream_and_stay()
                completed = True
                reason = "flew the plan and held the target"
                self._finish()
            except KeyboardInterrupt:
                interrupted, reason = True, "interrupted by the user (Ctrl-C)"
                self._say(f"abort: {reason}", S.WARNING)
                self._safe_hold(land=True)
            except Abort as exc:
                reason = str(exc)
                self._say(f"abort: {reason}", S.ERROR)
                if completed:
                    reason = f"flew the plan, then {reason}"
                self._safe_hold(land=not self.hold_at_end)
        finally:
            self.off.stop()
            self._stop_hb.set()
            self.tel.close()
        verdict = self._flown_verdict() if self.stream is not None else None
        ok = completed and verdict is not None and verdict.ok
        if completed and verdict is not None and not verdict.ok:
            fv = verdict.first_violation
            reason = f"flown track fails the spec: {fv.name} ({fv.detail})" if fv else reason
        return FlightResult(ok, completed, reason, verdict, self.stream, self.tel.identity.persona
                            if self.tel.identity else "", self.max_err, self.off.skipped,
                            list(self.off.send_mono_ns), self._flight_time_s(), interrupted)

    def _preflight(self) -> None:
        self._enter("connect")
        ident = self.tel.wait_heartbeat(self.hb_timeout)
        self.rec.metadata("vehicle", {"sysid": ident.sysid, "compid": ident.compid,
                                      "autopilot": ident.persona, "type": ident.vehicle_type})
        self._say(f"connected: {ident.persona} vehicle sysid {ident.sysid} on {self.link.url}")
        self._enter("preflight")
        if not self.tel.wait(lambda t: t.state is not None and t.clock.ready, 5.0):
            raise Abort("preflight: no position estimate (LOCAL_POSITION_NED) within 5 s")
        if self.tel.sensors_ok is False:
            raise Abort("preflight: the vehicle reports unhealthy sensors (SYS_STATUS)")
        self.action.request_message(P.MSG_HOME_POSITION)
        accel_name, speed_name = P.LIMIT_PARAMS.get(ident.autopilot, P.LIMIT_PARAMS[12])
        scale = P.LIMIT_PARAM_SCALE.get(ident.autopilot, 1.0)
        accel, speed = self.tel.request_param(accel_name), self.tel.request_param(speed_name)
        limits = None
        if accel is not None and speed is not None:
            limits = VehicleLimits(accel * scale, speed * scale)
            self._say(f"vehicle limits: {limits.accel_max_mps2:g} m/s², "
                      f"{limits.speed_max_mps:g} m/s per axis")
        self.limits = limits or VehicleLimits(1.0, 1.0)
        # Plan within a share of the vehicle's acceleration limit, so that the autopilot
        # and the feedback term still have authority to correct errors: a near-time-optimal
        # plan runs at the limit (measured: 0.6 m tracking error into a box without it).
        h = self.m.flight.headroom
        budget = VehicleLimits(self.limits.accel_max_mps2 * h, self.limits.speed_max_mps)
        self.stream = compile_plan(self.plan, self.m.frame, budget)
        self.rec.attach(S.ATTACH_SETPOINTS, json.dumps(self.stream.to_dict()).encode(),
                        "application/json")
        for note in self.stream.notes:
            self._say(note, S.WARNING)

    def _takeoff_and_go(self) -> None:
        assert self.stream is not None
        modes = self.tel.modes
        ardupilot = modes.offboard == "GUIDED"
        if ardupilot:
            r = self.action.set_mode("GUIDED")
            if not r.ok:
                raise Abort(f"vehicle refused GUIDED: {r.result.lower()}")
        self._enter("arm")
        r = self._acked_or_seen(self.action.arm(), lambda t: t.armed, 2.0)
        if not r.ok:
            raise Abort(f"vehicle refused to arm: {r.result.lower().replace('_', ' ')}")
        self._enter("takeoff")
        alt = self.m.frame.alt_m
        r = self._acked_or_seen(self.action.takeoff(alt), lambda t: t.state is not None
                                and t.state.pos_ned_m[2] < -0.1, 3.0)
        if not r.ok:
            raise Abort(f"vehicle refused to take off: {r.result.lower().replace('_', ' ')}")
        self._watch_until(lambda st: abs(st.pos_ned_m[2] + alt) < 0.15
                          and abs(st.vel_ned_mps[2]) < 0.2, 40.0, "takeoff")
        st = self.tel.state
        assert st is not None
        self._enter("prime")
        self.off.prime(st.pos_ned_m, 1.0)
        r = self.off.start()
        if not r.ok:
            raise Abort(f"vehicle refused {modes.offboard}: {r.result.lower().replace('_', ' ')}")
        self.in_offboard = True
        self._enter("goto", "to the plan's start")
        go = _goto_stream(st.pos_ned_m, self.stream.pos_ned_m[0], self.limits,
                          self.stream.rate_hz)
        self.off.stream(go, self.tel.clock.now() + 0.1, phase="goto")
        self._watch(lambda: self.off.wait_stream(0.0), go.duration_s + 20.0, "goto")
        start = self.stream.pos_ned_m[0]
        self._watch_until(lambda s: np.linalg.norm(s.pos_ned_m - start) < 0.05
                          and np.linalg.norm(s.vel_ned_mps) < 0.05, 20.0, "goto")

    def _stream_and_stay(self) -> None:
        assert self.stream is not None
        self._enter("stream")
        self.t0_s = self.tel.clock.now() + 0.1
        self.off.stream(self.stream, self.t0_s, self._feedback)
        self._watch(lambda: self.off.wait_stream(0.0), self.stream.duration_s + 10.0, "stream",
                    track=True)
        self._enter("stay")
        end = self.t0_s + self.stream.duration_s + self.m.flight.stay_s
        self._watch(lambda: self.tel.clock.now() >= end, self.m.flight.stay_s + 10.0, "stay",
                    track=True)

    def _finish(self) -> None:
        if self.hold_at_end:
            self._enter("hold")
            r = self.action.hold()
            self._say(f"holding ({r})")
            return
        self._enter("land")
        r = self.action.land()
        if not r.ok:
            self._say(f"land: {r}", S.WARNING)
            return
        self.in_offboard = False
        self.off.stop()
        self._watch_until(lambda st: self.tel._latest.landed, 60.0, "land", strict=False)
        if self.tel.armed:
            self.action.disarm()
        self._enter("done")
        self._say("landed and disarmed")

    def _acked_or_seen(self, r: ActionResult, seen: Callable[[Telemetry], bool],
                       vehicle_s: float) -> ActionResult:
        """A command whose every ACK was lost but whose effect telemetry shows counts as
        accepted (measured: under 20 % loss the ACK of a takeoff and both retries went
        missing while the vehicle was already climbing)."""
        if r.ok or r.result != "TIMEOUT":
            return r
        if self.tel.wait(seen, self._vehicle_timeout(vehicle_s)):
            self._say(f"{r.what}: no ACK, but telemetry shows it done", S.WARNING)
            return ActionResult(r.what, "ACCEPTED")
        return r

    def _safe_hold(self, land: bool) -> None:
        self._enter("abort")
        if self.link.silent_for_s() > self._loss_s():
            return  # nobody to talk to; the autopilot's own failsafe takes over
        r = self.action.hold()
        self.in_offboard = False
        self.off.stop()
        self._say(f"hold: {r}")
        if land:
            self.action.land()
            self._watch_until(lambda st: self.tel._latest.landed, 60.0, "land", strict=False)
            if self.tel.armed:
                self.action.disarm()

    # -- monitoring ----------------------------------------------------------------------
    def _loss_s(self) -> float:
        return max(0.3, LINK_LOSS_S / self.tel.clock.rate)

    def _vehicle_timeout(self, vehicle_s: float) -> float:
        return vehicle_s / self.tel.clock.rate

    def _watch_until(self, cond: Callable[[VehicleState], bool], vehicle_s: float, what: str,
                     strict: bool = True) -> None:
        def done() -> bool:
            st = self.tel.state
            return st is not None and cond(st)
        self._watch(done, self._vehicle_timeout(vehicle_s), what, strict=strict, wall=True)

    def _watch(self, done: Callable[[], bool], limit_s: float, what: str, track: bool = False,
               strict: bool = True, wall: bool = False) -> None:
        """Poll `done` while checking link, mode and tracking; abort on any failure."""
        limit = limit_s if wall else self._vehicle_timeout(limit_s)
        deadline = time.monotonic() + max(limit, 2.0)
        next_line = 0.0
        while not done():
            now = time.monotonic()
            if now > deadline:
                if strict:
                    raise Abort(f"{what}: not done within {limit_s:.0f} s")
                return
            if self.link.silent_for_s() > self._loss_s():
                raise Abort(f"link lost: nothing received for {self.link.silent_for_s():.1f} s "
                            f"during {what}")
            if self.in_offboard and self.tel.mode and self.tel.mode != self.tel.modes.offboard:
                raise Abort(f"vehicle left {self.tel.modes.offboard} (now {self.tel.mode}) "
                            f"during {what}")
            if track:
                self._check_track()
            if now >= next_line:
                self.progress(self._progress_line())
                next_line = now + 0.5
            time.sleep(0.01)

    def _planned_at(self, t_stream_s: float) -> np.ndarray:
        s = self.stream
        assert s is not None
        return np.array([np.interp(t_stream_s, s.t_s, s.pos_ned_m[:, i]) for i in range(3)])

    def _check_track(self) -> None:
        st = self.tel.state
        if st is None or self.stream is None:
            return
        err = float(np.linalg.norm(self._planned_at(st.t_s - self.t0_s) - st.pos_ned_m))
        self.max_err = max(self.max_err, err)
        if err > self.m.flight.track_error_max_m:
            raise Abort(f"tracking error {err:.2f} m exceeds the bound "
                        f"{self.m.flight.track_error_max_m:g} m")

    def _feedback(self, t_stream_s: float, pos: np.ndarray) -> np.ndarray:
        """PI on the horizontal error between the plan and the last measured position."""
        st = self.tel.state
        if st is None:
            return np.zeros(3)
        t_meas = st.t_s - self.t0_s
        err = self._path_error(t_meas, st.pos_ned_m)
        if self._fb_last_t is not None and t_meas > self._fb_last_t:
            dt = t_meas - self._fb_last_t
            self._integral = np.clip(self._integral + err * dt, -FEEDBACK_MAX_M / FEEDBACK_KI_PER_S,
                                     FEEDBACK_MAX_M / FEEDBACK_KI_PER_S)
        self._fb_last_t = t_meas
        fb = FEEDBACK_KP * err + FEEDBACK_KI_PER_S * self._integral
        return np.clip(fb, -FEEDBACK_MAX_M, FEEDBACK_MAX_M)

    def _path_error(self, t_meas_s: float, pos: np.ndarray) -> np.ndarray:
        """Horizontal error from `pos` to the nearest planned point within the last
        FEEDBACK_WINDOW_S before t_meas (and a little after).

        Path following, not time tracking: a vehicle that runs late (link delay, a slow
        start) is steered back onto the path, never pulled towards where the plan is by
        now, which would cut corners into boxes (measured: 50 ms of delay each way made the
        time-tracking PI clip a box corner)."""
        s = self.stream
        assert s is not None
        lo = int(np.searchsorted(s.t_s, t_meas_s - FEEDBACK_WINDOW_S))
        hi = int(np.searchsorted(s.t_s, t_meas_s + 0.1, side="right"))
        if hi <= lo:
            err = self._planned_at(t_meas_s) - pos
        else:
            d = s.pos_ned_m[lo:hi, :2] - pos[:2]
            k = int(np.argmin(np.einsum("ij,ij->i", d, d)))
            err = np.append(d[k], 0.0)
        err[2] = 0.0
        return err

    def _progress_line(self) -> str:
        st = self.tel.state
        if st is None:
            return f"[{self.phase}] waiting for telemetry"
        t = st.t_s - self.t0_s if self.phase in ("stream", "stay") else 0.0
        tb = self.m.problem.target.box
        goal = self.m.frame.to_ned(np.array([(tb.x_lo + tb.x_hi) / 2, (tb.y_lo + tb.y_hi) / 2]))
        d = float(np.linalg.norm((goal - st.pos_ned_m)[:2]))
        n, e, dn = st.pos_ned_m
        return (f"[{self.phase:>7}] t {t:6.2f} s  pos N {n:6.2f} E {e:6.2f} D {dn:5.2f} m  "
                f"to target {d:5.2f} m  mode {st.mode}")

    def _gcs_heartbeat(self) -> None:
        while not self._stop_hb.is_set():
            self.link.send(self.link.mav.heartbeat_encode(
                P.MAV_TYPE_ONBOARD_CONTROLLER, P.MAV_AUTOPILOT_INVALID, 0, 0, P.MAV_STATE_ACTIVE))
            self._stop_hb.wait(1.0 / max(1.0, self.tel.clock.rate))

    # -- the log's plan side and the verdict ---------------------------------------------
    def _record_plan(self) -> None:
        rec, m, plan = self.rec, self.m, self.plan
        rec.metadata("run", {"tool": f"ras-mav {__version__}", "endpoint": self.link.url,
                             "mission": m.name, "start_time_unix_s": f"{time.time():.3f}"})
        rec.attach(S.ATTACH_MISSION, m.text.encode(), "application/toml")
        rec.attach(S.ATTACH_PLAN, json.dumps(plan.to_dict()).encode(), "application/json")
        rec.attach(S.ATTACH_PLANNER, json.dumps({"name": m.planner.name, "seed": m.planner.seed,
                                                 "params": str(m.planner.params)}).encode(),
                   "application/json")
        pos = m.frame.to_ned(plan.states[:, [0, 2]])
        rec.message(S.PLAN_TRAJECTORY, {
            "tau_s": plan.tau_s, "t_s": (np.arange(len(plan.states)) * plan.tau_s),
            "states": plan.states, "inputs": plan.inputs, "pos_ned_m": pos,
            "reach_index": plan.reach_index, "planner": plan.planner, "seed": plan.seed})
        now = S.stamp(time.time_ns())
        rec.message(S.PLAN_PATH, {"timestamp": now, "frame_id": S.NED_FRAME,
                                  "poses": [S.pose(p) for p in pos]})
        rec.message(S.TF, {"timestamp": now, "parent_frame_id": S.WORLD_FRAME,
                           "child_frame_id": S.NED_FRAME,
                           "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                           "rotation": S.NED_IN_WORLD})
        rec.message(S.FIELD, _scene(m, now))
        v = verify(m.problem, plan)
        rec.message(S.CHECKS, {"kind": "plan", **v.to_dict()})

    def _flight_time_s(self) -> float:
        if not self.states or self.stream is None:
            return 0.0
        return max(0.0, self.states[-1].t_s - self.t0_s)

    def _flown_verdict(self) -> Verdict | None:
        s = self.stream
        assert s is not None
        track = [st for st in self.states if st.t_s >= self.t0_s - 0.5]
        if self.phase in ("connect", "preflight", "arm", "takeoff", "prime", "goto") or \
                len(track) < 2:
            return None
        t = np.array([st.t_s for st in track]) - self.t0_s
        end = min(t[-1], s.duration_s + self.m.flight.stay_s)
        step = self.plan.tau_s * s.stretch
        grid = np.arange(0.0, end + 1e-9, step)
        if len(grid) < 2:
            return None
        pos = np.column_stack([np.interp(grid, t, [st.pos_ned_m[i] for st in track])
                               for i in range(3)])
        vel = np.column_stack([np.interp(grid, t, [st.vel_ned_mps[i] for st in track])
                               for i in range(3)])
        states = ned_track_to_field(self.m.frame, pos, vel)
        v = check_trajectory(self.m.problem, states, None, step,
                             rest_tol=FLOWN_REST_TOL, bound_tol=FLOWN_BOUND_TOL)
        v.extra.update({"samples": len(grid), "rest_tol": FLOWN_REST_TOL,
                        "bound_tol": FLOWN_BOUND_TOL, "stretch": s.stretch,
                        "max_track_error_m": self.max_err})
        self.rec.message(S.CHECKS, {"kind": "flown", **v.to_dict()})
        return v


def _goto_stream(a: np.ndarray, b: np.ndarray, limits: VehicleLimits, rate_hz: float
                 ) -> SetpointStream:
    """A rest-to-rest straight line a -> b at half the vehicle's limits (trapezoid)."""
    d = b - a
    dist = float(np.linalg.norm(d))
    amax, vmax = 0.5 * limits.accel_max_mps2, 0.5 * limits.speed_max_mps
    if dist < 1e-6:
        t = np.array([0.0, 1.0 / rate_hz])
        p = np.tile(b, (2, 1))
        z = np.zeros_like(p)
        return SetpointStream(t, p, z, z.copy(), rate_hz=rate_hz)
    u = d / dist
    t_acc = min(vmax / amax, math.sqrt(dist / amax))
    v_peak = amax * t_acc
    t_cruise = max(0.0, (dist - amax * t_acc**2) / v_peak)
    total = 2 * t_acc + t_cruise
    t = np.arange(int(math.ceil(total * rate_hz)) + 1) / rate_hz
    t = np.minimum(t, total)
    s = np.empty_like(t)
    v = np.empty_like(t)
    acc = np.empty_like(t)
    for i, ti in enumerate(t):
        if ti < t_acc:
            s[i], v[i], acc[i] = 0.5 * amax * ti**2, amax * ti, amax
        elif ti < t_acc + t_cruise:
            s[i], v[i], acc[i] = 0.5 * amax * t_acc**2 + v_peak * (ti - t_acc), v_peak, 0.0
        else:
            r = max(0.0, total - ti)
            s[i], v[i], acc[i] = dist - 0.5 * amax * r**2, amax * r, -amax
    acc[-1] = 0.0
    return SetpointStream(t, a + np.outer(s, u), np.outer(v, u), np.outer(acc, u),
                          rate_hz=rate_hz)


def _scene(m: Mission, now: dict[str, int]) -> dict[str, Any]:
    """foxglove.SceneUpdate cubes: unsafe boxes red, the target green, in local NED."""
    entities = []
    boxes = [(f"unsafe_{i}", b, {"r": 0.9, "g": 0.2, "b": 0.2, "a": 0.6})
             for i, b in enumerate(m.problem.unsafe)]
    boxes.append(("target", m.problem.target.box, {"r": 0.2, "g": 0.8, "b": 0.3, "a": 0.4}))
    for name, b, color in boxes:
        lo = m.frame.to_ned(np.array([b.x_lo, b.y_lo]))
        hi = m.frame.to_ned(np.array([b.x_hi, b.y_hi]))
        center = (lo + hi) / 2
        size = np.abs(hi - lo)
        height = m.frame.alt_m * 2
        center[2] = -height / 2
        entities.append({"timestamp": now, "frame_id": S.NED_FRAME, "id": name,
                         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                         "metadata": [], "cubes": [{"pose": S.pose(center),
                                                    "size": {"x": float(size[0]),
                                                             "y": float(size[1]),
                                                             "z": float(height)},
                                                    "color": color}]})
    return {"deletions": [], "entities": entities}
