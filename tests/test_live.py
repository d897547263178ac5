"""The live view: `fly --foxglove PORT` serves the flight over the Foxglove WebSocket protocol.

A real client (`websockets`, offering foxglove.websocket.v1 and foxglove.sdk.v1) connects to a
flight in progress on 127.0.0.1, sees the log's channels advertised with Foxglove's schemas,
subscribes and receives messages. The flight is flown with a MAVSDK-style --connect URL
against a SITL started at a --start chosen on the command line, with another --planner than
the mission's, so the same flight also checks `fly`'s planning options.
"""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import sys
import time

import pytest
import websockets
from conftest import MISSIONS

from ras_mav.mission import load_mission
from ras_mav.record import open_flight
from ras_mav.record import schemas as S
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_tcp_port, free_udp_port

FRAMED = MISSIONS / "paper-framed.toml"
START = "0.5,0,1.0,0"
PROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]


async def _watch(url: str, wanted: dict[str, int], deadline_s: float) -> tuple[dict, dict]:
    """Advertised channels by topic, and messages received per topic (decoded JSON), until
    each wanted topic has its count of messages or the deadline."""
    channels: dict[str, dict] = {}
    got: dict[str, list] = {}
    # Foxglove's SDK (0.30) names the protocol foxglove.sdk.v1 (the same messages as
    # foxglove.websocket.v1) and refuses a client that offers only the old name; the Foxglove
    # app offers both, as this client does.
    async with websockets.connect(url, subprotocols=PROTOCOLS, open_timeout=10) as ws:
        assert ws.subprotocol in PROTOCOLS
        subs: dict[int, str] = {}
        end = time.monotonic() + deadline_s
        while time.monotonic() < end and not all(len(got.get(t, [])) >= n
                                                         for t, n in wanted.items()):
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.1, end - time.monotonic()))
            except (TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] in wanted:
                            subs[len(subs) + 1] = ch["topic"]
                            new.append({"id": len(subs), "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif raw[0] == 0x01:  # message data: opcode, subscription id, receive time, payload
                (sub_id, _t_ns) = struct.unpack_from("<IQ", raw, 1)
                got.setdefault(subs[sub_id], []).append(json.loads(raw[13:]))
    return channels, got


def test_live_view_serves_a_flight(tmp_path):
    mission = load_mission(FRAMED)
    x0 = [float(v) for v in START.split(",")]
    options = SitlOptions.for_mission(
        type(mission)(**{**mission.__dict__, "problem": mission.problem.with_start(x0)}), 10.0)
    udp = free_udp_port()
    ws_port = free_tcp_port()
    log = tmp_path / "live.mcap"
    sitl = SitlProcess(options, udp).start()
    try:
        fly = subprocess.Popen(
            [sys.executable, "-m", "ras_mav", "fly", str(FRAMED), "--connect",
             f"udpin://127.0.0.1:{udp}", "--speed", "10", "--log", str(log), "--foxglove",
             str(ws_port), "--planner", "rrt-paper", "--start", START, "--seed", "3"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            lines = []
            for line in fly.stdout:  # wait until the server is up
                lines.append(line)
                if line.startswith("foxglove: live view at"):
                    break
            assert f"ws://127.0.0.1:{ws_port}" in "".join(lines), lines
            wanted = {S.VEHICLE_POSE: 5, S.PLAN_PATH: 1, S.FIELD: 1, S.SETPOINT: 1}
            channels, got = asyncio.run(_watch(f"ws://127.0.0.1:{ws_port}", wanted, 30.0))
            out, err = fly.communicate(timeout=120)
        finally:
            if fly.poll() is None:
                fly.kill()
    finally:
        sitl.stop()
    assert fly.returncode in (0, 1), err
    assert "Traceback" not in err, err
    text = "".join(lines) + out
    assert "paper-framed: planned with rrt-paper (seed 3)" in text, text
    assert "log incomplete" not in text
    # advertised: the log's topics, with Foxglove's published schemas for foxglove.* types
    for topic in (S.VEHICLE_POSE, S.PLAN_PATH, S.FIELD, S.SETPOINT, S.LOG, S.TF):
        assert topic in channels, sorted(channels)
    pose = channels[S.VEHICLE_POSE]
    assert pose["encoding"] == "json" and pose["schemaName"] == "foxglove.PoseInFrame"
    assert pose["schemaEncoding"] == "jsonschema"
    assert json.loads(pose["schema"]) == S.SCHEMAS["foxglove.PoseInFrame"]
    # messages arrive: live poses, and the one-off plan and field re-sent on subscribe
    assert len(got.get(S.VEHICLE_POSE, [])) >= 5, {k: len(v) for k, v in got.items()}
    assert got[S.PLAN_PATH][0]["frame_id"] == S.NED_FRAME
    assert {e["id"] for e in got[S.FIELD][0]["entities"]} >= {"target"}
    assert got[S.SETPOINT]
    # the log is whole, and the flight started where --start put it
    fl = open_flight(log)
    assert not fl.truncated
    assert fl.plan is not None and fl.plan.planner == "rrt-paper"
    assert fl.plan.states[0].tolist() == pytest.approx(x0)


def test_one_off_messages_reach_a_late_subscriber():
    """The plan is published once, before any viewer connects; a client that connects and
    subscribes later still gets it (and nothing breaks when it unsubscribes and leaves)."""
    from ras_mav.live import LiveView

    view = LiveView(0)
    try:
        path = {"timestamp": S.stamp(1), "frame_id": S.NED_FRAME, "poses": []}
        view.publish(S.PLAN_PATH, "foxglove.PosesInFrame", json.dumps(path).encode(), 1)

        async def late() -> dict:
            async with websockets.connect(view.url, subprotocols=PROTOCOLS) as ws:
                while True:
                    raw = await asyncio.wait_for(ws.recv(), timeout=5)
                    if isinstance(raw, str):
                        msg = json.loads(raw)
                        if msg["op"] == "advertise":
                            cid = msg["channels"][0]["id"]
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": 1, "channelId": cid}]}))
                    else:
                        await ws.send(json.dumps({"op": "unsubscribe",
                                                  "subscriptionIds": [1]}))
                        return json.loads(raw[13:])

        assert asyncio.run(late()) == path
        assert view.published == 1
    finally:
        view.close()
