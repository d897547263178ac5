"""LiveView: a flight's log topics served live over the Foxglove WebSocket protocol.

A Recorder sink (`Recorder.add_sink`): it is called on the recorder's writer thread with the
JSON bytes the log gets, so the executive and the setpoint loop do no extra work, and the
live channels carry exactly the log's topics and schemas. The server is Foxglove's official
SDK (`foxglove-sdk`, the optional extra `ras-mav[live]`) on its own context, so it sees only
this flight. Topics that are published once (the plan, the field, the world transform) are
sent again to each new subscriber, so a viewer that connects mid-flight still shows them.
"""

from __future__ import annotations

import threading
from typing import Any

from ras_mav.errors import UsageError
from ras_mav.record import schemas

LATCHED = (schemas.PLAN_PATH, schemas.PLAN_TRAJECTORY, schemas.FIELD, schemas.CHECKS)


def _sdk() -> Any:
    try:
        import foxglove
    except ImportError:
        raise UsageError("--foxglove", "the foxglove-sdk package (pip install 'ras-mav[live]')",
                         "it is not installed") from None
    return foxglove


class LiveView:
    """A Foxglove WebSocket server at host:port (port 0: any free port, see `.port`)."""

    def __init__(self, port: int = 8765, host: str = "127.0.0.1") -> None:
        fox = _sdk()
        self._fox = fox
        self._ctx = fox.Context()
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._lock = threading.Lock()
        self.published = 0
        try:
            self._server = fox.start_server(name="ras-mav", host=host, port=port,
                                            context=self._ctx,
                                            server_listener=_resend_listener(fox, self))
        except Exception as exc:  # noqa: BLE001 - the SDK reports bind errors as its own type
            raise UsageError("--foxglove", "a free TCP port for the live view",
                             f"{host}:{port} ({exc})") from None
        self.host = host
        self.port = int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def publish(self, topic: str, schema_name: str, data: bytes, log_time_ns: int) -> None:
        """Sink side (Recorder writer thread): forward one JSON message."""
        with self._lock:
            ch = self._channels.get(topic)
            if ch is None:
                schema = self._fox.Schema(name=schema_name, encoding="jsonschema",
                                          data=schemas.schema_bytes(schema_name))
                ch = self._channels[topic] = self._fox.Channel(
                    topic, schema=schema, message_encoding="json", context=self._ctx)
            if topic in LATCHED or (topic == schemas.TF and b'"base_link"' not in data):
                self._latched[topic if topic != schemas.TF else "/tf#world"] = (data, log_time_ns)
        ch.log(data, log_time=log_time_ns)
        self.published += 1

    def resend(self, topic: str) -> None:
        """A client subscribed to `topic`: send its one-off message again."""
        with self._lock:
            ch = self._channels.get(topic)
            key = "/tf#world" if topic == schemas.TF else topic
            held = self._latched.get(key)
        if ch is not None and held is not None:
            ch.log(held[0], log_time=held[1])

    def close(self) -> None:
        self._server.stop()


def _resend_listener(fox: Any, view: LiveView) -> Any:
    """A foxglove.ServerListener that re-sends the one-off messages to a new subscriber
    (its other callbacks keep the SDK's defaults)."""

    class Resend(fox.ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            view.resend(channel.topic)

    return Resend()
