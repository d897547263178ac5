"""Recorder and reader: real MCAP files, read back by the mcap library and by open_flight."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from ras_mav.errors import LogFormatError
from ras_mav.link.transport import MavFrame
from ras_mav.record import Recorder, open_flight, schemas


def _frames(n: int) -> list[MavFrame]:
    """Real MAVLink 2 frames, as the vehicle would send them."""
    mav = mavlink2.MAVLink(None, 1, 1)
    out = []
    for i in range(n):
        msg = mav.local_position_ned_encode(i * 20, 0.1 * i, -0.2 * i, -2.0, 0.5, 0.0, 0.0)
        buf = bytes(msg.pack(mav))
        h = msg.get_header()
        out.append(MavFrame(time.monotonic_ns(), "rx", buf, h.srcSystem, h.srcComponent, h.seq,
                            msg.get_msgId(), msg.get_type(), False, True, i, msg))
    return out


def _write_sample(path, n_frames=50):
    frames = _frames(n_frames)
    with Recorder(path) as rec:
        rec.attach(schemas.ATTACH_MISSION, b'name = "t"\n', "application/toml")
        rec.metadata("run", {"tool": "ras-mav", "endpoint": "test"})
        for f in frames:
            rec.frame(f)
        for k in range(10):
            rec.message(schemas.SETPOINT, {"index": k, "phase": "stream", "t_s": k * 0.02,
                                     "t_mono_ns": 1000 + k, "tx_index": k,
                                     "pos_ned_m": [k, 0, -2], "vel_ned_mps": [1, 0, 0],
                                     "acc_ned_mps2": [0, 0, 0], "feedback_ned_m": [0, 0, 0],
                                     "type_mask": 0xC00})
            rec.message(schemas.VEHICLE_STATE, {"t_s": k * 0.1, "t_mono_ns": 2000 + k,
                                          "pos_ned_m": [k, 0, -2], "vel_ned_mps": [0, 0, 0],
                                          "armed": True, "mode": "OFFBOARD", "landed": False})
        rec.log("hello", schemas.WARNING)
        rec.message(schemas.CHECKS, {"kind": "flown", "ok": True, "checks": {},
                                     "nan": float("nan")})
    return frames


def test_roundtrip_with_the_mcap_library(tmp_path):
    """the file is a complete MCAP that the mcap reader opens, with JSON schemas."""
    path = tmp_path / "f.mcap"
    frames = _write_sample(path)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic for c in summary.channels.values()}
        assert {schemas.MAVLINK_RX, "/mavlink/rx/LOCAL_POSITION_NED", schemas.SETPOINT,
                schemas.LOG} <= topics
        names = {s.name for s in summary.schemas.values()}
        assert "foxglove.Log" in names
        assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
        n = sum(1 for _ in reader.iter_messages())
    assert n == 2 * len(frames) + 20 + 2
    log = open_flight(path)
    assert not log.truncated
    assert [f.raw for f in log.frames] == [f.raw for f in frames]
    assert log.setpoints.pos_ned_m.shape == (10, 3)
    assert log.states.mode == ["OFFBOARD"] * 10
    assert log.mission_text == 'name = "t"\n'
    assert log.metadata["run"]["endpoint"] == "test"
    assert log.logs[0]["message"] == "hello" and log.logs[0]["level"] == schemas.WARNING
    assert log.checks[0]["nan"] is None  # non-finite floats become null, valid JSON


def test_decoded_messages_match_raw_frames(tmp_path):
    """every raw frame re-parses with pymavlink into the decoded message logged beside it."""
    path = tmp_path / "f.mcap"
    _write_sample(path)
    log = open_flight(path)
    decoded = {d["index"]: d for d in log.topic("/mavlink/rx/LOCAL_POSITION_NED")}
    parser = mavlink2.MAVLink(None, 255, 0)
    for f in log.frames:
        msg = parser.parse_char(f.raw)
        assert msg.get_type() == f.name
        fields = msg.to_dict()
        fields.pop("mavpackettype")
        got = {k: decoded[f.index][k] for k in fields}
        assert got == pytest.approx(fields)


@pytest.mark.parametrize("cut", [0.3, 0.6, 0.95])
def test_truncated_file_recovers_complete_chunks(tmp_path, cut):
    """a file cut anywhere reads back without error and says it was truncated."""
    path = tmp_path / "f.mcap"
    with Recorder(path, chunk_size=2000) as rec:
        for f in _frames(400):
            rec.frame(f)
    blob = path.read_bytes()
    short = tmp_path / "short.mcap"
    short.write_bytes(blob[: int(len(blob) * cut)])
    log = open_flight(short)
    assert log.truncated
    assert log.chunks >= 1 or cut < 0.5
    idx = [f.index for f in log.frames]
    assert idx == list(range(len(idx)))  # a prefix, in order, nothing invented


def test_not_mcap_empty_and_bit_flip_are_one_line_errors(tmp_path):
    """damage that is not a cut raises LogFormatError with one line."""
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    text = tmp_path / "text.mcap"
    text.write_text("hello, not a log\n")
    good = tmp_path / "good.mcap"
    _write_sample(good, 200)
    blob = bytearray(good.read_bytes())
    log = open_flight(good)
    assert log.chunks >= 1
    flipped = tmp_path / "flip.mcap"
    chunk_at = _first_chunk_data_offset(bytes(blob))
    blob[chunk_at + 20] ^= 0x10  # a bit inside the first chunk's compressed data
    flipped.write_bytes(bytes(blob))
    for p in (empty, text, flipped, tmp_path / "missing.mcap"):
        with pytest.raises(LogFormatError) as err:
            open_flight(p)
        assert "\n" not in str(err.value) and str(p) in str(err.value)


def _first_chunk_data_offset(blob: bytes) -> int:
    import struct

    pos = 8
    while True:
        op, length = blob[pos], struct.unpack_from("<Q", blob, pos + 1)[0]
        if op == 0x06:
            (clen,) = struct.unpack_from("<I", blob, pos + 9 + 28)
            return pos + 9 + 32 + clen + 8
        pos += 9 + length


def test_killed_writer_loses_at_most_a_second(tmp_path):
    """SIGKILL a process that records at 100 Hz: all but the last second is read back."""
    path = tmp_path / "k.mcap"
    script = textwrap.dedent(f"""
        import time, sys
        from ras_mav.record import Recorder
        rec = Recorder({str(path)!r}).start()
        k = 0
        while True:
            rec.message("/flight/phase", {{"t_mono_ns": time.monotonic_ns(), "phase": str(k),
                                           "detail": ""}})
            if k == 50:
                print("running", flush=True)
            k += 1
            time.sleep(0.01)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "running"
        time.sleep(2.0)
        killed_ns = time.monotonic_ns()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    log = open_flight(path)
    assert log.truncated
    last = max(t for t, _, _ in log.phases)
    assert (killed_ns - last) / 1e9 < 1.0
    phases = [int(p) for _, p, _ in log.phases]
    assert phases == list(range(len(phases)))


def test_recorder_keeps_every_queued_frame(tmp_path):
    """a burst of 10 000 frames queued at once is written in full, in order, by close()."""
    path = tmp_path / "b.mcap"
    frames = _frames(100)
    rec = Recorder(path).start()
    for k in range(10_000):
        rec.frame(frames[k % 100])
    rec.close()
    log = open_flight(path)
    assert len(log.frames) == 10_000
    assert json.loads(json.dumps(log.metadata))["clock"]
    assert np.all(np.diff([f.t_mono_ns for f in log.frames]) >= 0)
