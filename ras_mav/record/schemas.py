"""Topic names and JSON schemas of a flight log (DESIGN.md §5).

Every channel uses `jsonschema` schemas and `json` messages. Foxglove's well-known types keep
their `foxglove.*` names so that its 3D, Map, Plot and Log panels show them without set-up;
ras-mav's own types are named `ras_mav.*`. Frames: `local_ned` is the vehicle's local NED
frame (metres); `/tf` places it under `world` (x east, y north, z up) and puts `base_link` at
the vehicle. Times inside messages are the ground's monotonic clock (`t_mono_ns`) unless
named otherwise; MCAP log times are wall-clock ns (start metadata has the offset).
"""

from __future__ import annotations

import json
from typing import Any

MAVLINK_RX = "/mavlink/rx"
MAVLINK_TX = "/mavlink/tx"
PLAN_TRAJECTORY = "/plan/trajectory"
PLAN_PATH = "/plan/path"
SETPOINT = "/setpoint/compiled"
VEHICLE_STATE = "/vehicle/state"
VEHICLE_POSE = "/vehicle/pose"
TF = "/tf"
FIELD = "/field/obstacles"
CHECKS = "/check/results"
LOG = "/log"
PHASE = "/flight/phase"

NED_FRAME = "local_ned"
WORLD_FRAME = "world"
BODY_FRAME = "base_link"

# Attachment names
ATTACH_MISSION = "mission.toml"
ATTACH_PLAN = "plan.json"
ATTACH_PLANNER = "planner.json"
ATTACH_SETPOINTS = "setpoints.json"

# foxglove.Log levels
DEBUG, INFO, WARNING, ERROR, FATAL = 1, 2, 3, 4, 5

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_TIME = {"type": "object", "title": "time", "properties": {"sec": _INT, "nsec": _INT}}
_XYZ = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_POSE = {"type": "object", "title": "foxglove.Pose", "properties": {"position": _XYZ,
                                                                     "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}}


def _obj(title: str, props: dict[str, Any], description: str = "") -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": props}


_FRAME_FIELDS = {
    "index": _INT, "t_mono_ns": _INT, "direction": _STR, "raw_b64": _STR, "len": _INT,
    "sysid": _INT, "compid": _INT, "seq": _INT, "msgid": _INT, "name": _STR, "signed": _BOOL,
    "crc_ok": _BOOL,
}

SCHEMAS: dict[str, dict[str, Any]] = {
    "ras_mav.MavFrame": _obj("ras_mav.MavFrame", _FRAME_FIELDS,
                             "One MAVLink frame as on the wire (raw_b64), with its header."),
    "ras_mav.MavMessage": {
        **_obj("ras_mav.MavMessage", {"index": _INT, "t_mono_ns": _INT, "seq": _INT},
               "The frame with the same direction and index, decoded by pymavlink; "
               "non-finite floats are null."),
        "additionalProperties": True,
    },
    "ras_mav.PlanTrajectory": _obj("ras_mav.PlanTrajectory", {
        "tau_s": _NUM, "t_s": {"type": "array", "items": _NUM},
        "states": {"type": "array", "items": {"type": "array", "items": _NUM}},
        "inputs": {"type": "array", "items": {"type": "array", "items": _NUM}},
        "pos_ned_m": {"type": "array", "items": _VEC3}, "reach_index": _INT,
        "planner": _STR, "seed": {"type": ["integer", "null"]},
    }, "The plan in field units (x=[px,vx,py,vy]) and its positions in local NED."),
    "ras_mav.Setpoint": _obj("ras_mav.Setpoint", {
        "index": _INT, "phase": _STR, "t_s": _NUM, "t_mono_ns": _INT, "tx_index": _INT,
        "pos_ned_m": _VEC3, "vel_ned_mps": _VEC3, "acc_ned_mps2": _VEC3,
        "feedback_ned_m": _VEC3, "type_mask": _INT,
    }, "A setpoint as sent: stream time t_s, send time t_mono_ns, its /mavlink/tx index; "
       "feedback_ned_m is the ground-side position correction included in pos_ned_m."),
    "ras_mav.VehicleState": _obj("ras_mav.VehicleState", {
        "t_s": _NUM, "t_mono_ns": _INT, "pos_ned_m": _VEC3, "vel_ned_mps": _VEC3,
        "armed": _BOOL, "mode": _STR, "landed": _BOOL,
    }, "The state the ground side acts on; t_s is the vehicle's clock (time_boot_ms)."),
    "ras_mav.CheckResults": {
        **_obj("ras_mav.CheckResults", {"kind": _STR, "ok": _BOOL, "checks": {"type": "object"}},
               "A spec verdict: kind 'plan' (the plan) or 'flown' (the telemetry)."),
        "additionalProperties": True,
    },
    "ras_mav.Phase": _obj("ras_mav.Phase", {"t_mono_ns": _INT, "phase": _STR, "detail": _STR},
                          "The executive entered a flight phase."),
    "foxglove.Log": _obj("foxglove.Log", {
        "timestamp": _TIME, "level": _INT, "message": _STR, "name": _STR, "file": _STR,
        "line": _INT,
    }, "A log message"),
    "foxglove.PoseInFrame": _obj("foxglove.PoseInFrame", {
        "timestamp": _TIME, "frame_id": _STR, "pose": _POSE}, "A timestamped pose"),
    "foxglove.PosesInFrame": _obj("foxglove.PosesInFrame", {
        "timestamp": _TIME, "frame_id": _STR, "poses": {"type": "array", "items": _POSE}},
        "An array of timestamped poses"),
    "foxglove.FrameTransform": _obj("foxglove.FrameTransform", {
        "timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR,
        "translation": _XYZ, "rotation": _QUAT}, "A transform between two frames"),
    "foxglove.SceneUpdate": _obj("foxglove.SceneUpdate", {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": _obj("foxglove.SceneEntity", {
            "timestamp": _TIME, "frame_id": _STR, "id": _STR, "lifetime": _TIME,
            "frame_locked": _BOOL, "metadata": {"type": "array"},
            "cubes": {"type": "array", "items": _obj("foxglove.CubePrimitive", {
                "pose": _POSE, "size": _XYZ, "color": _COLOR})},
        })},
    }, "An update to the entities displayed in a 3D scene"),
}

_TOPIC_SCHEMA = {
    MAVLINK_RX: "ras_mav.MavFrame", MAVLINK_TX: "ras_mav.MavFrame",
    PLAN_TRAJECTORY: "ras_mav.PlanTrajectory", PLAN_PATH: "foxglove.PosesInFrame",
    SETPOINT: "ras_mav.Setpoint", VEHICLE_STATE: "ras_mav.VehicleState",
    VEHICLE_POSE: "foxglove.PoseInFrame", TF: "foxglove.FrameTransform",
    FIELD: "foxglove.SceneUpdate", CHECKS: "ras_mav.CheckResults", LOG: "foxglove.Log",
    PHASE: "ras_mav.Phase",
}


def decoded_topic(direction: str, name: str) -> str:
    """`/mavlink/rx/HEARTBEAT` and the like: one topic per direction and message type."""
    return f"/mavlink/{direction}/{name}"


def schema_name(topic: str) -> str:
    """The schema of a topic; unknown topics under /mavlink/ are decoded messages."""
    if topic in _TOPIC_SCHEMA:
        return _TOPIC_SCHEMA[topic]
    if topic.startswith("/mavlink/rx/") or topic.startswith("/mavlink/tx/"):
        return "ras_mav.MavMessage"
    raise KeyError(f"no schema for topic {topic!r}")


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


def stamp(t_ns: int) -> dict[str, int]:
    """Foxglove time {sec, nsec} from integer nanoseconds."""
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}


def pose(pos_ned_m: Any) -> dict[str, Any]:
    return {"position": {"x": float(pos_ned_m[0]), "y": float(pos_ned_m[1]),
                         "z": float(pos_ned_m[2])},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


# local NED under an x-east, y-north, z-up world: swap x/y and flip z (a 180° turn about
# the axis (1, 1, 0)/√2).
NED_IN_WORLD = {"x": 0.7071067811865476, "y": 0.7071067811865476, "z": 0.0, "w": 0.0}
