"""Helpers for tests that fly the SITL with real clients over 127.0.0.1."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from pymavlink import mavutil

from .config import SitlConfig
from .ports import free_port
from .server import SitlServer


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (ports.py)."""
    return free_port(socket.SOCK_DGRAM)


@contextmanager
def sitl_with_gcs(**config: Any) -> Iterator[tuple[SitlServer, Any]]:
    """A running SITL that targets a fresh pymavlink ``udpin`` link; both closed on exit."""
    gcs_port = free_udp_port()
    cfg = SitlConfig(listen_port=0, targets=[("127.0.0.1", gcs_port)], **config)
    link = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190
    )
    srv = SitlServer(cfg)
    try:
        srv.start()
        if link.wait_heartbeat(timeout=5) is None:
            raise TimeoutError("no heartbeat from the SITL")
        yield srv, link
    finally:
        srv.stop()
        link.close()


def recv(
    link: Any, types: str | list[str], timeout_s: float, cond: Callable[[Any], bool] | None = None
) -> Any:
    """First message of the given type(s) satisfying cond, or None after timeout_s (wall)."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        msg = link.recv_match(type=types, blocking=True, timeout=min(left, 0.2))
        if msg is not None and (cond is None or cond(msg)):
            return msg


def drain(link: Any) -> None:
    """Drop queued messages, so a reply is not lost behind a full socket buffer."""
    for _ in range(100000):
        if link.recv_match(blocking=False) is None:
            return


def command(link: Any, cmd: int, *params: float, timeout_s: float = 3.0) -> Any:
    """Send COMMAND_LONG to sysid 1 / compid 1 and wait for its ACK (None on timeout)."""
    p = list(params) + [0.0] * (7 - len(params))
    drain(link)
    link.mav.command_long_send(1, 1, cmd, 0, *p)
    return recv(link, "COMMAND_ACK", timeout_s, lambda m: m.command == cmd)


# -- stepping a server in-process, without its loop (tests and tools/bench_sitl_step.py):
# the only door from outside sim/ to these internals. Each takes any SitlServer-like object,
# so a benchmark can drive an older revision's server with the same calls.
def physics_tick(srv: Any, send: bool = False) -> None:
    """One physics tick; with `send`, then the telemetry due at its time."""
    srv._physics_step()
    if send:
        srv._send_due()


def handle_received(srv: Any, handle: Callable[[bytes, tuple[str, int]], None] | None = None,
                    until: Callable[[], bool] | None = None) -> None:
    """Take the datagrams queued on the server's socket now (as its loop does on a wake)."""
    if until is None:
        srv._drain(handle) if handle is not None else srv._drain()
    else:
        srv._drain(handle, until)


def lockstep_handler(srv: Any) -> Callable[[bytes, tuple[str, int]], None]:
    """The lockstep loop's datagram handler (a lone grant at once, else the generic path)."""
    return srv.lockstep._datagram


def open_truth(srv: Any) -> None:
    """Open the truth CSV (and write its first row) as `start` does."""
    srv._open_truth()


def peers(srv: Any) -> list[tuple[str, int]]:
    """The addresses the server has learned (beyond its targets)."""
    return list(srv._peers)


def tick_functions(srv: Any) -> tuple[Callable[[], None], Callable[[], None]]:
    """The server's own physics-tick and send-due methods, for a timing loop to call."""
    return srv._physics_step, srv._send_due
