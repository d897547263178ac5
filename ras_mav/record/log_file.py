"""LogFile: the MCAP file being written, and an honest account of what reached it.

A write error (disk full, I/O error, the file removed or replaced) never passes silently:
the first one is kept in `failure` (one line) and `error`, and from then on nothing more is
written; `complete_ns` / `last_complete_stream_t_s` say up to when the file holds every
message (the newest message of the last chunk that reached the file intact). Runs on the
recorder's writer thread only.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from ras_mav import __version__, fileio
from ras_mav.record import schemas


class _Removed(Exception):
    """The log file is no longer the file at its path."""


def failure_reason(exc: BaseException) -> str:
    """One line for a write error: the OS's words and the errno name."""
    if isinstance(exc, _Removed):
        return "the log file was removed or replaced while writing"
    if isinstance(exc, OSError) and exc.errno is not None:
        return f"{exc.strerror or exc} ({errno.errorcode.get(exc.errno, exc.errno)})"
    return f"{type(exc).__name__}: {exc}"


class Channels:
    """Topic -> MCAP channel id, registering each JSON schema and channel on first use."""

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}

    def id(self, topic: str, schema_name: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._schemas[schema_name] = self._writer.register_schema(
                    schema_name, "jsonschema", schemas.schema_bytes(schema_name))
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        return cid


class LogFile:
    """An open MCAP file (zstd chunks of at most `chunk_size` bytes) at `path`."""

    def __init__(self, path: Path, chunk_size: int, start_mono_ns: int) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._fh: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed by close()
        self._writer = Writer(self._fh, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"ras-mav {__version__}")
        self._channels = Channels(self._writer)
        self.error: BaseException | None = None  # set if writing the file failed
        self.failure: str | None = None  # one line: why the file is incomplete
        self.messages_written = 0
        self._pending_max_ns = self.complete_ns = start_mono_ns
        self._pending_stream_t_s: float | None = None
        self.last_complete_stream_t_s: float | None = None  # setpoint-stream time, ditto

    def write(self, topic: str, schema_name: str, data: dict[str, Any], blob: bytes,
              t_mono_ns: int, log_time_ns: int) -> None:
        """Add one message (its JSON `blob`; `data` tells the setpoint-stream time)."""
        if self.failure is not None:
            return
        try:
            self._writer.add_message(self._channels.id(topic, schema_name),
                                     log_time=log_time_ns, data=blob, publish_time=log_time_ns)
            self.messages_written += 1
            self._pending_max_ns = max(self._pending_max_ns, t_mono_ns)
            if topic == schemas.SETPOINT and data.get("phase") == "stream":
                self._pending_stream_t_s = float(data["t_s"])
        except Exception as exc:  # noqa: BLE001 - any write failure is reported
            self.fail(exc)

    def attach(self, name: str, data: bytes, media_type: str, wall_ns: int) -> None:
        self.guarded(lambda: self._writer.add_attachment(
            create_time=wall_ns, log_time=wall_ns, name=name, media_type=media_type, data=data))

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self.guarded(lambda: self._writer.add_metadata(name, data))

    def rename(self, path: Path) -> None:
        """Move the file to `path` between two writes (so the removed-file check follows
        it); refuses a target that is not a regular file."""
        def move() -> None:
            fileio.promote(self.path, path, "--log")
            self.path = path

        self.guarded(move)

    def flush(self) -> None:
        """Close the current chunk and hand it to the OS."""
        def step() -> None:
            self._writer.flush()
            self._check_file()
            self._complete()

        self.guarded(step)

    def close(self) -> None:
        """Write the summary and footer and close the file."""
        def step() -> None:
            self._writer.finish()
            self._fh.flush()
            self._check_file()
            self._complete()

        self.guarded(step)
        try:
            self._fh.close()
        except Exception as exc:  # noqa: BLE001 - the buffer could not reach the file
            if self.failure is None:
                self.fail(exc)

    def guarded(self, step: Callable[[], object]) -> None:
        """Run one file step unless writing already failed; a failure is recorded."""
        if self.failure is not None:
            return
        try:
            step()
        except Exception as exc:  # noqa: BLE001 - disk full, I/O error, file removed...
            self.fail(exc)

    def fail(self, exc: BaseException) -> None:
        self.error = exc
        self.failure = failure_reason(exc)

    def _complete(self) -> None:
        self.complete_ns = self._pending_max_ns
        self.last_complete_stream_t_s = self._pending_stream_t_s

    def _check_file(self) -> None:
        """A removed or replaced file takes writes without error: compare inodes."""
        try:
            same = os.stat(self.path).st_ino == os.fstat(self._fh.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            raise _Removed()
