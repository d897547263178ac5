"""A fault-injecting UDP relay between a ground tool and a vehicle, for fault campaigns.

     ground (udpin :G) <── ground-side socket ── Relay ── vehicle-side socket :V ──> vehicle

The vehicle is told to send to :V (e.g. `ras-mav sitl --target 127.0.0.1:V`); the relay
forwards what it gets to the ground address G from its ground-side socket, and what the
ground sends back (to that socket) to the vehicle it locked onto: the address of the first
autopilot HEARTBEAT (of `target_system`, if given), followed when that system heartbeats
from a new address. Datagrams from any other address still go down to the ground (which
makes its own lock) and are counted as `foreign`; the ground's never reach them. Each
direction has its own seeded faults: random loss, bursts of loss (a two-state Gilbert-Elliott
channel in time: bursts start at a mean rate and last an exponentially distributed time),
duplication, reordering, delay with jitter, and full outages of given length.
Everything runs on one thread with a time-ordered release queue, on 127.0.0.1 only.
A lockstep SITL's grants and step markers (link/lockstep.py `is_control`) are the
simulation's clock, not the link under test: they pass untouched, without a random draw, so
loss, duplication and reordering stay reproducible in lockstep (faults with times need the
wall clock: the relay's times are wall seconds).
"""

from __future__ import annotations

import heapq
import json
import math
import select
import socket
import threading
import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from ras_mav.errors import UsageError
from ras_mav.link import _protocol as protocol
from ras_mav.link.lock import is_autopilot
from ras_mav.link.lockstep import is_control

UP = "ground_to_vehicle"
DOWN = "vehicle_to_ground"


@dataclass(frozen=True)
class Faults:
    """Faults of one direction; probabilities per datagram, times in seconds."""

    loss: float = 0.0  # independent random loss
    burst_rate_hz: float = 0.0  # bursts of total loss start at this mean rate (Poisson)
    burst_mean_s: float = 0.1  # and last this long on average (exponential)
    duplicate: float = 0.0
    reorder: float = 0.0  # P(a datagram is held back behind the next one)
    delay_s: float = 0.0
    jitter_s: float = 0.0  # uniform extra delay in [0, jitter_s]
    outages: tuple[tuple[float, float], ...] = ()  # (start_s, duration_s) from relay start;
    #                                               duration math.inf = permanent

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], found {p}")
        if min(self.delay_s, self.jitter_s, self.burst_rate_hz) < 0 or not self.burst_mean_s > 0:
            raise ValueError("delay_s, jitter_s, burst_rate_hz must be >= 0, burst_mean_s > 0")
        for start, dur in self.outages:
            if start < 0 or not dur > 0:
                raise ValueError(f"outage ({start}, {dur}) needs start >= 0 and duration > 0")


@dataclass
class Counters:
    received: int = 0
    forwarded: int = 0
    lost_random: int = 0
    lost_burst: int = 0
    lost_outage: int = 0
    duplicated: int = 0
    reordered: int = 0
    dropped_no_peer: int = 0  # ground sent before the vehicle was heard from
    lockstep_passed: int = 0  # lockstep grants / markers forwarded untouched
    foreign: int = 0  # from an address that is not the locked vehicle's (after the lock)


@dataclass
class RelayStats:
    up: Counters = field(default_factory=Counters)
    down: Counters = field(default_factory=Counters)

    def to_dict(self) -> dict[str, dict[str, int]]:
        return {UP: asdict(self.up), DOWN: asdict(self.down)}


class _Channel:
    """The fault model of one direction, with its own random stream."""

    def __init__(self, faults: Faults, seed: int, counters: Counters) -> None:
        self.f, self.c = faults, counters
        self.rng = np.random.default_rng(seed)
        self.burst_rng = np.random.default_rng(seed + 1_000_003)  # burst times, own stream
        self.burst = (math.inf, math.inf)  # (start, end) of the next or current burst
        if faults.burst_rate_hz > 0:
            self.burst = self._next_burst(0.0)
        self.held: bytes | None = None
        self.extra_outages: list[tuple[float, float]] = []  # added while running

    def decide(self, data: bytes, t_rel_s: float) -> list[tuple[float, bytes]]:
        """(delay_s, datagram) pairs to send for one received datagram (maybe none)."""
        f, c = self.f, self.c
        c.received += 1
        r = self.rng.random(5)  # a fixed number of draws per datagram keeps runs reproducible
        if any(s <= t_rel_s < s + d for s, d in (*f.outages, *self.extra_outages)):
            c.lost_outage += 1
            return []
        while t_rel_s >= self.burst[1]:
            self.burst = self._next_burst(self.burst[1])
        if self.burst[0] <= t_rel_s:
            c.lost_burst += 1
            return []
        if r[1] < f.loss:
            c.lost_random += 1
            return []
        out: list[bytes] = []
        if self.held is not None:
            out = [data, self.held]
            self.held = None
        elif r[2] < f.reorder:
            self.held = data
            c.reordered += 1
            return []
        else:
            out = [data]
        if r[3] < f.duplicate:
            out.append(data)
            c.duplicated += 1
        delay = f.delay_s + f.jitter_s * r[4]
        return [(delay, d) for d in out]

    def _next_burst(self, after_s: float) -> tuple[float, float]:
        start = after_s + self.burst_rng.exponential(1.0 / self.f.burst_rate_hz)
        return start, start + self.burst_rng.exponential(self.f.burst_mean_s)


class Relay:
    """Start with `start()`; `vehicle_port` is where the vehicle must send."""

    def __init__(self, ground: tuple[str, int], up: Faults = Faults(), down: Faults = Faults(),
                 seed: int = 0, vehicle_port: int = 0, host: str = "127.0.0.1",
                 target_system: int | None = None) -> None:
        self.ground = ground
        self.target_system = target_system
        self.vehicle_sysid: int | None = None  # the system the relay locked onto
        self.stats = RelayStats()
        self._up = _Channel(up, seed * 2 + 1, self.stats.up)
        self._down = _Channel(down, seed * 2 + 2, self.stats.down)
        self._vs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vs.bind((host, vehicle_port))
        self._gs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gs.bind((host, 0))
        self._vehicle_port = int(self._vs.getsockname()[1])
        self._vehicle: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._n = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()

    @property
    def vehicle_port(self) -> int:
        return self._vehicle_port

    @property
    def ground_address(self) -> tuple[str, int]:
        """The relay's own address on the ground's side (the ground's replies arrive here)."""
        host, port = self._gs.getsockname()[:2]
        return str(host), int(port)

    def start(self) -> Relay:
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._vs.close()
        self._gs.close()

    def __enter__(self) -> Relay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start_outage(self, duration_s: float, direction: str = "both") -> None:
        """Drop everything in `direction` ("up", "down" or "both") from now for duration_s
        (math.inf: for good). For faults triggered by what the flight is doing."""
        t = time.monotonic() - self._t0
        for name, ch in (("up", self._up), ("down", self._down)):
            if direction in (name, "both"):
                ch.extra_outages.append((t, duration_s))

    def stats_json(self) -> str:
        return json.dumps({"relay": self.stats.to_dict(), "ground": list(self.ground),
                           "vehicle_port": self.vehicle_port,
                           "vehicle_sysid": self.vehicle_sysid})

    def _run(self) -> None:
        socks = [self._vs, self._gs]
        while not self._stop.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, addr = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, addr)
                except OSError:
                    pass
            wait = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select(socks, [], [], wait)
            except (OSError, ValueError):
                return
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                t_rel = time.monotonic() - self._t0
                control = is_control(data)
                if sock is self._vs:
                    self._lock(data, addr)
                    if control:
                        if self._vehicle is None:  # the lockstep's first marker, before a
                            self._vehicle = addr  # heartbeat made it through the faults
                        self.stats.down.received += 1
                        self.stats.down.lockstep_passed += 1
                        self._push([(0.0, data)], self._gs, self.ground, self.stats.down)
                        continue
                    self._push(self._down.decide(data, t_rel), self._gs, self.ground,
                               self.stats.down)
                elif self._vehicle is None:
                    self.stats.up.received += 1
                    self.stats.up.dropped_no_peer += 1
                elif control:
                    self.stats.up.received += 1
                    self.stats.up.lockstep_passed += 1
                    self._push([(0.0, data)], self._vs, self._vehicle, self.stats.up)
                else:
                    self._push(self._up.decide(data, t_rel), self._vs, self._vehicle,
                               self.stats.up)

    def _lock(self, data: bytes, addr: tuple[str, int]) -> None:
        """Lock onto (or follow) the vehicle from this datagram's autopilot heartbeats;
        count it as foreign if it comes from another address once locked."""
        if addr == self._vehicle:
            return
        for sysid in _autopilot_heartbeats(data):
            if self.vehicle_sysid is None and self.target_system in (None, sysid):
                self.vehicle_sysid = sysid
            if sysid == self.vehicle_sysid:
                self._vehicle = addr
                return
        if self._vehicle is not None:
            self.stats.down.foreign += 1

    def _push(self, sends, sock, addr, counters: Counters) -> None:
        now = time.monotonic()
        for delay, data in sends:
            self._n += 1
            counters.forwarded += 1
            heapq.heappush(self._queue, (now + delay, self._n, sock, data, addr))


def _autopilot_heartbeats(data: bytes) -> list[int]:
    """System ids of the autopilot HEARTBEATs in one datagram (CRC-checked)."""
    parser = protocol.MAVLINK.MAVLink(None)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - bytes that do not parse carry no heartbeat
        return []
    return [m.get_srcSystem() for m in msgs
            if m.get_type() == "HEARTBEAT" and is_autopilot(m)]


def parse_outage(text: str) -> tuple[float, float]:
    """"START,DURATION" in seconds; DURATION "inf" for a permanent outage."""
    start, _, dur = text.partition(",")
    value = (float(start), math.inf if dur.strip() in ("inf", "forever") else float(dur))
    if not all(math.isfinite(v) or v == math.inf for v in value):
        raise ValueError(text)
    return value


_FAULT_KEYS = {f.name for f in fields(Faults)}


def parse_faults(items: list[str]) -> tuple[Faults, Faults]:
    """`--fault DIR:KEY=VALUE` items (the relay's grammar, also a campaign's `relay` list)
    as the (up, down) faults; UsageError naming --fault for a bad item."""
    values: dict[str, dict[str, object]] = {"up": {}, "down": {}}
    for item in items:
        direction, _, rest = item.partition(":")
        key, _, raw = rest.partition("=")
        if direction not in ("up", "down", "both") or not raw:
            raise UsageError("--fault", "DIR:KEY=VALUE with DIR up, down or both", item)
        key = "outages" if key == "outage" else key
        if key not in _FAULT_KEYS:
            keys = sorted(_FAULT_KEYS - {"outages"})
            raise UsageError("--fault", f"a key among {keys} or outage", key)
        try:
            value: object = parse_outage(raw) if key == "outages" else float(raw)
        except ValueError:
            what = "START,DURATION seconds" if key == "outages" else "a number"
            raise UsageError("--fault", f"{key}={what}", raw) from None
        if key != "outages" and not math.isfinite(value):  # type: ignore[arg-type]
            raise UsageError("--fault", f"a finite {key}", raw)
        for d in (("up", "down") if direction == "both" else (direction,)):
            if key == "outages":
                values[d]["outages"] = (*values[d].get("outages", ()), value)  # type: ignore
            else:
                values[d][key] = value
    try:
        return Faults(**values["up"]), Faults(**values["down"])  # type: ignore[arg-type]
    except ValueError as exc:
        raise UsageError("--fault", "valid fault values", str(exc)) from None
