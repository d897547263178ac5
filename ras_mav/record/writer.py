"""Recorder: one MCAP file per flight, written by its own thread behind a queue.

Why a thread: logging must never delay a setpoint. The caller's side of every method is a
`SimpleQueue.put` of plain values (no JSON, no I/O); encoding, chunking, compression and
writes happen on the writer thread. The thread closes the current chunk and flushes it to
the OS at least every `flush_interval_s` (0.5 s by default), so a process killed at any
moment loses at most that much (the reader recovers every complete chunk).

A write error (disk full, I/O error, the file removed or replaced) never passes silently and
never stops the flight: the thread stops writing, keeps draining the queue (and feeding the
sinks), and `failure` / `last_complete_t_s` say what happened and up to when the file holds
every message. Sinks (`add_sink`, e.g. the live Foxglove view) get each message's topic,
schema and JSON bytes on the writer thread, after the file.
"""

from __future__ import annotations

import base64
import errno
import json
import math
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any, Protocol

from mcap.writer import CompressionType, Writer

from ras_mav import __version__, fileio
from ras_mav.clock import WALL, Clock
from ras_mav.record import schemas

_STOP = object()


class FrameLike(Protocol):
    """What the recorder needs of a MAVLink frame (link.transport.MavFrame has it)."""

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


class Sink(Protocol):
    """A second consumer of the log's messages (called on the writer thread)."""

    def publish(self, topic: str, schema_name: str, data: bytes, log_time_ns: int) -> None: ...


class _Removed(Exception):
    """The log file is no longer the file at its path."""


def failure_reason(exc: BaseException) -> str:
    """One line for a write error: the OS's words and the errno name."""
    if isinstance(exc, _Removed):
        return "the log file was removed or replaced while writing"
    if isinstance(exc, OSError) and exc.errno is not None:
        return f"{exc.strerror or exc} ({errno.errorcode.get(exc.errno, exc.errno)})"
    return f"{type(exc).__name__}: {exc}"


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


class Recorder:
    """Thread-safe, non-blocking MCAP recorder.

    Use as a context manager, or call `start()` and `close()`. After `close()` the file has
    its summary and footer; without it (a crash) every flushed chunk is still readable.
    """

    def __init__(self, path: str | Path, flush_interval_s: float = 0.5,
                 chunk_size: int = 512 * 1024, clock: Clock = WALL) -> None:
        self.path = Path(path)
        self.clock = clock  # the time base of every message (the flight's ground clock)
        self.flush_interval_s = flush_interval_s
        self._chunk_size = chunk_size
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.error: BaseException | None = None  # set if writing the file failed
        self.failure: str | None = None  # one line: why the file is incomplete
        unix_ns = time.time_ns() if clock is WALL else int(round(clock.unix_s() * 1e9))
        self.wall_minus_mono_ns = unix_ns - clock.monotonic_ns()
        self.start_mono_ns = clock.monotonic_ns()
        self.messages_written = 0
        self.vehicle_sysid: int | None = None  # once locked: /vehicle/fix from it alone
        self._sinks: list[Sink] = []
        self.sink_errors: list[str] = []
        self._pending_max_ns = self._complete_ns = self.start_mono_ns
        self._pending_stream_t_s: float | None = None
        self.last_complete_stream_t_s: float | None = None  # setpoint-stream time, ditto

    @property
    def ok(self) -> bool:
        """The file holds every message logged so far (or will, once flushed)."""
        return self.failure is None

    @property
    def last_complete_t_s(self) -> float:
        """Seconds after start() of the newest message in the last chunk that reached the
        file intact (everything before it is in the file)."""
        return (self._complete_ns - self.start_mono_ns) / 1e9

    def add_sink(self, sink: Sink) -> None:
        """Also hand every message to `sink` (before start(), to get all of them)."""
        self._sinks.append(sink)

    # -- caller side: each is one queue put -------------------------------------------
    def start(self) -> Recorder:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "wb")  # noqa: SIM115 - owned and closed by the writer thread
        writer = Writer(fh, chunk_size=self._chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"ras-mav {__version__}")
        self._thread = threading.Thread(target=self._run, args=(writer, fh),
                                        name="ras-mav-recorder", daemon=True)
        self._thread.start()
        self.metadata("clock", {"wall_minus_mono_ns": str(self.wall_minus_mono_ns)})
        return self

    def message(self, topic: str, data: dict[str, Any], t_mono_ns: int | None = None) -> None:
        """Log a JSON message on `topic` at `t_mono_ns` (now if None)."""
        t = self.clock.monotonic_ns() if t_mono_ns is None else t_mono_ns
        self._put(("msg", topic, data, t))

    def frame(self, frame: FrameLike) -> None:
        """Log one MAVLink frame: raw on /mavlink/<dir>, decoded on /mavlink/<dir>/<NAME>."""
        self._put(("frame", frame))

    def log(self, text: str, level: int = schemas.INFO, name: str = "ras-mav",
            t_mono_ns: int | None = None) -> None:
        t = self.clock.monotonic_ns() if t_mono_ns is None else t_mono_ns
        self._put(("log", text, level, name, t))

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        self._put(("attach", name, bytes(data), media_type, self.clock.monotonic_ns()))

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._put(("meta", name, {str(k): str(v) for k, v in data.items()}))

    def rename(self, path: str | Path) -> None:
        """Move the file being written to `path`, on the writer thread between two writes
        (so the removed-file check follows it): `fly` writes to a temporary name and
        renames it over the user's log once the vehicle has answered."""
        self._put(("rename", Path(path)))

    def close(self, timeout_s: float = 10.0) -> None:
        """Drain the queue, write the summary and footer, close the file."""
        if self._closed or self._thread is None:
            return
        self._closed = True
        self._q.put(_STOP)
        self._thread.join(timeout_s)

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _put(self, item: tuple[Any, ...]) -> None:
        if not self._closed:
            self._q.put(item)

    # -- writer thread ------------------------------------------------------------------
    def _run(self, writer: Writer, fh: Any) -> None:
        channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        pending = False
        next_flush = time.monotonic() + self.flush_interval_s

        def channel(topic: str, name: str) -> int:
            cid = channels.get(topic)
            if cid is None:
                sid = schema_ids.get(name)
                if sid is None:
                    sid = schema_ids[name] = writer.register_schema(name, "jsonschema",
                                                                   schemas.schema_bytes(name))
                cid = channels[topic] = writer.register_channel(topic, "json", sid)
            return cid

        def write(topic: str, data: dict[str, Any], t_mono_ns: int) -> None:
            blob = json.dumps(jsonable(data), separators=(",", ":"), allow_nan=False).encode()
            t = t_mono_ns + self.wall_minus_mono_ns
            name = schemas.schema_name(topic)
            if self.failure is None:
                try:
                    writer.add_message(channel(topic, name), log_time=t, data=blob,
                                       publish_time=t)
                    self.messages_written += 1
                    self._pending_max_ns = max(self._pending_max_ns, t_mono_ns)
                    if topic == schemas.SETPOINT and data.get("phase") == "stream":
                        self._pending_stream_t_s = float(data["t_s"])
                except Exception as exc:  # noqa: BLE001 - any write failure is reported
                    self._fail(exc)
            self._publish(topic, name, blob, t)

        while True:
            try:
                item = self._q.get(timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            if item is not None:
                try:
                    self._handle(item, write, writer)
                except Exception as exc:  # noqa: BLE001 - reported, never a dead thread
                    if self.failure is None:
                        self._fail(exc)
                pending = True
            if pending and time.monotonic() >= next_flush:
                self._guarded(lambda: self._flush(writer, fh))
                pending = False
            if time.monotonic() >= next_flush:
                next_flush = time.monotonic() + self.flush_interval_s
        self._guarded(lambda: self._finish(writer, fh))
        try:
            fh.close()
        except Exception as exc:  # noqa: BLE001 - the buffer could not reach the file
            if self.failure is None:
                self._fail(exc)

    def _guarded(self, step: Any) -> None:
        """Run one file step unless writing already failed; a failure is recorded."""
        if self.failure is not None:
            return
        try:
            step()
        except Exception as exc:  # noqa: BLE001 - disk full, I/O error, file removed...
            self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        self.error = exc
        self.failure = failure_reason(exc)

    def _flush(self, writer: Writer, fh: Any) -> None:
        writer.flush()
        self._check_file(fh)
        self._complete()

    def _finish(self, writer: Writer, fh: Any) -> None:
        writer.finish()
        fh.flush()
        self._check_file(fh)
        self._complete()

    def _complete(self) -> None:
        self._complete_ns = self._pending_max_ns
        self.last_complete_stream_t_s = self._pending_stream_t_s

    def _rename(self, path: Path) -> None:
        fileio.promote(self.path, path, "--log")  # refuses a target that is not a regular file
        self.path = path

    def _check_file(self, fh: Any) -> None:
        """A removed or replaced file takes writes without error: compare inodes."""
        try:
            same = os.stat(self.path).st_ino == os.fstat(fh.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            raise _Removed()

    def _publish(self, topic: str, name: str, blob: bytes, log_time_ns: int) -> None:
        for sink in list(self._sinks):
            try:
                sink.publish(topic, name, blob, log_time_ns)
            except Exception as exc:  # noqa: BLE001 - a viewer's failure never stops the log
                self._sinks.remove(sink)
                self.sink_errors.append(f"{type(sink).__name__}: {failure_reason(exc)}")

    def _handle(self, item: tuple[Any, ...], write: Any, writer: Writer) -> None:
        kind = item[0]
        if kind == "msg":
            _, topic, data, t = item
            if topic == schemas.FIELD:
                data = schemas.scene_update(data)
            write(topic, data, t)
            if topic == schemas.VEHICLE_POSE:
                write(schemas.TF, schemas.body_transform(data), t)
        elif kind == "frame":
            f = item[1]
            write(schemas.MAVLINK_RX if f.direction == "rx" else schemas.MAVLINK_TX, {
                "index": f.index, "t_mono_ns": f.t_mono_ns, "direction": f.direction,
                "raw_b64": base64.b64encode(f.raw).decode(), "len": len(f.raw),
                "sysid": f.sysid, "compid": f.compid, "seq": f.seq, "msgid": f.msgid,
                "name": f.name, "signed": f.signed, "crc_ok": f.crc_ok}, f.t_mono_ns)
            fields = f.fields()
            if fields is not None:
                write(schemas.decoded_topic(f.direction, f.name),
                      {"index": f.index, "t_mono_ns": f.t_mono_ns, "seq": f.seq, **fields},
                      f.t_mono_ns)
                if f.name == "GLOBAL_POSITION_INT" and f.direction == "rx" and \
                        self.vehicle_sysid in (None, f.sysid):
                    fix = schemas.location_fix(fields, f.t_mono_ns + self.wall_minus_mono_ns)
                    write(schemas.VEHICLE_FIX, fix, f.t_mono_ns)
        elif kind == "log":
            _, text, level, name, t = item
            write(schemas.LOG, {"timestamp": schemas.stamp(t + self.wall_minus_mono_ns),
                                "level": level, "message": text, "name": name, "file": "",
                                "line": 0}, t)
        elif kind == "attach":
            _, name, data, media_type, t = item
            wall = t + self.wall_minus_mono_ns
            self._guarded(lambda: writer.add_attachment(
                create_time=wall, log_time=wall, name=name, media_type=media_type, data=data))
        elif kind == "meta":
            self._guarded(lambda: writer.add_metadata(item[1], item[2]))
        elif kind == "rename":
            self._guarded(lambda: self._rename(item[1]))
