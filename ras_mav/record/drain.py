"""Drain: the recorder's writer thread, from its queue to the file and the sinks.

Encoding, chunking, compression and writes all happen here, never on the caller's thread.
The queue is taken in batches (BATCH_WALL_S apart). The current chunk is closed and flushed
to the OS at least every `flush_interval_s` while messages arrive, so a process killed at
any moment loses at most that much. A failure in any item is recorded in the LogFile and
never ends the thread: it keeps draining the queue and feeding the sinks until STOP.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterable
from typing import Any

from ras_mav.record import schemas
from ras_mav.record.encode import TopicMessage, frame_messages, log_message, to_json, topic_messages
from ras_mav.record.log_file import LogFile
from ras_mav.record.sinks import Sinks

STOP = object()  # the last item: write the summary and footer, close the file
# The queue is drained in batches: after a batch the thread sleeps BATCH_WALL_S, so a busy
# flight wakes it about 100 times a second instead of once per message (a lockstep flight
# woke it ~7,000 times, each wake-up a context switch and a fight for the GIL with the
# flight's threads: offering the GIL back every few items within a batch cost more than it
# gave). A live view sees messages at most BATCH_WALL_S later.
BATCH_WALL_S = 0.01


class Drain:
    """Takes the queued items (tuples of plain values, by kind) and writes them."""

    def __init__(self, items: queue.SimpleQueue[Any], file: LogFile, sinks: Sinks,
                 wall_minus_mono_ns: int, flush_interval_s: float,
                 vehicle_sysid: Callable[[], int | None]) -> None:
        self._items, self._file, self._sinks = items, file, sinks
        self._wall_minus_mono_ns = wall_minus_mono_ns
        self._flush_interval_s = flush_interval_s
        self._vehicle_sysid = vehicle_sysid  # read per frame: /vehicle/fix from it alone

    def run(self) -> None:
        file = self._file
        pending = False
        next_flush = time.monotonic() + self._flush_interval_s
        while True:
            try:
                item = self._items.get(timeout=max(0.0, next_flush - time.monotonic()))
            except queue.Empty:
                item = None
            handled = False
            while item is not None and item is not STOP:  # the batch: all queued now
                self._guarded(item)
                pending = handled = True
                try:
                    item = self._items.get_nowait()
                except queue.Empty:
                    item = None
            if item is STOP:
                break
            if pending and time.monotonic() >= next_flush:
                file.flush()
                pending = False
            if time.monotonic() >= next_flush:
                next_flush = time.monotonic() + self._flush_interval_s
            if handled:
                time.sleep(BATCH_WALL_S)  # let the next batch gather: one wake-up per batch
        file.close()

    def _guarded(self, item: tuple[Any, ...]) -> None:
        try:
            self._handle(item)
        except Exception as exc:  # noqa: BLE001 - reported, never a dead thread
            if self._file.failure is None:
                self._file.fail(exc)

    def _handle(self, item: tuple[Any, ...]) -> None:
        kind, wall = item[0], self._wall_minus_mono_ns
        if kind == "msg":
            _, topic, data, t = item
            self._write(topic_messages(topic, data, t))
        elif kind == "frame":
            self._write(frame_messages(item[1], wall, self._vehicle_sysid()))
        elif kind == "log":
            _, text, level, name, t = item
            self._write([log_message(text, level, name, t, wall)])
        elif kind == "attach":
            _, name, data, media_type, t = item
            self._file.attach(name, data, media_type, t + wall)
        elif kind == "meta":
            self._file.metadata(item[1], item[2])
        elif kind == "rename":
            self._file.rename(item[1])

    def _write(self, messages: Iterable[TopicMessage]) -> None:
        for topic, data, t_mono_ns in messages:
            blob = to_json(data)
            log_time_ns = t_mono_ns + self._wall_minus_mono_ns
            name = schemas.schema_name(topic)
            self._file.write(topic, name, data, blob, t_mono_ns, log_time_ns)
            self._sinks.publish(topic, name, blob, log_time_ns)
