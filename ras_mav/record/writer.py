"""Recorder: one MCAP file per flight, written by its own thread behind a queue.

Why a thread: logging must never delay a setpoint. The caller's side of every method is a
`SimpleQueue.put` of plain values (no JSON, no I/O); the writer thread (record/drain.py)
encodes them (record/encode.py), writes them to the file (record/log_file.py) and hands
them to the sinks (record/sinks.py). It closes the current chunk and flushes it to the OS at
least every `flush_interval_s` (0.5 s by default), so a process killed at any moment loses
at most that much (the reader recovers every complete chunk).

A write error (disk full, I/O error, the file removed or replaced) never passes silently and
never stops the flight: the thread stops writing, keeps draining the queue (and feeding the
sinks), and `failure` / `last_complete_t_s` say what happened and up to when the file holds
every message. Sinks (`add_sink`, e.g. the live Foxglove view) get each message's topic,
schema and JSON bytes on the writer thread, after the file.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Any

from ras_mav.clock import WALL, Clock
from ras_mav.record import schemas
from ras_mav.record.drain import STOP, Drain
from ras_mav.record.encode import FrameLike
from ras_mav.record.log_file import LogFile
from ras_mav.record.sinks import Sink, Sinks


class Recorder:
    """Thread-safe, non-blocking MCAP recorder.

    Use as a context manager, or call `start()` and `close()`. After `close()` the file has
    its summary and footer; without it (a crash) every flushed chunk is still readable.
    """

    def __init__(self, path: str | Path, flush_interval_s: float = 0.5,
                 chunk_size: int = 512 * 1024, clock: Clock = WALL) -> None:
        self._path = Path(path)
        self.clock = clock  # the time base of every message (the flight's ground clock)
        self.flush_interval_s = flush_interval_s
        self._chunk_size = chunk_size
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._file: LogFile | None = None  # opened by start(), then the writer thread's
        self._thread: threading.Thread | None = None
        self._closed = False
        unix_ns = time.time_ns() if clock is WALL else int(round(clock.unix_s() * 1e9))
        self.wall_minus_mono_ns = unix_ns - clock.monotonic_ns()
        self.start_mono_ns = clock.monotonic_ns()
        self.vehicle_sysid: int | None = None  # once locked: /vehicle/fix from it alone
        self._sinks = Sinks()

    # -- what the file holds (read on any thread) ---------------------------------------
    @property
    def path(self) -> Path:
        """Where the file is now (it moves with `rename`)."""
        return self._path if self._file is None else self._file.path

    @property
    def ok(self) -> bool:
        """The file holds every message logged so far (or will, once flushed)."""
        return self.failure is None

    @property
    def failure(self) -> str | None:
        """One line: why the file is incomplete (None: it is not)."""
        return None if self._file is None else self._file.failure

    @property
    def error(self) -> BaseException | None:
        """The write error behind `failure`."""
        return None if self._file is None else self._file.error

    @property
    def messages_written(self) -> int:
        return 0 if self._file is None else self._file.messages_written

    @property
    def last_complete_t_s(self) -> float:
        """Seconds after start() of the newest message in the last chunk that reached the
        file intact (everything before it is in the file)."""
        complete_ns = self.start_mono_ns if self._file is None else self._file.complete_ns
        return (complete_ns - self.start_mono_ns) / 1e9

    @property
    def last_complete_stream_t_s(self) -> float | None:
        """The same in setpoint-stream time (None before the stream reached the file)."""
        return None if self._file is None else self._file.last_complete_stream_t_s

    @property
    def sink_errors(self) -> list[str]:
        """One line per sink dropped after it failed."""
        return self._sinks.errors

    def add_sink(self, sink: Sink) -> None:
        """Also hand every message to `sink` (before start(), to get all of them)."""
        self._sinks.add(sink)

    # -- caller side: each is one queue put -------------------------------------------
    def start(self) -> Recorder:
        self._file = LogFile(self._path, self._chunk_size, self.start_mono_ns)
        drain = Drain(self._q, self._file, self._sinks, self.wall_minus_mono_ns,
                      self.flush_interval_s, lambda: self.vehicle_sysid)
        self._thread = threading.Thread(target=drain.run, name="ras-mav-recorder",
                                        daemon=True)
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
        self._q.put(STOP)
        self._thread.join(timeout_s)

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _put(self, item: tuple[Any, ...]) -> None:
        if not self._closed:
            self._q.put(item)
