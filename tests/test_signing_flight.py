"""Signing end to end: a signed flight works; unsigned, wrong-key and replayed frames do not.

Real processes on 127.0.0.1: `python -m sim` with a key file, `ras-mav fly --connect` with
the same key, and an injector (pymavlink) that keeps trying to disarm, re-mode and move the
vehicle throughout the flight, unsigned and signed with another key.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from conftest import MISSIONS, run_cli
from pymavlink.dialects.v20 import common as mav2

from ras_mav.link.signing import enable_signing
from ras_mav.record.reader import open_flight
from sim.testing import free_udp_port


def _key_file(path, key: bytes):
    path.write_text(key.hex())
    os.chmod(path, 0o600)
    return path


def _hostile_frames(rng: np.random.Generator) -> list[bytes]:
    """Disarm, LAND mode and a setpoint far away: unsigned and signed with the wrong key."""
    out = []
    for key in (None, bytes(rng.integers(0, 256, 32, dtype=np.uint8))):
        mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
        if key is not None:
            enable_signing(mav, key)
        msgs = [
            mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),
            mav.command_long_encode(1, 1, 176, 0, 1, 4, 6, 0, 0, 0, 0),
            mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0DC7, 0, 0, 0,
                                                     -1.0, -1.0, 0, 0, 0, 0, 0, 0),
        ]
        out += [bytes(m.pack(mav)) for m in msgs]
    return out


def test_signed_flight_rejects_unsigned_wrong_key_and_replayed_frames(tmp_path):
    key = bytes(range(7, 39))
    key_file = _key_file(tmp_path / "key.hex", key)
    mission = MISSIONS / "paper-framed.toml"
    gcs = free_udp_port()
    sitl = subprocess.Popen(
        [sys.executable, "-m", "sim", "--signing-key-file", str(key_file), "--listen", "0",
         "--target", f"127.0.0.1:{gcs}", "--speed", "10", "--start", "0.5,0.5,0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    stop = threading.Event()
    try:
        ready = sitl.stdout.readline()
        port = int(re.search(r"listen=127\.0\.0\.1:(\d+)", ready).group(1))
        assert "signing=on" in ready
        hostile = _hostile_frames(np.random.default_rng(3))
        sent = [0]

        def inject() -> None:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                while not stop.is_set():
                    for f in hostile:
                        s.sendto(f, ("127.0.0.1", port))
                        sent[0] += 1
                    time.sleep(0.02)

        injector = threading.Thread(target=inject, daemon=True)
        injector.start()
        log = tmp_path / "flight.mcap"
        r = run_cli("fly", str(mission), "--connect", f"udpin:127.0.0.1:{gcs}", "--speed", "10",
                    "--signing-key-file", str(key_file), "--log", str(log), timeout=120)
        stop.set()
        injector.join(2)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "flown verdict: SATISFIED" in r.stdout
        assert sent[0] > 300

        flight = open_flight(log)
        tx = [f for f in flight.frames if f.direction == "tx"]
        rx = [f for f in flight.frames if f.direction == "rx" and f.msgid >= 0]
        assert tx and all(f.signed for f in tx)
        assert rx and all(f.signed for f in rx)
        assert flight.metadata["signing"]["enabled"] == "true"
        assert flight.metadata["signing"]["key_id"]
        # Replay: the ground's own signed ARM command, captured in the log, sent again.
        arm = [f.raw for f in tx if f.name == "COMMAND_LONG"]
        assert arm
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for raw in arm:
                s.sendto(raw, ("127.0.0.1", port))
        time.sleep(0.5)
    finally:
        stop.set()
        os.killpg(sitl.pid, signal.SIGTERM)
        out, err = sitl.communicate(timeout=10)
    counters = dict(re.findall(r"(\w+)=(\d+)", out.strip().splitlines()[-1]))
    assert int(counters.get("unsigned_rejected", 0)) > 100
    assert int(counters.get("bad_signature", 0)) > 100
    assert int(counters.get("replay", 0)) >= len(arm)
    # The vehicle was never disarmed, re-moded or moved by the injector: one arming, the
    # ground's own mode sequence, landing, then one disarm (the hostile frames ask for LAND
    # and disarm from the start, so an accepted one would show before the offboard phase).
    events = [ln.split("s ", 1)[1] for ln in out.splitlines() if ln.startswith("sitl: t=")]
    assert events.count("armed") == 1
    landed_at = events.index("landed")
    disarms = [i for i, e in enumerate(events) if e.startswith("disarmed")]
    assert len(disarms) == 1 and disarms[0] > landed_at
    modes = [e for e in events if e.startswith("mode ")]
    assert "mode OFFBOARD" in modes and modes.index("mode OFFBOARD") < modes.index("mode LAND")
    # The key never appears in any output or the log.
    for text in (r.stdout, r.stderr, out, err):
        assert key.hex() not in text
    assert key not in log.read_bytes() and key.hex().encode() not in log.read_bytes()


def test_signing_key_file_must_be_private(tmp_path, paper_path):
    f = tmp_path / "key.hex"
    f.write_text("ab" * 32)
    os.chmod(f, 0o644)
    r = run_cli("fly", str(paper_path), "--sitl", "--signing-key-file", str(f), "--log",
                str(tmp_path / "x.mcap"))
    assert r.returncode == 2 and "chmod 600" in r.stderr and "ab" * 32 not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    os.chmod(f, 0o600)
    f.write_text("not a key")
    r = run_cli("fly", str(paper_path), "--sitl", "--signing-key-file", str(f))
    assert r.returncode == 2 and "64 hex digits" in r.stderr
