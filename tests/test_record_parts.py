"""The Recorder's parts on their own: encode (what each item becomes), LogFile (the honest
file: completeness, removal, rename, refusal), Sinks and the Drain (the writer thread's
loop, run here on the test's thread). Real MCAP files, read back with the mcap library."""

from __future__ import annotations

import os
import queue
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mav2

from ras_mav.link.frame import frame_of
from ras_mav.record import schemas
from ras_mav.record.drain import STOP, Drain
from ras_mav.record.encode import frame_messages, jsonable, log_message, topic_messages
from ras_mav.record.log_file import LogFile
from ras_mav.record.sinks import Sinks

WALL_NS = 1_700_000_000_000_000_000  # wall minus monotonic, any fixed offset


def _gpi_frame(sysid: int):
    mav = mav2.MAVLink(None, sysid, 1)
    msg = mav.global_position_int_encode(1000, 473977420, 85455940, 488000, 5000, 10, -20,
                                         5, 9000)
    raw = bytes(msg.pack(mav))
    return frame_of(42, "rx", raw, mav2.MAVLink(None).parse_char(raw), 7)


def _phase(k: int, phase: str = "x") -> dict[str, Any]:
    return {"t_mono_ns": k, "phase": phase, "detail": ""}


def _topics(path: Path) -> list[str]:
    with open(path, "rb") as fh:
        return [ch.topic for _, ch, _ in make_reader(fh).iter_messages()]


def test_a_frame_gives_raw_decoded_and_the_locked_vehicles_fix():
    f = _gpi_frame(sysid=3)
    topics = [t for t, _, _ in frame_messages(f, WALL_NS, vehicle_sysid=None)]
    assert topics == [schemas.MAVLINK_RX, "/mavlink/rx/GLOBAL_POSITION_INT", schemas.VEHICLE_FIX]
    assert [t for t, _, _ in frame_messages(f, WALL_NS, vehicle_sysid=3)] == topics
    assert len(list(frame_messages(f, WALL_NS, vehicle_sysid=1))) == 2  # another system's
    raw, decoded, fix = frame_messages(f, WALL_NS, None)
    assert raw[1]["index"] == 7 and raw[1]["len"] == len(f.raw) and raw[2] == 42
    assert decoded[1]["lat"] == 473977420 and decoded[1]["seq"] == 0
    assert fix[1]["timestamp"] == schemas.stamp(42 + WALL_NS)
    bad = frame_of(5, "rx", b"\x00junk", None, 0)
    assert [t for t, _, _ in frame_messages(bad, WALL_NS, None)] == [schemas.MAVLINK_RX]


def test_a_pose_brings_its_transform_and_a_field_its_scene():
    pose = {"timestamp": schemas.stamp(1), "frame_id": schemas.NED_FRAME,
            "pose": schemas.pose([1.0, 2.0, -3.0])}
    (t1, _, _), (t2, tf, _) = topic_messages(schemas.VEHICLE_POSE, pose, 9)
    assert (t1, t2) == (schemas.VEHICLE_POSE, schemas.TF)
    assert tf["child_frame_id"] == schemas.BODY_FRAME
    [(topic, scene, _)] = topic_messages(schemas.FIELD, {"entities": [{"id": "a"}]}, 9)
    assert topic == schemas.FIELD and scene["entities"][0]["cubes"] == []
    topic, line, t = log_message("hi", schemas.WARNING, "ras-mav", 5, WALL_NS)
    assert (topic, line["message"], line["timestamp"], t) == \
        (schemas.LOG, "hi", schemas.stamp(5 + WALL_NS), 5)


def test_jsonable_makes_plain_json_values():
    assert jsonable({"a": float("nan"), 1: b"\x01\x02", "v": np.array([1.5, np.inf]),
                     "t": (1, True), "o": Path("p")}) == \
        {"a": None, "1": [1, 2], "v": [1.5, None], "t": [1, True], "o": "p"}


def test_log_file_completeness_follows_flushes(tmp_path):
    f = LogFile(tmp_path / "a" / "f.mcap", 512 * 1024, start_mono_ns=100)
    sp = {"phase": "stream", "t_s": 1.25}
    f.write(schemas.SETPOINT, schemas.schema_name(schemas.SETPOINT), sp, b"{}", 500, 500)
    assert (f.messages_written, f.complete_ns, f.last_complete_stream_t_s) == (1, 100, None)
    f.flush()
    assert (f.complete_ns, f.last_complete_stream_t_s) == (500, 1.25)
    f.metadata("run", {"k": "v"})
    f.attach("a.txt", b"hello", "text/plain", WALL_NS)
    f.close()
    assert f.failure is None and _topics(f.path) == [schemas.SETPOINT]


def test_log_file_notices_removal_and_then_writes_nothing(tmp_path):
    path = tmp_path / "f.mcap"
    f = LogFile(path, 512 * 1024, start_mono_ns=0)
    name = schemas.schema_name(schemas.PHASE)
    f.write(schemas.PHASE, name, _phase(1), b'{"t_mono_ns":1}', 1, 1)
    f.flush()
    os.unlink(path)
    f.write(schemas.PHASE, name, _phase(2), b'{"t_mono_ns":2}', 2, 2)
    f.flush()
    assert f.failure == "the log file was removed or replaced while writing"
    assert isinstance(f.error, Exception) and f.complete_ns == 1
    f.write(schemas.PHASE, name, _phase(3), b"{}", 3, 3)
    f.close()
    assert f.messages_written == 2 and f.complete_ns == 1 and not path.exists()


def test_log_file_rename_moves_it_and_the_check_follows(tmp_path):
    part, final = tmp_path / ".f.mcap.part", tmp_path / "f.mcap"
    f = LogFile(part, 512 * 1024, start_mono_ns=0)
    f.rename(final)
    f.write(schemas.PHASE, schemas.schema_name(schemas.PHASE), _phase(1), b"{}", 1, 1)
    f.close()
    assert f.failure is None and f.path == final and not part.exists()
    assert _topics(final) == [schemas.PHASE]
    (tmp_path / "dir").mkdir()
    g = LogFile(tmp_path / "g.part", 512 * 1024, start_mono_ns=0)
    g.rename(tmp_path / "dir")  # not a regular file: refused, and said
    assert g.failure is not None and "--log" in g.failure and g.path == tmp_path / "g.part"


class _Collect:
    def __init__(self) -> None:
        self.topics: list[str] = []

    def publish(self, topic: str, schema_name: str, data: bytes, log_time_ns: int) -> None:
        self.topics.append(topic)


class _Broken:
    def publish(self, topic: str, schema_name: str, data: bytes, log_time_ns: int) -> None:
        raise ConnectionResetError(104, "Connection reset by peer")


def test_a_failing_sink_is_dropped_and_said_the_others_go_on():
    sinks, good = Sinks(), _Collect()
    sinks.add(_Broken())
    sinks.add(good)
    for _ in range(2):
        sinks.publish(schemas.PHASE, "x", b"{}", 0)
    assert good.topics == [schemas.PHASE] * 2
    assert sinks.errors == ["_Broken: Connection reset by peer (ECONNRESET)"]


def test_drain_writes_items_in_order_and_survives_a_bad_one(tmp_path):
    items: queue.SimpleQueue[Any] = queue.SimpleQueue()
    f = LogFile(tmp_path / "f.mcap", 512 * 1024, start_mono_ns=0)
    sinks, seen = Sinks(), _Collect()
    sinks.add(seen)
    for item in [("msg", schemas.PHASE, _phase(1), 1), ("frame", _gpi_frame(3)),
                 ("log", "hello", schemas.INFO, "ras-mav", 50), ("meta", "run", {"k": "v"}),
                 STOP]:
        items.put(item)
    Drain(items, f, sinks, WALL_NS, 0.05, lambda: 3).run()
    assert f.failure is None and _topics(f.path) == seen.topics == [
        schemas.PHASE, schemas.MAVLINK_RX, "/mavlink/rx/GLOBAL_POSITION_INT",
        schemas.VEHICLE_FIX, schemas.LOG]
    g = LogFile(tmp_path / "g.mcap", 512 * 1024, start_mono_ns=0)
    for item in [("msg", "/no/such/topic", {}, 1), ("msg", schemas.PHASE, _phase(2), 2), STOP]:
        items.put(item)
    sinks = Sinks()
    sinks.add(after := _Collect())
    Drain(items, g, sinks, WALL_NS, 0.05, lambda: None).run()
    assert g.failure is not None and g.failure.startswith("KeyError")
    assert after.topics == [schemas.PHASE]  # the sinks keep getting messages
