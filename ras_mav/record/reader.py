"""open_flight(path) -> FlightLog: a flight log read back, also from a killed writer.

The file is walked record by record (not through its summary), so a file without a footer
(the writer was killed) yields every complete chunk, attachment and metadata record before
the cut, and says so (`truncated`, `truncated_after_ns`). Damage that is not a cut (bad
magic, a chunk or attachment whose CRC does not match, an undecodable record) raises
LogFormatError with one line.
"""

from __future__ import annotations

import base64
import dataclasses
import gc
import io
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import breakup_chunk

from ras_mav import fileio
from ras_mav.errors import LogFormatError
from ras_mav.plan import Plan
from ras_mav.record import schemas as S

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
CHUNK_CAP_BYTES = 64 << 20  # a chunk may inflate to this much at most (ours are 512 KiB)


class LoggedMessage(NamedTuple):
    log_time_ns: int  # wall clock, ns since the Unix epoch
    data: dict[str, Any]


@dataclass
class LoggedFrame:
    """One MAVLink frame from /mavlink/rx or /mavlink/tx; `raw` is the exact wire bytes."""

    t_mono_ns: int
    direction: str  # "rx" (from the vehicle) or "tx" (from ras-mav)
    index: int  # per-direction counter; the decoded message and setpoints refer to it
    raw: bytes
    sysid: int
    compid: int
    seq: int
    msgid: int
    name: str
    signed: bool
    crc_ok: bool


@dataclass
class SetpointLog:
    """Setpoints as sent (K of them). Arrays: t_s, t_mono_ns, type_mask, tx_index (K,);
    pos_ned_m, vel_ned_mps, acc_ned_mps2, feedback_ned_m (K, 3); phase: K strings.
    t_s is the stream's own time (0 at the first streamed setpoint, in vehicle seconds)."""

    t_s: np.ndarray
    t_mono_ns: np.ndarray
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    acc_ned_mps2: np.ndarray
    feedback_ned_m: np.ndarray
    type_mask: np.ndarray
    tx_index: np.ndarray
    phase: list[str]


@dataclass
class StateLog:
    """Vehicle states the ground side acted on (S of them). Arrays: t_s (vehicle clock,
    seconds since boot), t_mono_ns, armed, landed (S,); pos_ned_m, vel_ned_mps (S, 3);
    mode: S strings."""

    t_s: np.ndarray
    t_mono_ns: np.ndarray
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    armed: np.ndarray
    landed: np.ndarray
    mode: list[str]


@dataclass
class FlightLog:
    """Everything in one flight log.

    - frames: every MAVLink frame, both directions, in log order.
    - setpoints / states: typed arrays (see SetpointLog, StateLog).
    - plan: the Plan from the `plan.json` attachment (None if absent).
    - mission_text: the mission file as flown (`mission.toml` attachment), or None.
    - checks: each /check/results message (dicts with kind 'plan' or 'flown', ok, checks).
    - logs: foxglove.Log dicts (ras-mav's lines and the vehicle's STATUSTEXT), in order.
    - phases: (t_mono_ns, phase, detail) for each flight phase entered.
    - metadata: name -> {key: value} (run facts: version, endpoint, autopilot, start time).
    - attachments: name -> bytes.
    - messages: topic -> [LoggedMessage] for every JSON message, decoded MAVLink included.
    - truncated: the file has no footer (the writer was killed); truncated_after_ns is the
      last recovered log time (wall ns), and chunks the number of complete chunks read.
    """

    path: Path
    frames: list[LoggedFrame]
    setpoints: SetpointLog
    states: StateLog
    plan: Plan | None
    mission_text: str | None
    checks: list[dict[str, Any]]
    logs: list[dict[str, Any]]
    phases: list[tuple[int, str, str]]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    messages: dict[str, list[LoggedMessage]] = field(repr=False)
    truncated: bool = False
    truncated_after_ns: int | None = None
    chunks: int = 0

    def topic(self, name: str) -> list[dict[str, Any]]:
        """The messages of one topic (empty if none)."""
        return [m.data for m in self.messages.get(name, [])]

    @property
    def wall_minus_mono_ns(self) -> int:
        return int(self.metadata.get("clock", {}).get("wall_minus_mono_ns", 0))


def open_flight(path: str | Path) -> FlightLog:
    """Read a flight log; raise LogFormatError (one line) if it is not a usable MCAP file.

    The cyclic garbage collector is paused meanwhile: a long log decodes into millions of
    small acyclic dicts, and the collector's repeated full passes over them made loading
    grow faster than linearly (measured 2x per message at 10 min of flight)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return _open_flight(Path(path))
    finally:
        if enabled:
            gc.enable()


def _open_flight(path: Path) -> FlightLog:
    blob = fileio.read_bytes(path, "log", lambda want, found: LogFormatError(
        f"{path}: expected {want}, found {found}"))
    if not blob:
        raise LogFormatError(f"{path}: empty file, not an MCAP flight log")
    if not blob.startswith(MAGIC):
        raise LogFormatError(f"{path}: not an MCAP file (bad magic)")
    scan = _Scan(path)
    scan.walk(blob)
    try:
        return scan.result()
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        what = f"field {exc}" if isinstance(exc, KeyError) else type(exc).__name__
        raise LogFormatError(f"{path}: not a ras-mav flight log: a message lacks or has a "
                             f"wrong {what}") from None


class _Scan:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.messages: dict[str, list[LoggedMessage]] = {}
        self.attachments: dict[str, bytes] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.footer = False
        self.chunks = 0
        self.last_ns: int | None = None

    def fail(self, offset: int, what: str) -> LogFormatError:
        return LogFormatError(f"{self.path}: damaged MCAP file at byte {offset}: {what}")

    def walk(self, blob: bytes) -> None:
        pos, end = len(MAGIC), len(blob)
        while pos < end:
            if pos + 9 > end:
                return  # cut inside a record header
            opcode = blob[pos]
            (length,) = struct.unpack_from("<Q", blob, pos + 1)
            body_at = pos + 9
            if body_at + length > end:
                return  # cut inside a record body
            body = blob[body_at:body_at + length]
            try:
                self.record(opcode, body)
            except LogFormatError:
                raise
            except Exception as exc:  # any decoding failure of a complete record is damage
                raise self.fail(pos, f"{_opname(opcode)} record undecodable "
                                     f"({type(exc).__name__})") from None
            if opcode == Opcode.FOOTER:
                if blob[body_at + length:] != MAGIC:
                    raise self.fail(body_at + length, "no closing magic after the footer")
                self.footer = True
                return
            pos = body_at + length

    def record(self, opcode: int, body: bytes) -> None:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.SCHEMA:
            s = Schema.read(stream)
            self.schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = Channel.read(stream)
            self.channels[c.id] = c
        elif opcode == Opcode.MESSAGE:
            self.message(Message.read(stream, len(body)))
        elif opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            if len(chunk.data) != len(body) - (8 * 4 + 4 + 4 + len(chunk.compression)):
                raise ValueError("chunk length")
            plain = dataclasses.replace(chunk, compression="", data=self.inflate(chunk))
            try:
                inner = breakup_chunk(plain, validate_crc=True)
            except Exception:
                raise LogFormatError(f"{self.path}: damaged MCAP file: chunk {self.chunks + 1} "
                                     "fails its CRC or does not decompress") from None
            for rec in inner:
                if isinstance(rec, Schema):
                    self.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    self.message(rec)
            self.chunks += 1
        elif opcode == Opcode.ATTACHMENT:
            a = Attachment.read(stream)
            (crc,) = struct.unpack_from("<I", body, len(body) - 4)
            if crc and crc != zlib.crc32(body[:-4]):
                raise LogFormatError(f"{self.path}: damaged MCAP file: attachment {a.name!r} "
                                     "fails its CRC")
            self.attachments[a.name] = a.data
        elif opcode == Opcode.METADATA:
            m = Metadata.read(stream)
            self.metadata[m.name] = dict(m.metadata)
        elif opcode == Opcode.FOOTER:
            Footer.read(stream)
        elif opcode not in set(Opcode) and opcode < 0x80:
            raise ValueError(f"unknown opcode 0x{opcode:02x}")

    def inflate(self, chunk: Chunk) -> bytes:
        """The chunk's records, decompressed into at most its own `uncompressed_size` bytes,
        which must be under CHUNK_CAP_BYTES: a small chunk that claims or inflates to more
        is refused before (or while) decompressing, never allocated."""
        size, n = chunk.uncompressed_size, self.chunks + 1
        if size > CHUNK_CAP_BYTES:
            raise LogFormatError(f"{self.path}: damaged MCAP file: chunk {n} claims {size} "
                                 f"bytes uncompressed, over the cap of {CHUNK_CAP_BYTES}")
        try:
            data = _decompress(chunk.compression, chunk.data, size + 1)
        except LogFormatError:
            raise
        except Exception:
            data = None
        if data is None or len(data) != size:
            raise LogFormatError(f"{self.path}: damaged MCAP file: chunk {n} does not "
                                 f"decompress to its stated {size} bytes")
        return data

    def message(self, m: Message) -> None:
        ch = self.channels.get(m.channel_id)
        if ch is None:
            raise ValueError(f"message on unknown channel {m.channel_id}")
        data = json.loads(m.data) if ch.message_encoding == "json" else {"_raw": m.data}
        self.messages.setdefault(ch.topic, []).append(LoggedMessage(m.log_time, data))
        self.last_ns = m.log_time if self.last_ns is None else max(self.last_ns, m.log_time)

    def result(self) -> FlightLog:
        msgs = self.messages
        frames = [LoggedFrame(
            t_mono_ns=d["t_mono_ns"], direction=d["direction"], index=d["index"],
            raw=base64.b64decode(d["raw_b64"]), sysid=d["sysid"], compid=d["compid"],
            seq=d["seq"], msgid=d["msgid"], name=d["name"], signed=d["signed"],
            crc_ok=d["crc_ok"]) for d in _merged(msgs, S.MAVLINK_RX, S.MAVLINK_TX)]
        plan = None
        if S.ATTACH_PLAN in self.attachments:
            try:
                plan = Plan.from_dict(json.loads(self.attachments[S.ATTACH_PLAN]),
                                      f"{self.path}:{S.ATTACH_PLAN}")
            except (ValueError, Exception) as exc:
                raise LogFormatError(f"{self.path}: attachment {S.ATTACH_PLAN} is not a plan "
                                     f"({exc})") from None
        mission = self.attachments.get(S.ATTACH_MISSION)
        return FlightLog(
            path=self.path,
            frames=frames,
            setpoints=_setpoints([m.data for m in msgs.get(S.SETPOINT, [])]),
            states=_states([m.data for m in msgs.get(S.VEHICLE_STATE, [])]),
            plan=plan,
            mission_text=mission.decode("utf-8", "replace") if mission is not None else None,
            checks=[m.data for m in msgs.get(S.CHECKS, [])],
            logs=[m.data for m in msgs.get(S.LOG, [])],
            phases=[(d["t_mono_ns"], d["phase"], d.get("detail", ""))
                    for d in (m.data for m in msgs.get(S.PHASE, []))],
            metadata=self.metadata,
            attachments=self.attachments,
            messages=msgs,
            truncated=not self.footer,
            truncated_after_ns=None if self.footer else self.last_ns,
            chunks=self.chunks,
        )


def _decompress(compression: str, data: bytes, max_bytes: int) -> bytes | None:
    """At most max_bytes of decompressed output (None: an unknown compression)."""
    if compression == "":
        return data[:max_bytes]
    if compression == "zstd":
        import zstandard

        declared = zstandard.frame_content_size(data)
        if declared >= max_bytes:
            return None
        out = bytearray()
        with zstandard.ZstdDecompressor().stream_reader(data) as reader:
            while len(out) < max_bytes:
                piece = reader.read(max_bytes - len(out))
                if not piece:
                    break
                out += piece
        return bytes(out)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=max_bytes)
    return None


def _merged(msgs: dict[str, list[LoggedMessage]], *topics: str) -> list[dict[str, Any]]:
    rows = [m for t in topics for m in msgs.get(t, [])]
    rows.sort(key=lambda m: (m.data["t_mono_ns"], m.data["direction"], m.data["index"]))
    return [m.data for m in rows]


def _vec(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    if not rows:
        return np.zeros((0, 3))
    return np.array([[np.nan if v is None else v for v in r.get(key) or (0.0, 0.0, 0.0)]
                     for r in rows], float).reshape(-1, 3)


def _setpoints(rows: list[dict[str, Any]]) -> SetpointLog:
    return SetpointLog(
        t_s=np.array([r["t_s"] for r in rows], float),
        t_mono_ns=np.array([r["t_mono_ns"] for r in rows], np.int64),
        pos_ned_m=_vec(rows, "pos_ned_m"),
        vel_ned_mps=_vec(rows, "vel_ned_mps"),
        acc_ned_mps2=_vec(rows, "acc_ned_mps2"),
        feedback_ned_m=_vec(rows, "feedback_ned_m"),
        type_mask=np.array([r["type_mask"] for r in rows], np.int64),
        tx_index=np.array([r.get("tx_index", -1) for r in rows], np.int64),
        phase=[r.get("phase", "") for r in rows],
    )


def _states(rows: list[dict[str, Any]]) -> StateLog:
    return StateLog(
        t_s=np.array([r["t_s"] for r in rows], float),
        t_mono_ns=np.array([r["t_mono_ns"] for r in rows], np.int64),
        pos_ned_m=_vec(rows, "pos_ned_m"),
        vel_ned_mps=_vec(rows, "vel_ned_mps"),
        armed=np.array([bool(r["armed"]) for r in rows], bool),
        landed=np.array([bool(r["landed"]) for r in rows], bool),
        mode=[r.get("mode", "") for r in rows],
    )


def _opname(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode 0x{opcode:02x}"
