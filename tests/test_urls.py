"""Connection URLs: MAVSDK-style and pymavlink forms map to pymavlink's connection strings;
malformed ones raise LinkError with one line."""

from __future__ import annotations

import pytest

from ras_mav.errors import LinkError
from ras_mav.link.urls import pymavlink_url

GOOD = [
    ("udp://:14540", "udpin:0.0.0.0:14540"),  # MAVSDK: udp:// listens, empty host = any
    ("udp://127.0.0.1:14540", "udpin:127.0.0.1:14540"),
    ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
    ("udpin://:14540", "udpin:0.0.0.0:14540"),
    ("udpout://host.example:14550", "udpout:host.example:14550"),
    ("UDPOUT://10.0.0.2:14550", "udpout:10.0.0.2:14550"),
    ("tcp://localhost:5760", "tcp:localhost:5760"),
    ("tcpout://192.168.1.5:5760", "tcp:192.168.1.5:5760"),
    ("tcpin://:5760", "tcpin:0.0.0.0:5760"),
    ("serial:///dev/ttyUSB0:57600", "/dev/ttyUSB0,57600"),
    ("serial:///dev/ttyACM0", "/dev/ttyACM0,57600"),  # MAVSDK's default baud
    ("serial://COM3:115200", "COM3,115200"),
    # pymavlink's own forms pass through
    ("udpin:127.0.0.1:14540", "udpin:127.0.0.1:14540"),
    ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14550"),
    ("udp:127.0.0.1:14550", "udp:127.0.0.1:14550"),
    ("tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760"),
    ("tcpin:0.0.0.0:5760", "tcpin:0.0.0.0:5760"),
    ("/dev/ttyUSB0", "/dev/ttyUSB0"),
    ("/dev/ttyUSB0,921600", "/dev/ttyUSB0,921600"),
    ("COM4", "COM4"),
]

BAD = [
    ("", "expected a connection URL"),
    (" udp://:14540", "expected a connection URL"),
    ("http://127.0.0.1:14540", "unknown scheme 'http'"),
    ("udp://127.0.0.1", "the port is missing"),
    ("udp://:0", "a port in 1-65535"),
    ("udp://:99999", "a port in 1-65535"),
    ("udpout://:14550", "the host is missing"),
    ("tcp://:5760", "the host is missing"),
    ("tcp://bad host:5760", "is not a host name"),
    ("udp://[::1]:14540", "is not a host name"),  # pymavlink's UDP has no IPv6
    ("udpin:127.0.0.1", "the port is missing"),
    ("udpin:127.0.0.1:port", "a port in 1-65535"),
    ("serial://:57600", "expected serial:///dev/DEVICE"),
    ("serial:///dev/ttyUSB0:0", "baud rate '0'"),
    ("/dev/ttyUSB0,fast", "baud rate 'fast'"),
    ("127.0.0.1:14540", "expected a connection URL"),
]


@pytest.mark.parametrize("url,expected", GOOD)
def test_url_forms(url, expected):
    assert pymavlink_url(url) == expected


@pytest.mark.parametrize("url,words", BAD)
def test_malformed_urls_get_one_line(url, words):
    with pytest.raises(LinkError) as err:
        pymavlink_url(url)
    text = str(err.value)
    assert words in text and "\n" not in text, text


@pytest.mark.parametrize("args,words", [
    (("--planner", "nope"), "--planner"),
    (("--start", "1,0"), "--start"),
    (("--param", "nokeyvalue"), "--param"),
    (("--connect", "udp://:0"), "a port in 1-65535"),
])
def test_fly_planning_options_and_urls_bad_input(args, words, tmp_path):
    from conftest import MISSIONS, run_cli

    log = tmp_path / "f.mcap"
    r = run_cli("fly", str(MISSIONS / "paper-framed.toml"), *args, "--log", str(log),
                timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], r.stderr
