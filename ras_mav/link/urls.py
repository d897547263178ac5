"""Connection URLs as PX4 users write them, turned into pymavlink's connection strings.

MAVSDK-style URLs (`udp://:14540`, `udpin://0.0.0.0:14540`, `udpout://host:14550`,
`tcp://host:5760`, `tcpin://:5760`, `serial:///dev/ttyUSB0:57600`) are accepted beside
pymavlink's own forms (`udpin:HOST:PORT`, `udpout:HOST:PORT`, `udp:`, `tcp:HOST:PORT`,
`tcpin:`, a serial device path `/dev/...` or `COMn`, optionally `,BAUD`). As in MAVSDK,
`udp://` listens (it is `udpin://`) and an empty host means every interface (0.0.0.0); a
serial URL without a baud rate means 57600. Anything else raises LinkError with one line.
"""

from __future__ import annotations

import re

from ras_mav.errors import LinkError

SERIAL_DEFAULT_BAUD = 57600

# MAVSDK scheme -> pymavlink prefix
_NET = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpout": "tcp",
        "tcpin": "tcpin"}
_PYMAVLINK_NET = ("udpin", "udpout", "udp", "tcp", "tcpin")
_FORMS = ("udp://:14540, udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT, "
          "serial:///dev/ttyUSB0:57600, or pymavlink's udpin:HOST:PORT, udpout:HOST:PORT, "
          "tcp:HOST:PORT, a serial device")
_HOST = re.compile(r"^[A-Za-z0-9_.\-]+$")  # a name or IPv4 (pymavlink has no IPv6)


def pymavlink_url(url: str) -> str:
    """The pymavlink connection string for `url` (either style); LinkError if malformed."""
    text = url.strip()
    if text != url or not text:
        raise LinkError(f"{url!r}: expected a connection URL ({_FORMS})")
    scheme, sep, rest = text.partition("://")
    if sep:
        scheme = scheme.lower()
        if scheme in _NET:
            host, port = _host_port(url, rest, empty_host_ok=scheme in ("udp", "udpin",
                                                                         "tcpin"))
            return f"{_NET[scheme]}:{host or '0.0.0.0'}:{port}"
        if scheme == "serial":
            return _serial(url, rest)
        raise LinkError(f"{url}: unknown scheme {scheme!r}; expected {_FORMS}")
    prefix, sep, rest = text.partition(":")
    if sep and prefix in _PYMAVLINK_NET:
        host, port = _host_port(url, rest, empty_host_ok=False)
        return f"{prefix}:{host}:{port}"
    if text.startswith("/dev/") or re.fullmatch(r"COM\d+(,\d+)?", text):
        device, _, baud = text.partition(",")
        if baud and not _baud_ok(baud):
            raise LinkError(f"{url}: baud rate {baud!r} is not a positive whole number")
        return text
    raise LinkError(f"{url}: expected a connection URL ({_FORMS})")


def _host_port(url: str, rest: str, empty_host_ok: bool) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep:
        raise LinkError(f"{url}: expected HOST:PORT (the port is missing)")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise LinkError(f"{url}: expected a port in 1-65535, found {port!r}")
    if not host and not empty_host_ok:
        raise LinkError(f"{url}: expected HOST:PORT (the host is missing)")
    if host and not _HOST.match(host):
        raise LinkError(f"{url}: {host!r} is not a host name or IP address")
    return host, int(port)


def _serial(url: str, rest: str) -> str:
    """serial:///dev/ttyUSB0[:BAUD] (or serial://COM3[:BAUD]) -> pymavlink's DEVICE,BAUD."""
    device, sep, baud = rest.rpartition(":")
    if not sep or not baud.isdigit():
        device, baud = rest, str(SERIAL_DEFAULT_BAUD)
    if not _baud_ok(baud):
        raise LinkError(f"{url}: baud rate {baud!r} is not a positive whole number")
    if not (device.startswith("/") and len(device) > 1) and not re.fullmatch(r"COM\d+", device):
        raise LinkError(f"{url}: expected serial:///dev/DEVICE[:BAUD] or serial://COMn[:BAUD]")
    return f"{device},{int(baud)}"


def _baud_ok(baud: str) -> bool:
    return baud.isdigit() and 0 < int(baud) <= 20_000_000
