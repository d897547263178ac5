"""Free ports on 127.0.0.1 for a process that is told the port before it binds it.

A port the system picks (bind to port 0) comes from its ephemeral range, where it hands out
ports to every other socket bound to 0 meanwhile (a SITL's own, a client's): one picked that
way and bound later by someone else was seen taken in between ("Address already in use").
So the port is taken below the ephemeral range, where nobody is given one unasked: the next
free one from a start that depends on the process id and advances per call (never twice the
same port in a row). Where the range leaves no room below it, the system picks as before.
"""

from __future__ import annotations

import itertools
import os
import socket

LOWEST_PORT = 20000  # below: well-known and registered services' habits
_calls = itertools.count()


def ephemeral_low(path: str = "/proc/sys/net/ipv4/ip_local_port_range") -> int:
    """The lowest port of the system's ephemeral range (Linux; 32768 elsewhere)."""
    try:
        with open(path) as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_port(kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A port of `kind` (UDP or TCP) on `host` that was free a moment ago."""
    top = ephemeral_low()
    span = top - LOWEST_PORT
    if span >= 100:
        start = (os.getpid() * 7919 + next(_calls) * 613) % span
        for k in range(span):
            port = LOWEST_PORT + (start + k) % span
            with socket.socket(socket.AF_INET, kind) as s:
                try:
                    s.bind((host, port))
                except OSError:
                    continue
                return port
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
