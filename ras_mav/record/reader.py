"""open_flight(path) -> FlightLog: a flight log read back, also from a killed writer.

The file is walked record by record (not through its summary), so a file without a footer
(the writer was killed) yields every complete chunk, attachment and metadata record before
the cut, and says so (`truncated`, `truncated_after_ns`). Damage that is not a cut (bad
magic, a chunk or attachment whose CRC does not match, an undecodable record) raises
LogFormatError with one line.
"""

from __future__ import annotations

import dataclasses
import gc
import io
import json
import struct
import zlib
from binascii import a2b_base64
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import orjson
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
from mcap.stream_reader import get_chunk_data_stream

from ras_mav import fileio
from ras_mav.errors import LogFormatError
from ras_mav.plan import Plan
from ras_mav.record import schemas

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
    - messages: topic -> [LoggedMessage] for every JSON message, decoded MAVLink included;
      each topic is decoded on first access (most analysis steps need few topics).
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
    messages: Mapping[str, list[LoggedMessage]] = field(repr=False)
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

    Decoding runs under `_decoding()` (see there)."""
    with _decoding():
        return _open_flight(Path(path))


@contextmanager
def _decoding() -> Iterator[None]:
    """Pause the cyclic garbage collector while a log decodes, then freeze what exists.

    A long log decodes into millions of small acyclic dicts and lists: the collector's
    repeated full passes over them made loading grow faster than linearly (2x per message
    at 10 min of flight), and made the analysis after it 2-3x slower. gc.freeze() moves
    them out of the collector's generations; reference counting still frees them with the
    log."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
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
        return _flight_log(scan)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        what = f"field {exc}" if isinstance(exc, KeyError) else type(exc).__name__
        raise LogFormatError(f"{path}: not a ras-mav flight log: a message lacks or has a "
                             f"wrong {what}") from None


class _Scan:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.messages = LazyTopics(path)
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
                inner = _chunk_blob(plain)
            except Exception:
                raise LogFormatError(f"{self.path}: damaged MCAP file: chunk {self.chunks + 1} "
                                     "fails its CRC or does not decompress") from None
            try:
                self.chunk_records(inner)
            except (struct.error, ValueError) as exc:
                raise LogFormatError(f"{self.path}: damaged MCAP file: chunk {self.chunks + 1} "
                                     f"holds an undecodable record ({exc})") from None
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

    def chunk_records(self, blob: bytes) -> None:
        """A chunk's records (decompressed) in order: schemas and channels are registered;
        messages are cut out with one struct call each and go straight to their topic's raw
        rows (mcap.records.Message's per-field reads were a third of the load time)."""
        rows_of: dict[int, list[tuple[int, bytes]]] = {}
        last = -1 if self.last_ns is None else self.last_ns
        unpack_head, msg_head = _RECORD_HEAD.unpack_from, _MSG_HEAD.unpack_from
        message, head = int(Opcode.MESSAGE), _MSG_HEAD.size + 9  # plain ints, no enum lookups
        pos, length = 0, len(blob)
        while pos < length:
            opcode, size = unpack_head(blob, pos)
            start, pos = pos, pos + 9 + size
            if pos > length:
                raise ValueError("a record runs past the chunk's end")
            if opcode == message:
                cid, _, t, _ = msg_head(blob, start + 9)
                rows = rows_of.get(cid)
                if rows is None:
                    rows = rows_of[cid] = self.rows(cid)
                rows.append((t, blob[start + head:pos]))
                if t > last:
                    last = t
            elif opcode == Opcode.SCHEMA:
                sc = Schema.read(ReadDataStream(io.BytesIO(blob[start + 9:pos])))
                self.schemas[sc.id] = sc
            elif opcode == Opcode.CHANNEL:
                ch = Channel.read(ReadDataStream(io.BytesIO(blob[start + 9:pos])))
                self.channels[ch.id] = ch
                rows_of.pop(ch.id, None)  # a channel id redefined: look it up again
        if last >= 0:
            self.last_ns = last

    def rows(self, channel_id: int) -> list[tuple[int, bytes]]:
        ch = self.channels.get(channel_id)
        if ch is None:
            raise ValueError(f"message on unknown channel {channel_id}")
        return self.messages.rows(ch.topic, ch.message_encoding == "json")

    def message(self, m: Message) -> None:
        self.rows(m.channel_id).append((m.log_time, m.data))
        self.last_ns = m.log_time if self.last_ns is None else max(self.last_ns, m.log_time)


def _flight_log(scan: _Scan) -> FlightLog:
    """The scanned records as a FlightLog (a plan attachment that is not a plan is damage)."""
    msgs = scan.messages
    frames = [LoggedFrame(
        t_mono_ns=d["t_mono_ns"], direction=d["direction"], index=d["index"],
        raw=a2b_base64(d["raw_b64"]), sysid=d["sysid"], compid=d["compid"],
        seq=d["seq"], msgid=d["msgid"], name=d["name"], signed=d["signed"],
        crc_ok=d["crc_ok"]) for d in _merged(msgs, schemas.MAVLINK_RX, schemas.MAVLINK_TX)]
    plan = None
    if schemas.ATTACH_PLAN in scan.attachments:
        try:
            plan = Plan.from_dict(json.loads(scan.attachments[schemas.ATTACH_PLAN]),
                                  f"{scan.path}:{schemas.ATTACH_PLAN}")
        except (ValueError, Exception) as exc:
            raise LogFormatError(f"{scan.path}: attachment {schemas.ATTACH_PLAN} is not a plan "
                                 f"({exc})") from None
    mission = scan.attachments.get(schemas.ATTACH_MISSION)
    return FlightLog(
        path=scan.path,
        frames=frames,
        setpoints=_setpoints([m.data for m in msgs.get(schemas.SETPOINT, [])]),
        states=_states([m.data for m in msgs.get(schemas.VEHICLE_STATE, [])]),
        plan=plan,
        mission_text=mission.decode("utf-8", "replace") if mission is not None else None,
        checks=[m.data for m in msgs.get(schemas.CHECKS, [])],
        logs=[m.data for m in msgs.get(schemas.LOG, [])],
        phases=[(d["t_mono_ns"], d["phase"], d.get("detail", ""))
                for d in (m.data for m in msgs.get(schemas.PHASE, []))],
        metadata=scan.metadata,
        attachments=scan.attachments,
        messages=msgs,
        truncated=not scan.footer,
        truncated_after_ns=None if scan.footer else scan.last_ns,
        chunks=scan.chunks,
    )


class LazyTopics(Mapping[str, list[LoggedMessage]]):
    """topic -> [LoggedMessage], each topic's JSON decoded (orjson) when first looked up.

    A message that is not JSON raises LogFormatError (one line) at that lookup."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._raw: dict[str, list[tuple[int, bytes]]] = {}
        self._binary: set[str] = set()
        self._decoded: dict[str, list[LoggedMessage]] = {}

    def rows(self, topic: str, is_json: bool) -> list[tuple[int, bytes]]:
        """The raw (log_time, data) rows of `topic`, to append to while reading."""
        rows = self._raw.get(topic)
        if rows is None:
            rows = self._raw[topic] = []
            if not is_json:
                self._binary.add(topic)
        return rows

    def __getitem__(self, topic: str) -> list[LoggedMessage]:
        done = self._decoded.get(topic)
        if done is not None:
            return done
        rows = self._raw[topic]
        with _decoding():
            done = self._decode(topic, rows)
        self._decoded[topic] = done
        rows.clear()
        return done

    def _decode(self, topic: str, rows: list[tuple[int, bytes]]) -> list[LoggedMessage]:
        if topic in self._binary:
            done = [LoggedMessage(t, {"_raw": d}) for t, d in rows]
        else:
            loads = orjson.loads
            try:
                done = [LoggedMessage(t, loads(d)) for t, d in rows]
            except orjson.JSONDecodeError as exc:
                raise LogFormatError(f"{self.path}: damaged MCAP file: a message on {topic} "
                                     f"is not JSON ({exc})") from None
        return done

    def __iter__(self) -> Iterator[str]:
        return iter(self._raw)

    def __len__(self) -> int:
        return len(self._raw)

    def __contains__(self, topic: object) -> bool:
        return topic in self._raw


_RECORD_HEAD = struct.Struct("<BQ")  # opcode, body length
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


def _chunk_blob(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed and CRC-checked by mcap."""
    stream, length = get_chunk_data_stream(chunk, validate_crc=True)
    return bytes(stream.read(length))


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


def _merged(msgs: Mapping[str, list[LoggedMessage]], *topics: str) -> list[dict[str, Any]]:
    rows = [m for t in topics for m in msgs.get(t, [])]
    rows.sort(key=lambda m: (m.data["t_mono_ns"], m.data["direction"], m.data["index"]))
    return [m.data for m in rows]


def _vec(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    if not rows:
        return np.zeros((0, 3))
    # numpy turns None (a non-finite value, logged as null) into nan with dtype float
    return np.array([r.get(key) or (0.0, 0.0, 0.0) for r in rows], float).reshape(-1, 3)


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
