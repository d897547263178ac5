"""FlightTopics: everything the flight writes to its log besides the raw frames.

The plan side once at the start (run metadata, mission/plan/planner attachments, the plan's
trajectory and path, the NED frame, the field's boxes, the plan's verdict), then per event:
each vehicle state and pose, each setpoint as sent, each phase, vehicle and ground log
lines, and the flown verdict. Times come from the injected Clock.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

from ras_mav import __version__
from ras_mav.clock import Clock
from ras_mav.link.offboard import Sent
from ras_mav.link.telemetry import VehicleState
from ras_mav.link.transport import MavFrame
from ras_mav.mission import Mission
from ras_mav.plan import Plan
from ras_mav.record import schemas
from ras_mav.record.writer import Recorder
from ras_mav.transit import Transit
from ras_mav.verify import Verdict, verify

ATTACH_TRANSIT = "transit.json"  # the transit plan (ras-mav.plan/1), when the flight has one
_UNSAFE_RGBA = {"r": 0.9, "g": 0.2, "b": 0.2, "a": 0.6}
_TARGET_RGBA = {"r": 0.2, "g": 0.8, "b": 0.3, "a": 0.4}


class FlightTopics:
    """The flight's log topics on one Recorder; `say` also reaches the operator. `states`
    keeps every vehicle state written (the flown track the verdict judges)."""

    def __init__(self, rec: Recorder, clock: Clock,
                 progress: Callable[[str], None] | None = None) -> None:
        self.rec, self.clock = rec, clock
        self.progress = progress or (lambda line: None)
        self.states: list[VehicleState] = []
        self.commanded: list[tuple[np.ndarray, np.ndarray]] = []  # stream (acc, feedback)

    def state(self, st: VehicleState) -> None:
        self.states.append(st)
        self.rec.message(schemas.VEHICLE_STATE, st.to_dict(), st.t_mono_ns)
        wall = st.t_mono_ns + self.rec.wall_minus_mono_ns
        self.rec.message(schemas.VEHICLE_POSE, {
            "timestamp": schemas.stamp(wall), "frame_id": schemas.NED_FRAME,
            "pose": schemas.pose(st.pos_ned_m)}, st.t_mono_ns)

    def statustext(self, text: str, severity: int) -> None:
        """A vehicle STATUSTEXT (MAV_SEVERITY: 0-3 errors, 4 warning, else info)."""
        level = schemas.ERROR if severity <= 3 else schemas.WARNING if severity == 4 \
            else schemas.INFO
        self.rec.log(text, level, name="vehicle")

    def setpoint(self, s: Sent) -> None:
        if s.phase == "stream":
            self.commanded.append((s.acc_ned_mps2, s.feedback_ned_m))
        self.rec.message(schemas.SETPOINT, {
            "index": s.index, "phase": s.phase, "t_s": s.t_s, "t_mono_ns": s.frame.t_mono_ns,
            "tx_index": s.frame.index, "pos_ned_m": s.pos_ned_m, "vel_ned_mps": s.vel_ned_mps,
            "acc_ned_mps2": s.acc_ned_mps2, "feedback_ned_m": s.feedback_ned_m,
            "type_mask": s.type_mask}, s.frame.t_mono_ns)

    def say(self, text: str, level: int = schemas.INFO) -> None:
        self.rec.log(text, level)
        self.progress(text)

    def phase(self, name: str, detail: str = "") -> None:
        self.rec.message(schemas.PHASE, {"t_mono_ns": self.clock.monotonic_ns(),
                                         "phase": name, "detail": detail})

    def vehicle(self, sysid: int, compid: int, persona: str, vehicle_type: int) -> None:
        self.rec.vehicle_sysid = sysid  # /vehicle/fix from this system only
        self.rec.metadata("vehicle", {"sysid": str(sysid), "compid": str(compid),
                                      "autopilot": persona, "type": str(vehicle_type)})

    def foreign(self, frame: MavFrame) -> None:
        """The first frame of another system after the lock (counted, never used)."""
        self.say(f"ignoring system {frame.sysid} (not the vehicle): its frames are counted, "
                 f"never used (first: {frame.name} from {frame.sysid}/{frame.compid})",
                 schemas.WARNING)

    def lock(self, summary: dict[str, str]) -> None:
        """Which system was the vehicle and how many frames came from others (`lock`)."""
        self.rec.metadata("lock", summary)

    def stream(self, blob: dict[str, Any]) -> None:
        """The compiled setpoint stream, attached as JSON."""
        self.rec.attach(schemas.ATTACH_SETPOINTS, json.dumps(blob).encode(),
                        "application/json")

    def flown_verdict(self, v: Verdict) -> None:
        self.rec.message(schemas.CHECKS, {"kind": "flown", **v.to_dict()})

    def transit(self, t: Transit) -> None:
        """The verified transit to the plan's start: attached, its verdict, one line."""
        self.rec.attach(ATTACH_TRANSIT, json.dumps(t.plan.to_dict()).encode(),
                        "application/json")
        self.rec.message(schemas.CHECKS, {"kind": "transit", **t.verdict.to_dict()})
        self.say(f"transit: {t.plan.n_steps} steps ({t.duration_s:.1f} s) by {t.planner} to "
                 f"the plan's start, lead-in {t.lead_steps} steps, verified (min clearance "
                 f"{t.verdict.min_clearance:.3f})")

    def outcome(self, flown: bool, completed: bool, reason: str) -> None:
        """How the flight ended, for `analyze`: a flight that never streamed is not flown."""
        self.rec.message(schemas.CHECKS, {"kind": "outcome", "flown": flown,
                                          "completed": completed, "reason": reason})

    def plan_side(self, m: Mission, plan: Plan, endpoint: str) -> None:
        """Run metadata, attachments, the plan's trajectory, path, frame, field and verdict."""
        rec = self.rec
        rec.metadata("run", {"tool": f"ras-mav {__version__}", "endpoint": endpoint,
                             "mission": m.name, "start_time_unix_s": f"{self.clock.unix_s():.3f}"})
        rec.attach(schemas.ATTACH_MISSION, m.text.encode(), "application/toml")
        rec.attach(schemas.ATTACH_PLAN, json.dumps(plan.to_dict()).encode(), "application/json")
        rec.attach(schemas.ATTACH_PLANNER, json.dumps({
            "name": m.planner.name, "seed": m.planner.seed,
            "params": str(m.planner.params)}).encode(), "application/json")
        pos = m.frame.to_ned(plan.states[:, [0, 2]])
        rec.message(schemas.PLAN_TRAJECTORY, {
            "tau_s": plan.tau_s, "t_s": (np.arange(len(plan.states)) * plan.tau_s),
            "states": plan.states, "inputs": plan.inputs, "pos_ned_m": pos,
            "reach_index": plan.reach_index, "planner": plan.planner, "seed": plan.seed})
        now = schemas.stamp(int(self.clock.unix_s() * 1e9))
        rec.message(schemas.PLAN_PATH, {"timestamp": now, "frame_id": schemas.NED_FRAME,
                                        "poses": [schemas.pose(p) for p in pos]})
        rec.message(schemas.TF, {"timestamp": now, "parent_frame_id": schemas.WORLD_FRAME,
                                 "child_frame_id": schemas.NED_FRAME,
                                 "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                                 "rotation": schemas.NED_IN_WORLD})
        rec.message(schemas.FIELD, scene(m, now))
        rec.message(schemas.CHECKS, {"kind": "plan", **verify(m.problem, plan).to_dict()})


def scene(m: Mission, now: dict[str, int]) -> dict[str, Any]:
    """foxglove.SceneUpdate cubes: unsafe boxes red, the target green, in local NED."""
    entities = []
    boxes = [(f"unsafe_{i}", b, _UNSAFE_RGBA) for i, b in enumerate(m.problem.unsafe)]
    boxes.append(("target", m.problem.target.box, _TARGET_RGBA))
    for name, b, color in boxes:
        lo = m.frame.to_ned(np.array([b.x_lo, b.y_lo]))
        hi = m.frame.to_ned(np.array([b.x_hi, b.y_hi]))
        center = (lo + hi) / 2
        size = np.abs(hi - lo)
        height = m.frame.alt_m * 2
        center[2] = -height / 2
        entities.append({"timestamp": now, "frame_id": schemas.NED_FRAME, "id": name,
                         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                         "metadata": [], "cubes": [{
                             "pose": schemas.pose(center),
                             "size": {"x": float(size[0]), "y": float(size[1]),
                                      "z": float(height)},
                             "color": color}]})
    return {"deletions": [], "entities": entities}


def progress_line(phase: str, st: VehicleState | None, t0_vehicle_s: float, m: Mission) -> str:
    """The one-line status the operator sees while a phase runs (stream time counts from
    t0 during the stream and the stay, else shows 0)."""
    if st is None:
        return f"[{phase}] waiting for telemetry"
    t_stream_s = st.t_s - t0_vehicle_s if phase in ("transit", "stream", "stay") else 0.0
    tb = m.problem.target.box
    goal = m.frame.to_ned(np.array([(tb.x_lo + tb.x_hi) / 2, (tb.y_lo + tb.y_hi) / 2]))
    d = float(np.linalg.norm((goal - st.pos_ned_m)[:2]))
    n, e, dn = st.pos_ned_m
    return (f"[{phase:>7}] t {t_stream_s:6.2f} s  pos N {n:6.2f} E {e:6.2f} D {dn:5.2f} m  "
            f"to target {d:5.2f} m  mode {st.mode}")
