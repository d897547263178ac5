"""SitlServer: the UDP socket, MAVLink 2 framing, and the loop that runs the vehicle.

One background thread owns the socket and the vehicle. It steps physics at a fixed rate in
vehicle time, sends due telemetry to every known peer, and handles received frames between
steps. The vehicle sends first (to its targets) and answers whoever talks to it.
"""

from __future__ import annotations

import csv
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from . import signing
from .autopilot import FlightController
from .clock import ScaledClock
from .commander import Commander
from .config import SitlConfig
from .disturbances import Disturbances
from .params import Params
from .persona import PERSONAS
from .rx import RxHandler
from .streams import MessageFactory, StreamSchedule
from .vehicle import VehicleModel

MAX_CATCHUP_STEPS = 64
MAX_DATAGRAMS_PER_WAKE = 256
MAX_PEERS = 16


@dataclass(frozen=True)
class TruthState:
    """The simulator's own true state (never noisy), for tests and tools."""

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    armed: bool
    mode: str
    landed: bool


@dataclass(frozen=True)
class Event:
    t_s: float
    text: str


class _Capture:
    """File-like sink so pymavlink's send() hands us the packed bytes (and keeps seq)."""

    def __init__(self) -> None:
        self.buf = b""

    def write(self, buf: bytes) -> None:
        self.buf = bytes(buf)


class SitlServer:
    """One simulated vehicle on one UDP socket. Use start()/stop() or ``with``."""

    def __init__(self, config: SitlConfig) -> None:
        if config.autopilot not in PERSONAS:
            raise ValueError(f"unknown autopilot {config.autopilot!r}")
        self.config = config
        self.persona = PERSONAS[config.autopilot]
        self.events: list[Event] = []
        self.counters: dict[str, int] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._dt_s = 1.0 / config.physics_hz
        self._t_s = 0.0
        self.physics_steps = 0
        self.clock_slips = 0
        self._capture = _Capture()
        self._tx = mav2.MAVLink(self._capture, srcSystem=1, srcComponent=1)
        if config.signing_key is not None:
            self._tx.signing.secret_key = config.signing_key
            self._tx.signing.sign_outgoing = True
            self._tx.signing.link_id = 0
            self._tx.signing.timestamp = signing.signing_timestamp_now()
        self.vehicle = VehicleModel(config.start_ned_m, config.limits)
        self.params = Params(config.limits)
        self.disturbances = Disturbances(config.disturbances)
        self.fc = FlightController(self.persona, self.params, self.vehicle, self._on_fc_event)
        home = (config.home_lat_deg, config.home_lon_deg, config.home_alt_m)
        self.factory = MessageFactory(self._tx, self.fc, self.disturbances, home)
        self.schedule = StreamSchedule()
        self.commander = Commander(self.fc, self.schedule, self.factory, config.home_alt_m)
        self._targets = [(h, int(p)) for h, p in config.resolved_targets()]
        self._peers: dict[tuple[str, int], float] = {}
        self.rx = RxHandler(self)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self._sock.bind((config.bind_host, config.resolved_listen_port()))
        except OSError:
            self._sock.close()
            raise
        self._truth_file = None
        self._truth_writer = None
        self._truth_k = 0  # index of the next truth row, at k / truth_hz vehicle seconds
        self._last_flush_wall = 0.0
        self._last_counters_wall = 0.0
        self._counters_reported: dict[str, int] = {}
        self.clock = ScaledClock(config.speed)

    # ----- public API
    @property
    def port(self) -> int:
        """The bound local UDP port."""
        return int(self._sock.getsockname()[1])

    @property
    def targets(self) -> list[tuple[str, int]]:
        return list(self._targets)

    def ready_line(self) -> str:
        tg = ",".join(f"{h}:{p}" for h, p in self._targets)
        return (
            f"sitl: ready autopilot={self.persona.name} listen={self.config.bind_host}:{self.port}"
            f" targets={tg} speed={self.config.speed:g} physics_hz={self.config.physics_hz:g}"
            f" signing={'on' if self.config.signing_key else 'off'}"
        )

    def truth(self) -> TruthState:
        with self._lock:
            return TruthState(
                self._t_s,
                self.vehicle.pos_ned_m.copy(),
                self.vehicle.vel_ned_mps.copy(),
                self.fc.armed,
                self.fc.mode.name,
                self.fc.landed,
            )

    @property
    def time_s(self) -> float:
        """Vehicle time of the physics, seconds."""
        return self._t_s

    def counters_line(self) -> str:
        with self._lock:
            items = " ".join(f"{k}={v}" for k, v in sorted(self.counters.items()))
        return f"sitl: counters t={self._t_s:.1f}s steps={self.physics_steps} {items}".rstrip()

    def start(self) -> SitlServer:
        """Run the vehicle on a background thread; returns at once."""
        if self._thread is not None:
            raise RuntimeError("already started")
        self._open_truth()
        self.clock = ScaledClock(self.config.speed)
        self._thread = threading.Thread(target=self._loop, name="sitl", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the loop, close the socket and the truth file. Idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        self._thread = None
        try:
            self._sock.close()
        except OSError:
            pass
        if self._truth_file is not None:
            self._truth_file.close()
            self._truth_file = None

    def run(self) -> None:
        """Run in the calling thread until stop() or the configured duration elapses."""
        self._open_truth()
        self.clock = ScaledClock(self.config.speed)
        self._loop()

    def wait_for(
        self, predicate: Callable[[TruthState], bool], timeout_s: float, poll_s: float = 0.01
    ) -> bool:
        """Wait (wall time) until predicate(truth) is true; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self.truth()):
                return True
            time.sleep(poll_s)
        return bool(predicate(self.truth()))

    def __enter__(self) -> SitlServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ----- used by rx / commander
    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] = self.counters.get(name, 0) + n

    def learn_peer(self, addr: tuple[str, int]) -> None:
        if addr in self._targets:
            return
        self._peers.pop(addr, None)
        self._peers[addr] = time.monotonic()
        while len(self._peers) > MAX_PEERS:
            self._peers.pop(next(iter(self._peers)))

    def send(self, msg: mav2.MAVLink_message, addr: tuple[str, int] | None = None) -> None:
        """Send to one address, or to every target and peer when addr is None."""
        self._tx.send(msg)
        buf = self._capture.buf
        dests = [addr] if addr is not None else self._targets + list(self._peers)
        for d in dests:
            try:
                self._sock.sendto(buf, d)
            except OSError:
                self.count("tx_errors")

    def statustext(self, text: str, severity: int = 6) -> None:
        self.send(self._tx.statustext_encode(severity, text[:50].encode("ascii", "replace")))

    # ----- internals
    def _on_fc_event(self, text: str, severity: int) -> None:
        self.events.append(Event(self._t_s, text))
        self.statustext(text, severity)
        self.send(self.factory.heartbeat())  # mode/arming changes are visible at once
        if self.config.on_event is not None:
            self.config.on_event(f"sitl: t={self._t_s:.2f}s {text}")

    def _open_truth(self) -> None:
        if self.config.truth_csv is None or self._truth_file is not None:
            return
        self._truth_file = open(self.config.truth_csv, "w", newline="")  # noqa: SIM115
        self._truth_writer = csv.writer(self._truth_file)
        self._truth_writer.writerow(["t_s", "n", "e", "d", "vn", "ve", "vd", "armed", "mode"])
        self._write_truth()

    def _write_truth(self) -> None:
        if self._truth_writer is None or self._t_s + 1e-9 < self._truth_k / self.config.truth_hz:
            return
        p, v = self.vehicle.pos_ned_m, self.vehicle.vel_ned_mps
        self._truth_writer.writerow(
            [f"{self._t_s:.4f}"]
            + [f"{x:.5f}" for x in (*p, *v)]
            + [int(self.fc.armed), self.fc.mode.name]
        )
        self._truth_k += 1

    def _physics_step(self) -> None:
        dt = self._dt_s
        cmd = self.vehicle.clip_command(self.fc.update(self._t_s, dt))
        acc = self.disturbances.lagged(cmd, dt)
        dist = self.disturbances.accel_mps2(dt)
        if dist is not None and self.fc.armed and not self.vehicle.on_ground:
            acc = acc + dist
        self.vehicle.step(acc, dt, self.fc.armed)
        self._t_s += dt
        self.physics_steps += 1
        self._write_truth()

    def _periodic(self) -> None:
        now = time.monotonic()
        if self._truth_file is not None and now - self._last_flush_wall >= 0.5:
            self._truth_file.flush()
            self._last_flush_wall = now
        if now - self._last_counters_wall >= self.config.counters_period_s:
            self._last_counters_wall = now
            rejected = {k: v for k, v in self.counters.items() if k in self.rx.REJECT_COUNTERS}
            if rejected != self._counters_reported and self.config.on_event is not None:
                self._counters_reported = dict(rejected)
                self.config.on_event(self.counters_line())

    def _loop(self) -> None:
        wall_end = None
        if self.config.duration_s is not None:
            wall_end = time.monotonic() + self.config.duration_s
        self._last_counters_wall = time.monotonic()
        try:
            while not self._stop.is_set():
                if wall_end is not None and time.monotonic() >= wall_end:
                    break
                with self._lock:
                    now_s = self.clock.now_s()
                    n = 0
                    while self._t_s + self._dt_s <= now_s and n < MAX_CATCHUP_STEPS:
                        self._physics_step()
                        n += 1
                        if n % 8 == 0:
                            self._send_due()
                    if n == MAX_CATCHUP_STEPS and now_s - self._t_s > 0.1 * self.config.speed:
                        # cannot keep up: let the vehicle clock slip rather than burst
                        self.clock_slips += 1
                        self.clock._t0_wall_s += self.clock.wall_s(now_s - self._t_s)
                    self._send_due()
                    self._periodic()
                wait = self.clock.wall_s(self._t_s + self._dt_s - self.clock.now_s())
                try:
                    ready, _, _ = select.select([self._sock], [], [], max(0.0, wait))
                except (OSError, ValueError):
                    break
                if ready:
                    self._drain()
        finally:
            if self._truth_file is not None:
                self._truth_file.flush()

    def _send_due(self) -> None:
        for mid in self.schedule.due(self._t_s):
            msg = self.factory.build(mid, self._t_s)
            if msg is not None:
                self.send(msg)

    def _drain(self) -> None:
        with self._lock:
            for _ in range(MAX_DATAGRAMS_PER_WAKE):
                try:
                    data, addr = self._sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    return
                except OSError:
                    self.count("rx_errors")
                    return
                self.rx.datagram(data, addr)
