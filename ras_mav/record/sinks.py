"""Sinks: second consumers of the log's messages (e.g. the live Foxglove view).

Called on the recorder's writer thread, after the file; they get every message even after
the file failed. A sink that raises is dropped and its error kept: a viewer's failure never
stops the log.
"""

from __future__ import annotations

from typing import Protocol

from ras_mav.record.log_file import failure_reason


class Sink(Protocol):
    """A second consumer of the log's messages (called on the writer thread)."""

    def publish(self, topic: str, schema_name: str, data: bytes, log_time_ns: int) -> None: ...


class Sinks:
    """The recorder's sinks, and the one-line errors of those that failed."""

    def __init__(self) -> None:
        self._sinks: list[Sink] = []
        self.errors: list[str] = []

    def add(self, sink: Sink) -> None:
        self._sinks.append(sink)

    def publish(self, topic: str, schema_name: str, blob: bytes, log_time_ns: int) -> None:
        for sink in list(self._sinks):
            try:
                sink.publish(topic, schema_name, blob, log_time_ns)
            except Exception as exc:  # noqa: BLE001 - a viewer's failure never stops the log
                self._sinks.remove(sink)
                self.errors.append(f"{type(sink).__name__}: {failure_reason(exc)}")
