"""SitlServer: the UDP socket, MAVLink 2 framing, and the loop that runs the vehicle.

One background thread owns the socket and the vehicle. It steps physics at a fixed rate in
vehicle time, sends due telemetry to every known peer, and handles received frames between
steps. The vehicle sends first (to its targets) and answers whoever talks to it.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from . import signing
from .autopilot import FlightController
from .clock import ScaledClock
from .commander import Commander
from .config import SitlConfig
from .disturbances import Disturbances
from .fastframe import Framer
from .lockstep import LockstepLoop
from .params import Params
from .persona import PERSONAS
from .px4_control import Px4PositionController, Px4Vehicle
from .rx import RxHandler
from .streams import COMPAT, ONBOARD, MessageFactory, StreamSchedule
from .tracking import IdealController
from .vehicle import VehicleModel

VEHICLES = ("ideal", "px4")
LINK_RATES = ("px4", "compat")

MAX_CATCHUP_STEPS = 64
MAX_DATAGRAMS_PER_WAKE = 256
MAX_PEERS = 16
# the truth CSV (as the csv module wrote it: no field needs quoting, CRLF line ends)
TRUTH_HEADER = "t_s,n,e,d,vn,ve,vd,armed,mode\r\n"
TRUTH_ROW = "%.4f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%d,%s\r\n"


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


@dataclass
class LinkState:
    """One MAVLink link as PX4 runs it: a mode, its stream table, its addresses."""

    mode: str
    schedule: StreamSchedule
    targets: list[tuple[str, int]]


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
        if config.vehicle not in VEHICLES:
            raise ValueError(f"unknown vehicle {config.vehicle!r} (expected ideal or px4)")
        if config.link_rates not in LINK_RATES:
            raise ValueError(f"unknown link rates {config.link_rates!r} (expected px4 or compat)")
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
        self.lockstep = LockstepLoop(self) if config.lockstep else None  # ValueError: bad tick
        self.clock_slips = 0
        self._capture = _Capture()
        self._tx = mav2.MAVLink(self._capture, srcSystem=1, srcComponent=1)
        self._framer: Framer | None = Framer(self._tx)  # pymavlink's frames, packed faster
        if config.signing_key is not None:
            self._tx.signing.secret_key = config.signing_key
            self._tx.signing.sign_outgoing = True
            self._tx.signing.link_id = 0
            self._tx.signing.timestamp = signing.signing_timestamp_now()
            self._framer = None  # signed frames: pymavlink's own packer
        px4_vehicle = config.vehicle == "px4"
        self.params = Params(config.limits, px4_vehicle, config.params)
        self.vehicle: VehicleModel
        if px4_vehicle:
            self.vehicle = Px4Vehicle(config.start_ned_m, self.params)
            controller: Px4PositionController | IdealController = Px4PositionController(self.params)
        else:
            self.vehicle = VehicleModel(config.start_ned_m, self.params.limits)
            controller = IdealController()
        self.disturbances = Disturbances(config.disturbances)
        self.fc = FlightController(
            self.persona,
            self.params,
            self.vehicle,
            self._on_fc_event,
            controller,
            rc_present=config.rc_present,
        )
        home = (config.home_lat_deg, config.home_lon_deg, config.home_alt_m)
        self.factory = MessageFactory(self._tx, self.fc, self.disturbances, home)
        self.links = [
            LinkState(
                mode,
                StreamSchedule(COMPAT if config.link_rates == "compat" else mode),
                [(h, int(p)) for h, p in addrs],
            )
            for mode, addrs in config.resolved_links()
            if addrs or mode == ONBOARD
        ]
        self.schedule = self.links[0].schedule  # the onboard link's (in-process API)
        self.commander = Commander(
            self.fc, self.schedule, self.factory, config.home_alt_m, config.takeoff_floor
        )
        self._targets = [a for link in self.links for a in link.targets]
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
        self._truth_file: TextIO | None = None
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
            f" lockstep={'on' if self.lockstep is not None else 'off'}"
        )

    def truth(self) -> TruthState:
        with self._lock:
            fc = self.fc
            return TruthState(self._t_s, self.vehicle.pos_ned_m, self.vehicle.vel_ned_mps,
                              fc.armed, fc.mode.name, fc.landed)

    @property
    def time_s(self) -> float:
        """Vehicle time of the physics, seconds."""
        return self._t_s

    @property
    def running(self) -> bool:
        """The vehicle loop runs (started, not stopped, not ended)."""
        thread = self._thread
        return thread is not None and thread.is_alive()

    def operator_mode(self, name: str) -> None:
        """An operator switches the mode (a remote-control switch), as a SET_MODE would."""
        with self._lock:
            self.fc.set_mode(self.persona.mode(name), self._t_s)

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
        if self.lockstep is not None:
            self.lockstep.wake()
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

    def link_for(self, addr: tuple[str, int]) -> LinkState:
        """The link an address belongs to: its target's, else the first (onboard) link."""
        for link in self.links:
            if addr in link.targets:
                return link
        return self.links[0]

    def _link_addrs(self, link: LinkState) -> list[tuple[str, int]]:
        if link is self.links[0]:
            return link.targets + list(self._peers)
        return list(link.targets)

    def send(self, msg: mav2.MAVLink_message, addr: tuple[str, int] | None = None,
             dests: list[tuple[str, int]] | None = None) -> None:
        """Send to one address, to ``dests``, or to every target and peer when both are None."""
        buf = self._framer.pack(msg) if self._framer is not None else None
        if buf is None:
            self._tx.send(msg)
            buf = self._capture.buf
        if dests is None:
            dests = [addr] if addr is not None else self._targets + list(self._peers)
        for d in dests:
            try:
                self._sock.sendto(buf, d)
            except OSError:
                self.count("tx_errors")

    def statustext(self, text: str, severity: int = mav2.MAV_SEVERITY_INFO) -> None:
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
        self._truth_file.write(TRUTH_HEADER)
        self._write_truth()

    def _write_truth(self) -> None:
        if self._truth_file is None or self._t_s + 1e-9 < self._truth_k / self.config.truth_hz:
            return
        fc = self.fc
        self._truth_file.write(TRUTH_ROW % (self._t_s, *self.vehicle.pos3, *self.vehicle.vel3,
                                            fc.armed, fc.mode.name))
        self._truth_k += 1

    def _physics_step(self) -> None:
        dt = self._dt_s
        fc, veh, dist = self.fc, self.vehicle, self.disturbances
        cmd = fc.update(self._t_s, dt)
        if not fc.falling:  # a stopped-motor fall is not limited by the controller
            cmd = veh.clip3(cmd)
        acc = dist.lagged3(cmd, dt)
        d = dist.accel3(dt)
        if d is not None and fc.armed and not veh.on_ground:
            acc = (acc[0] + d[0], acc[1] + d[1], acc[2] + d[2])
        veh.advance(acc, dt, fc.armed)
        self.physics_steps += 1
        if self.lockstep is not None:  # exact: whole ticks of whole milliseconds
            self._t_s = self.physics_steps * self.lockstep.tick_ms / 1000.0
        else:
            self._t_s += dt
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
            if self.lockstep is not None:
                self.lockstep.run(wall_end)
                return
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
        built: dict[int, mav2.MAVLink_message | None] = {}
        for link in self.links:
            due = link.schedule.due(self._t_s)
            if not due:
                continue
            dests = self._link_addrs(link)
            for mid in due:
                if mid not in built:
                    built[mid] = self.factory.build(mid, self._t_s)
                msg = built[mid]
                if msg is not None:
                    self.send(msg, dests=dests)

    def _drain(self, handle: Callable[[bytes, tuple[str, int]], None] | None = None,
               done: Callable[[], bool] | None = None) -> None:
        """Handle the datagrams waiting (at most MAX_DATAGRAMS_PER_WAKE), or those up to the
        one after which `done()` says to stop (the rest wait for the next wake, in order)."""
        handle = handle or self.rx.datagram
        with self._lock:
            for _ in range(MAX_DATAGRAMS_PER_WAKE):
                try:
                    data, addr = self._sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    return
                except OSError:
                    self.count("rx_errors")
                    return
                handle(data, addr)
                if done is not None and done():
                    return
