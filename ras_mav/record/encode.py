"""What the recorder writes for each thing it is handed: topic messages as plain JSON values.

Pure functions of their arguments (the writer thread calls them): a MAVLink frame becomes
its raw record on /mavlink/<dir>, its decoded fields on /mavlink/<dir>/<NAME> and, for the
locked vehicle's GLOBAL_POSITION_INT, a /vehicle/fix; a field becomes a scene update; a
vehicle pose also gives its /tf transform. Each is a generator, so a message is written
before the next one is built.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Iterator
from typing import Any, Protocol

import orjson

from ras_mav.record import schemas

TopicMessage = tuple[str, dict[str, Any], int]  # topic, JSON data, t_mono_ns


class FrameLike(Protocol):
    """What the recorder needs of a MAVLink frame (link.frame.MavFrame has it)."""

    t_mono_ns: int
    direction: str
    raw: bytes
    sysid: int
    compid: int
    seq: int
    msgid: int
    name: str
    signed: bool
    crc_ok: bool
    index: int

    def fields(self) -> dict[str, Any] | None: ...


def jsonable(value: Any) -> Any:
    """Plain JSON values: non-finite floats -> None, bytes -> list of ints, numpy -> lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, bytes | bytearray):
        return list(value)
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if hasattr(value, "tolist"):
        return jsonable(value.tolist())
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return str(value)


_ORJSON = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _plain(value: Any) -> Any:
    """orjson's fallback for what it does not know: what `jsonable` makes of it."""
    if isinstance(value, bytes | bytearray):
        return list(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def to_json(data: dict[str, Any]) -> bytes:
    """Compact JSON bytes of `data` made plain (never NaN or Infinity: null, as `jsonable`).

    orjson writes the same JSON values about 40 times faster than `json` (it was a quarter
    of a lockstep flight's recorder CPU); what it refuses (an integer beyond 64 bits) goes
    through `jsonable` and `json`."""
    try:
        return orjson.dumps(data, default=_plain, option=_ORJSON)
    except TypeError:
        return json.dumps(jsonable(data), separators=(",", ":"), allow_nan=False).encode()


def topic_messages(topic: str, data: dict[str, Any], t_mono_ns: int) -> Iterator[TopicMessage]:
    """A message logged on `topic`, and what it implies (a field's scene, a pose's /tf)."""
    if topic == schemas.FIELD:
        data = schemas.scene_update(data)
    yield topic, data, t_mono_ns
    if topic == schemas.VEHICLE_POSE:
        yield schemas.TF, schemas.body_transform(data), t_mono_ns


def frame_messages(f: FrameLike, wall_minus_mono_ns: int,
                   vehicle_sysid: int | None) -> Iterator[TopicMessage]:
    """A frame's raw record, its decoded fields (if it parsed) and the vehicle's fix (a
    received GLOBAL_POSITION_INT from `vehicle_sysid`, or from anyone before the lock)."""
    yield (schemas.MAVLINK_RX if f.direction == "rx" else schemas.MAVLINK_TX, {
        "index": f.index, "t_mono_ns": f.t_mono_ns, "direction": f.direction,
        "raw_b64": base64.b64encode(f.raw).decode(), "len": len(f.raw),
        "sysid": f.sysid, "compid": f.compid, "seq": f.seq, "msgid": f.msgid,
        "name": f.name, "signed": f.signed, "crc_ok": f.crc_ok}, f.t_mono_ns)
    fields = f.fields()
    if fields is None:
        return
    yield (schemas.decoded_topic(f.direction, f.name),
           {"index": f.index, "t_mono_ns": f.t_mono_ns, "seq": f.seq, **fields}, f.t_mono_ns)
    if f.name == "GLOBAL_POSITION_INT" and f.direction == "rx" and \
            vehicle_sysid in (None, f.sysid):
        fix = schemas.location_fix(fields, f.t_mono_ns + wall_minus_mono_ns)
        yield schemas.VEHICLE_FIX, fix, f.t_mono_ns


def log_message(text: str, level: int, name: str, t_mono_ns: int,
                wall_minus_mono_ns: int) -> TopicMessage:
    """An operator line as a foxglove.Log on /log."""
    return (schemas.LOG, {"timestamp": schemas.stamp(t_mono_ns + wall_minus_mono_ns),
                          "level": level, "message": text, "name": name, "file": "",
                          "line": 0}, t_mono_ns)
