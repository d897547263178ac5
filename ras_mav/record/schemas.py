"""Topic names and JSON schemas of a flight log (DESIGN.md §5).

Every channel uses `jsonschema` schemas and `json` messages. Foxglove's well-known types keep
their `foxglove.*` names so that its 3D, Map, Plot and Log panels show them without set-up;
their schemas are Foxglove's own, vendored unchanged from `@foxglove/schemas`
(foxglove_schemas/, pinned in its README) and written as the channels' schemas, so a viewer
that trusts the schema accepts every message. ras-mav's own types are named `ras_mav.*`.
Frames: `local_ned` is the vehicle's local NED frame (metres); `/tf` places it under `world`
(x east, y north, z up) and puts `base_link` at the vehicle (the recorder derives that
transform from each /vehicle/pose, and /vehicle/fix from each GLOBAL_POSITION_INT).
Times inside messages are the ground's monotonic clock (`t_mono_ns`) unless
named otherwise; MCAP log times are wall-clock ns (start metadata has the offset).
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

MAVLINK_RX = "/mavlink/rx"
MAVLINK_TX = "/mavlink/tx"
PLAN_TRAJECTORY = "/plan/trajectory"
PLAN_PATH = "/plan/path"
SETPOINT = "/setpoint/compiled"
VEHICLE_STATE = "/vehicle/state"
VEHICLE_POSE = "/vehicle/pose"
VEHICLE_FIX = "/vehicle/fix"
TF = "/tf"
FIELD = "/field/obstacles"
CHECKS = "/check/results"
LOG = "/log"
PHASE = "/flight/phase"
PLAN_REPLAN = "/plan/replan"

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

FOXGLOVE_SCHEMAS_VERSION = "2.1.0"  # @foxglove/schemas on npm; see foxglove_schemas/README.md
FOXGLOVE_TYPES = ("Log", "PoseInFrame", "PosesInFrame", "FrameTransform", "SceneUpdate",
                  "LocationFix")


def foxglove_schema(name: str) -> dict[str, Any]:
    """Foxglove's published JSON schema of `foxglove.<Type>`, as vendored."""
    text = resources.files("ras_mav.record").joinpath(f"foxglove_schemas/{name}.json")
    return dict(json.loads(text.read_text(encoding="utf-8")))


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
    "ras_mav.Replan": _obj("ras_mav.Replan", {
        "t_s": _NUM, "t_mono_ns": _INT, "action": _STR, "reason": _STR,
        "splice_t_s": _NUM, "blend_s": _NUM, "planner": _STR, "planning_time_s": _NUM,
        "start": {"type": "array", "items": _NUM},
        "states": {"type": "array", "items": {"type": "array", "items": _NUM}},
        "pos_ned_m": {"type": "array", "items": _VEC3}, "reach_index": _INT,
    }, "A replan in flight (flight/replan.py): stream time t_s, why, the new plan (field "
       "units) and its positions in local NED from splice_t_s on; action 'abort' has none."),
    **{f"foxglove.{t}": foxglove_schema(f"foxglove.{t}") for t in FOXGLOVE_TYPES},
}

_TOPIC_SCHEMA = {
    MAVLINK_RX: "ras_mav.MavFrame", MAVLINK_TX: "ras_mav.MavFrame",
    PLAN_TRAJECTORY: "ras_mav.PlanTrajectory", PLAN_PATH: "foxglove.PosesInFrame",
    SETPOINT: "ras_mav.Setpoint", VEHICLE_STATE: "ras_mav.VehicleState",
    VEHICLE_POSE: "foxglove.PoseInFrame", TF: "foxglove.FrameTransform",
    VEHICLE_FIX: "foxglove.LocationFix",
    FIELD: "foxglove.SceneUpdate", CHECKS: "ras_mav.CheckResults", LOG: "foxglove.Log",
    PHASE: "ras_mav.Phase", PLAN_REPLAN: "ras_mav.Replan",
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


# The primitive lists of a foxglove.SceneEntity; the published schema requires every one.
SCENE_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                    "models")


def scene_update(update: dict[str, Any]) -> dict[str, Any]:
    """A foxglove.SceneUpdate with every entity's required lists present (empty if absent)."""
    entities = [{**{k: [] for k in SCENE_PRIMITIVES}, "metadata": [], **e}
                for e in update.get("entities", [])]
    return {"deletions": list(update.get("deletions", [])), "entities": entities}


def body_transform(pose_msg: dict[str, Any]) -> dict[str, Any]:
    """foxglove.FrameTransform placing `base_link` at a /vehicle/pose (a PoseInFrame)."""
    p = pose_msg["pose"]
    return {"timestamp": pose_msg["timestamp"], "parent_frame_id": pose_msg["frame_id"],
            "child_frame_id": BODY_FRAME, "translation": dict(p["position"]),
            "rotation": dict(p["orientation"])}


def location_fix(gpi: dict[str, Any], wall_ns: int) -> dict[str, Any]:
    """foxglove.LocationFix from GLOBAL_POSITION_INT fields (degE7, mm above MSL, cm/s)."""
    fix: dict[str, Any] = {
        "timestamp": stamp(wall_ns), "frame_id": BODY_FRAME,
        "latitude": gpi["lat"] / 1e7, "longitude": gpi["lon"] / 1e7, "altitude": gpi["alt"] / 1e3,
        "position_covariance": [0.0] * 9, "position_covariance_type": 0,
        # ENU from NED cm/s
        "velocity": {"x": gpi["vy"] / 100.0, "y": gpi["vx"] / 100.0, "z": -gpi["vz"] / 100.0},
    }
    hdg = gpi.get("hdg")
    if isinstance(hdg, int) and 0 <= hdg < 36000:
        fix["heading"] = hdg / 100.0 * 0.017453292519943295
    return fix
