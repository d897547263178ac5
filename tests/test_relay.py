"""The fault-injecting relay: real UDP on 127.0.0.1, the real SITL behind it."""

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink import mavutil

from ras_mav.relay import Counters, Faults, Relay, _Channel
from sim import SitlConfig, SitlServer
from sim.testing import free_udp_port


def test_same_seed_same_decisions_and_rates_near_the_settings():
    faults = Faults(loss=0.2, duplicate=0.1, reorder=0.05, delay_s=0.01, jitter_s=0.02)
    runs = []
    for _ in range(2):
        ch = _Channel(faults, seed=5, counters=Counters())
        runs.append([ch.decide(bytes([i % 256]), 0.0) for i in range(5000)])
    assert runs[0] == runs[1]
    c = Counters()
    ch = _Channel(faults, seed=6, counters=c)
    for _ in range(20_000):
        ch.decide(b"x", 0.0)
    assert c.received == 20_000
    assert c.lost_random / c.received == pytest.approx(0.2, abs=0.02)
    assert c.duplicated / c.received == pytest.approx(0.08, abs=0.02)  # of the 80 % kept


def test_bursts_and_outages():
    c = Counters()
    ch = _Channel(Faults(burst_rate_hz=2.0, burst_mean_s=0.05), seed=1, counters=c)
    t = np.arange(0.0, 200.0, 0.001)  # a datagram every millisecond for 200 s
    lost = np.array([not ch.decide(b"x", float(s)) for s in t])
    edges = np.flatnonzero(np.diff(lost.astype(int)) == 1)
    assert len(edges) / 200.0 == pytest.approx(2.0, rel=0.15)  # bursts per second
    assert lost.mean() == pytest.approx(2.0 * 0.05, rel=0.2)  # time in bursts
    assert c.lost_burst == lost.sum()
    c2 = Counters()
    ch2 = _Channel(Faults(outages=((1.0, 0.5), (3.0, math.inf))), seed=1, counters=c2)
    assert ch2.decide(b"x", 0.9) and not ch2.decide(b"x", 1.2) and ch2.decide(b"x", 1.6)
    assert not ch2.decide(b"x", 1e6)
    assert c2.lost_outage == 2


def test_sitl_through_the_relay_with_loss_and_an_outage():
    gcs_port = free_udp_port()
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
    relay = Relay(("127.0.0.1", gcs_port), down=Faults(loss=0.3, outages=((1.5, 1.0),)),
                  seed=3).start()
    srv = SitlServer(SitlConfig(listen_port=0, targets=[("127.0.0.1", relay.vehicle_port)]))
    try:
        srv.start()
        assert link.wait_heartbeat(timeout=5) is not None
        got, gap_max, last = 0, 0.0, time.monotonic()
        t_end = time.monotonic() + 4.0
        while time.monotonic() < t_end:
            m = link.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
            if m is not None:
                now = time.monotonic()
                gap_max, last, got = max(gap_max, now - last), now, got + 1
        # The ground still commands the vehicle through the relay (uplink is clean).
        link.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    finally:
        srv.stop()
        relay.stop()
        link.close()
    d = relay.stats.down
    assert d.lost_outage > 0 and d.lost_random > 0
    assert d.received == d.forwarded + d.lost_random + d.lost_outage + d.lost_burst \
        - d.duplicated
    assert gap_max >= 0.9  # the one-second outage shows as a gap in telemetry
    assert got > 20
    assert ack is not None and ack.command == 400
    assert relay.stats.up.received >= 1


def test_cli_relay_runs_and_reports_counters(tmp_path):
    stats = tmp_path / "relay.json"
    r = subprocess.run([sys.executable, "-m", "ras_mav", "relay", "--ground",
                        f"127.0.0.1:{free_udp_port()}", "--fault", "both:loss=0.1",
                        "--fault", "up:outage=0,inf", "--duration", "0.5", "--stats-json",
                        str(stats)], capture_output=True, text=True, timeout=20)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("relay: ready vehicle_port=")
    data = json.loads(stats.read_text())
    assert set(data) == {"ground_to_vehicle", "vehicle_to_ground"}


@pytest.mark.parametrize("args", [
    ["--ground", "nowhere"],
    ["--ground", "127.0.0.1:99999"],
    ["--ground", "127.0.0.1:14540", "--fault", "sideways:loss=0.1"],
    ["--ground", "127.0.0.1:14540", "--fault", "up:loss=1.5"],
    ["--ground", "127.0.0.1:14540", "--fault", "up:speed=3"],
    ["--ground", "127.0.0.1:14540", "--fault", "up:outage=abc"],
])
def test_cli_relay_bad_arguments_exit_2(args):
    r = subprocess.run([sys.executable, "-m", "ras_mav", "relay", *args, "--duration", "0.1"],
                       capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def _heartbeat(sysid: int, gcs: bool = False) -> bytes:
    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, sysid, 1)
    kind = (m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID) if gcs else \
        (m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4)
    return bytes(m.MAVLink_heartbeat_message(*kind, 0, 0, m.MAV_STATE_ACTIVE, 3).pack(mav))


@pytest.mark.parametrize("target, locked", [(None, 42), (1, 1)])
def test_relay_locks_onto_one_vehicle(target, locked):
    """Two autopilots (42 heartbeats first, then 1) and a GCS send to the vehicle port: the
    ground's datagrams reach only the locked one (the first, or --target-system's), even
    after the other sends again; the other's datagrams still go down, counted as foreign."""
    import socket

    ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ground.bind(("127.0.0.1", 0))
    ground.settimeout(2.0)
    peers = {s: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for s in (42, 1, 255)}
    for sock in peers.values():
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.3)
    with Relay(ground.getsockname(), target_system=target) as relay:
        to_vehicle = ("127.0.0.1", relay.vehicle_port)
        for sysid in (255, 42, 1, 42):
            peers[sysid].sendto(_heartbeat(sysid, gcs=sysid == 255), to_vehicle)
            ground.recvfrom(65535)  # forwarded down, whoever sent it
        assert relay.vehicle_sysid == locked
        ground.sendto(b"for the vehicle", relay.ground_address)  # the ground's reply
        got = {}
        for sysid, sock in peers.items():
            try:
                got[sysid] = sock.recvfrom(65535)[0]
            except TimeoutError:
                pass
        assert got == {locked: b"for the vehicle"}, got
        assert relay.stats.down.foreign == 1  # the other autopilot's one datagram after it
        assert json.loads(relay.stats_json())["vehicle_sysid"] == locked
    ground.close()
    for sock in peers.values():
        sock.close()

