"""Lockstep: the SITL steps only when the ground grants it, the ground's threads run in a fixed
order on vehicle time, the same case gives the same truth bytes, and a lockstep flight agrees
with a wall-clock flight at speed 2 within the replay tolerance (on the SITL's truth)."""

from __future__ import annotations

import json
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
from conftest import MISSIONS, run_cli
from pymavlink.dialects.v20 import common as mav

from ras_mav.analyze.replay import REPLAY_TOL_M
from ras_mav.analyze.spec import recorded_window
from ras_mav.campaign.flight import AirSample, FlightRequest, fly, timeless
from ras_mav.campaign.truth import read_truth
from ras_mav.executive import fly as fly_plan
from ras_mav.link import lockstep as lockstep_link
from ras_mav.link.lockstep import LOCKSTEP_CMD, is_control, wait_for_lock
from ras_mav.link.transport import open_link
from ras_mav.lockstep import LockstepClock
from ras_mav.mission import load_mission
from ras_mav.planning import solve_mission
from ras_mav.record import Recorder
from ras_mav.record.reader import open_flight
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port
from sim import SitlConfig, SitlServer

PAPER = MISSIONS / "paper.toml"


# -- the SITL's half -------------------------------------------------------------------------
class _Ground:
    """A bare UDP ground speaking the protocol by hand (pymavlink packing only)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.mav = mav.MAVLink(None, 255, 190)
        self.mav.robust_parsing = True
        self.addr: tuple[str, int] | None = None

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def marker(self) -> tuple[int, list, int]:
        """(time of the next step marker, ms; the messages before it; its result)."""
        before = []
        while True:
            data, self.addr = self.sock.recvfrom(65535)
            assert is_control(data) == (data[7] == 77 and data[10] | data[11] << 8 == 31010)
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "COMMAND_ACK" and msg.command == LOCKSTEP_CMD:
                    return int(msg.result_param2), before, int(msg.result)
                before.append(msg)

    def grant(self, until_ms: float) -> None:
        msg = self.mav.command_long_encode(1, 1, LOCKSTEP_CMD, 0, until_ms, 0, 0, 0, 0, 0, 0)
        data = msg.pack(self.mav)
        assert is_control(data)
        assert self.addr is not None
        self.sock.sendto(data, self.addr)


def test_sitl_steps_only_when_granted():
    g = _Ground()
    with SitlServer(SitlConfig(listen_port=0, targets=[("127.0.0.1", g.port)],
                               lockstep=True)) as srv:
        t_ms, first, _ = g.marker()
        assert t_ms == 0 and any(m.get_type() == "HEARTBEAT" for m in first)
        time.sleep(0.3)  # wall time passes, vehicle time does not
        assert srv.truth().t_s == 0.0 and srv.physics_steps == 0
        g.grant(100)
        t_ms, msgs, ok = g.marker()
        while t_ms == 0:  # keepalive markers sent before the grant arrived
            t_ms, msgs, ok = g.marker()
        assert (t_ms, ok) == (100, mav.MAV_RESULT_ACCEPTED)
        assert srv.physics_steps == 25 and srv.truth().t_s == 0.1
        boot = [m.time_boot_ms for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
        assert boot == [36, 68, 100]  # all the step's telemetry comes before its marker
        g.grant(100)  # a repeated grant: a marker, no step
        assert g.marker()[0] == 100 and srv.physics_steps == 25
        g.grant(float("nan"))
        assert g.marker()[::2] == (100, mav.MAV_RESULT_DENIED)
        assert srv.counters["bad_grant"] == 1 and srv.physics_steps == 25
        g.grant(143)  # not a whole tick: up to the last tick before it
        assert g.marker()[0] == 140 and srv.physics_steps == 35


def test_sitl_grant_read_fast_is_checked_like_any_frame():
    """A grant alone in its datagram skips the generic parser (sim/lockstep.py `read_grant`),
    but a bad CRC is still refused, a grant to another vehicle is not for us, and a grant
    sharing its datagram with another frame still steps (through the generic parser)."""
    g = _Ground()
    with SitlServer(SitlConfig(listen_port=0, targets=[("127.0.0.1", g.port)],
                               lockstep=True)) as srv:
        g.marker()
        assert g.addr is not None
        bad = bytearray(g.mav.command_long_encode(1, 1, LOCKSTEP_CMD, 0, 100.0, 0, 0, 0, 0, 0,
                                                  0).pack(g.mav))
        bad[-1] ^= 0xFF
        g.sock.sendto(bytes(bad), g.addr)
        other = g.mav.command_long_encode(7, 1, LOCKSTEP_CMD, 0, 100.0, 0, 0, 0, 0, 0, 0)
        g.sock.sendto(other.pack(g.mav), g.addr)
        time.sleep(0.3)
        assert srv.physics_steps == 0
        assert srv.counters.get("bad_crc") == 1 and srv.counters.get("not_for_us") == 1
        pair = (g.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(g.mav)
                + g.mav.command_long_encode(1, 1, LOCKSTEP_CMD, 0, 40.0, 0, 0, 0, 0, 0,
                                            0).pack(g.mav))
        g.sock.sendto(pair, g.addr)
        t_ms = g.marker()[0]
        while t_ms == 0:  # keepalive markers sent before the grant arrived
            t_ms = g.marker()[0]
        assert t_ms == 40 and srv.physics_steps == 10
        assert srv.counters["lockstep_grants"] == 1


def test_sitl_lockstep_needs_whole_millisecond_ticks():
    r = run_cli("sitl", "--lockstep", "--physics-hz", "300", "--duration", "1", timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "lockstep needs a physics period of whole milliseconds" in r.stderr


def test_wall_clock_sitl_answers_a_grant_unsupported():
    """What lets the ground tell a lockstep SITL from a wall-clock one."""
    g = _Ground()
    with SitlServer(SitlConfig(listen_port=0, targets=[("127.0.0.1", g.port)])):
        g.sock.recvfrom(65535)
        _, g.addr = g.sock.recvfrom(65535)
        g.grant(20)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            data, _ = g.sock.recvfrom(65535)
            for msg in g.mav.parse_buffer(data) or []:
                if msg.get_type() == "COMMAND_ACK" and msg.command == LOCKSTEP_CMD:
                    assert msg.result == mav.MAV_RESULT_UNSUPPORTED
                    return
        raise AssertionError("no answer to the grant")


# -- the clock ------------------------------------------------------------------------------
def _driver(clock: LockstepClock, frames: int, between=None) -> threading.Thread:
    """The link's part, by hand: settle, (between frames), next frame; runs in a thread."""
    def run() -> None:
        stop = threading.Event()
        clock.lock(0)
        for k in range(frames):
            clock.settle(stop)
            if between is not None:
                between(k)
            clock.advance_to(clock.now_ms + clock.frame_ms)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_clock_runs_participants_one_at_a_time_in_a_fixed_order():
    """Two threads of the flight sleeping on vehicle time: each wakes at the first frame at or
    after its deadline, never two at once, earliest deadline (then joining order) first."""
    clock = LockstepClock(frame_ms=20)
    log: list[tuple[str, int]] = []
    running = [0]

    def worker(name: str, period_s: float, n: int) -> None:
        for _ in range(n):
            running[0] += 1
            assert running[0] == 1
            log.append((name, clock.now_ms))
            running[0] -= 1
            clock.sleep(period_s)

    a = clock.start_thread(lambda: worker("a", 0.05, 4), "a")
    b = clock.start_thread(lambda: worker("b", 0.03, 5), "b")
    driver = _driver(clock, 20)
    clock.join(a, 10.0)  # the creating thread is a participant too
    clock.join(b, 10.0)
    assert clock.now_ms == 240  # a's last sleep (to 230) ended at the next frame
    clock.close()
    driver.join(10)
    assert log == [("a", 0), ("b", 0), ("b", 40), ("a", 60), ("b", 80), ("a", 120),
                   ("b", 120), ("b", 160), ("a", 180)]
    assert not a.is_alive() and not b.is_alive()


def test_clock_condition_and_event_waits():
    clock = LockstepClock()
    cond, event, seen = threading.Condition(), threading.Event(), []

    def waiter() -> None:
        with cond:
            clock.wait_cond(cond, 1.0)  # re-checked at the next frame
            seen.append(("cond", clock.now_ms))
        seen.append(("event", clock.wait(event, 1.0), clock.now_ms))
        seen.append(("timeout", clock.wait(threading.Event(), 0.05), clock.now_ms))

    t = clock.start_thread(waiter, "waiter")
    # the event is set between frames (at 60 ms): seen at the next frame
    d = _driver(clock, 12, lambda k: event.set() if k == 3 else None)
    clock.join(t, 5.0)
    clock.close()
    d.join(5)
    assert seen == [("cond", 20), ("event", True, 80), ("timeout", False, 140)]


# -- flights --------------------------------------------------------------------------------
def _request(tmp: Path, mission, plan, lockstep: bool, speed: float = 2.0,
             relay: tuple[str, ...] = ()) -> FlightRequest:
    tmp.mkdir(parents=True, exist_ok=True)
    return FlightRequest(mission=mission, plan=plan, air=AirSample(), relay_faults=relay,
                         speed=speed, lockstep=lockstep, log=tmp / "flight.mcap",
                         truth_csv=tmp / "truth.csv", pidfile=tmp / "pids")


def test_same_case_gives_the_same_truth_bytes_and_agrees_with_speed_2(tmp_path):
    m = load_mission(PAPER)
    plan = solve_mission(m).plan
    runs = [_request(tmp_path / f"lock{i}", m, plan, True) for i in range(2)]
    outs = [fly(runs[0])]  # this process runs one thread: the SITL is forked from it
    other = threading.Event()
    busy = threading.Thread(target=other.wait)
    busy.start()
    try:
        outs.append(fly(runs[1]))  # another thread runs: the SITL is `python -m sim`
    finally:
        other.set()
        busy.join()
    assert all(o.fly_exit == 0 for o in outs), [o.reason for o in outs]
    assert [o.sitl_forked for o in outs] == [True, False]
    truth = [r.truth_csv.read_bytes() for r in runs]
    assert len(truth[0]) > 20_000 and truth[0] == truth[1]
    log = open_flight(runs[0].log)
    meta = log.metadata["lockstep"]
    assert meta["state"] == "lockstep" and int(meta["frames"]) > 500
    assert json.loads(log.metadata["sitl"]["options"])["lockstep"] is True
    # a wall-clock flight of the same plan at speed 2, compared on the stream's clock
    wall = _request(tmp_path / "wall", m, plan, False, speed=2.0)
    out = fly(wall)
    assert out.fly_exit == 0, out.reason
    d_m = _truth_deviation_m(runs[0], wall)
    assert d_m <= REPLAY_TOL_M, d_m


def _truth_deviation_m(a: FlightRequest, b: FlightRequest) -> float:
    """Largest horizontal distance between two flights' truths over the stream and stay,
    each from its own stream start (the flown verdict's window in its log)."""
    def track(req: FlightRequest) -> tuple[np.ndarray, np.ndarray, float]:
        window = recorded_window(open_flight(req.log))
        assert window is not None
        t = read_truth(req.truth_csv)
        return t[:, 0] - window.t0_vehicle_s, t[:, 1:3], window.end_vehicle_s - \
            window.t0_vehicle_s

    (ta, pa, ea), (tb, pb, eb) = track(a), track(b)
    t = np.arange(0.0, min(ea, eb), 0.02)
    xa = np.column_stack([np.interp(t, ta, pa[:, i]) for i in range(2)])
    xb = np.column_stack([np.interp(t, tb, pb[:, i]) for i in range(2)])
    return float(np.max(np.hypot(*(xa - xb).T)))


def test_timed_faults_need_the_wall_clock():
    assert timeless(()) and timeless(["both:loss=0.2", "up:duplicate=0.1"])
    assert not timeless(["down:delay_s=0.05"]) and not timeless(["both:outage=5,1"])


# -- the command line -----------------------------------------------------------------------
def test_fly_sitl_lockstep_and_its_errors(tmp_path):
    r = run_cli("fly", str(PAPER), "--sitl", "--lockstep", "--log", str(tmp_path / "f.mcap"),
                "--json", timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "sitl: started (lockstep" in r.stdout and "lockstep: " in r.stdout
    assert json.loads(r.stdout[r.stdout.index("{"):])["ok"] is True
    r = run_cli("fly", str(PAPER), "--sitl", "--lockstep", "--speed", "2", timeout=60)
    assert r.returncode == 2 and "--speed" in r.stderr and r.stderr.count("\n") == 1
    # a wall-clock vehicle refuses the lockstep: one line, exit 2, before anything flies
    port = free_udp_port()
    opts = SitlOptions.for_mission(load_mission(PAPER), 1.0)
    with SitlProcess(opts, port):
        r = run_cli("fly", str(MISSIONS / "paper-framed.toml"), "--connect",
                    f"udpin:127.0.0.1:{port}", "--lockstep", "--log", str(tmp_path / "g.mcap"),
                    timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "lockstep" in r.stderr and "UNSUPPORTED" in r.stderr and r.stderr.count("\n") == 1


def test_a_vehicle_that_stops_answering_ends_the_flight_as_link_lost(tmp_path, monkeypatch):
    """No marker after a grant (the SITL was killed): the clock free-runs on the wall, so the
    watchdog sees the link lost and the flight ends, in bounded time."""
    monkeypatch.setattr(lockstep_link, "STALL_WALL_S", 1.0)
    m = load_mission(PAPER)
    plan = solve_mission(m).plan
    port = free_udp_port()
    opts = SitlOptions.for_mission(m, 1.0)
    opts.lockstep = True
    with SitlProcess(opts, port) as sitl:
        clock = LockstepClock()
        rec = Recorder(tmp_path / "f.mcap", clock=clock).start()
        link = open_link(f"udpin:127.0.0.1:{port}", tap=rec.frame, clock=clock)

        def kill_in_offboard() -> None:
            # in OFFBOARD, not at "armed": killed at arming, the ARM ACK may never come and
            # the flight ends as "refused to arm: timeout" (seen on a loaded CI machine)
            if sitl.wait_event("mode OFFBOARD", 60.0) is not None:
                sitl.stop(signal.SIGKILL)

        killer = threading.Thread(target=kill_in_offboard, daemon=True)
        killer.start()
        try:
            wait_for_lock(link, 10.0)
            start = time.monotonic()
            result = fly_plan(m, plan, link, rec, speed=1.0)
            took_s = time.monotonic() - start
        finally:
            link.close()
            rec.close()
        killer.join(5)
    assert not result.ok and result.reason.startswith("link lost"), result.reason
    assert clock.state.startswith("free-running on the wall clock: no step marker")
    assert took_s < 30
