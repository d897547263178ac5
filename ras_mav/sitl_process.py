"""The built-in SITL as a child process (`python -m sim`): options, start, events, stop.

One place for what `fly --sitl`, replay, the fault and fuzz campaigns and the tests all do:
start the vehicle in its own process (so its physics never shares a GIL with the ground),
wait for its `sitl: ready` line, collect its event lines, and always end it (SIGTERM to its
process group, then SIGKILL).
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ras_mav.errors import LinkError
from ras_mav.forked import ForkedChild, can_fork
from sim.ports import free_port

SIM_COMMAND = ("-m", "sim")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (below the ephemeral range:
    sim/ports.py says why)."""
    return free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (e.g. for the live view)."""
    return free_port(socket.SOCK_STREAM)


@dataclass
class SitlOptions:
    """What a SITL run needs to be reproduced; recorded as the log's `sitl` metadata."""

    speed: float = 1.0
    start_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0
    wind_ne_mps2: tuple[float, float] = (0.0, 0.0)
    gust_mps2: float = 0.0
    noise_pos_m: float = 0.0
    noise_vel_mps: float = 0.0
    lag_s: float = 0.0
    autopilot: str = "px4"
    lockstep: bool = False  # vehicle time only as the ground grants it (speed unused)
    vehicle: str = "px4"  # the SITL's --vehicle: px4 (PX4's controller, the default) or ideal

    @classmethod
    def for_mission(cls, mission, speed: float, autopilot: str = "px4",
                    airborne: bool = False, vehicle: str = "px4") -> SitlOptions:
        """Under the mission's start (on the ground, or hovering at its altitude), with the
        mission's disturbances and seed."""
        d = mission.flight.disturbances
        n, e, down = mission.frame.to_ned(mission.problem.x0[[0, 2]])
        start = (float(n), float(e), float(down) if airborne else 0.0)
        return cls(speed=speed, start_ned_m=start, seed=d.seed,
                   wind_ne_mps2=tuple(d.wind_ne_mps2), gust_mps2=d.gust_mps2,
                   noise_pos_m=d.noise_pos_m, noise_vel_mps=d.noise_vel_mps, lag_s=d.lag_s,
                   autopilot=autopilot, vehicle=vehicle)

    def argv(self) -> list[str]:
        n, e, d = self.start_ned_m
        # KEY=VALUE: a value starting with "-" (a wind from the south) is not an option
        out = ["--speed", f"{self.speed:g}", f"--start={n!r},{e!r},{d!r}",
               "--seed", str(self.seed), "--autopilot", self.autopilot,
               "--vehicle", self.vehicle]
        if self.lockstep:
            out += ["--lockstep"]
        if any(self.wind_ne_mps2):
            out += [f"--wind={self.wind_ne_mps2[0]!r},{self.wind_ne_mps2[1]!r}"]
        if self.gust_mps2:
            out += ["--gust", f"{self.gust_mps2!r}"]
        if self.noise_pos_m:
            out += ["--noise-pos", f"{self.noise_pos_m!r}"]
        if self.noise_vel_mps:
            out += ["--noise-vel", f"{self.noise_vel_mps!r}"]
        if self.lag_s:
            out += ["--lag-s", f"{self.lag_s!r}"]
        return out

    def to_metadata(self) -> dict[str, str]:
        return {"options": json.dumps(self.__dict__)}

    @classmethod
    def from_metadata(cls, meta: dict[str, str]) -> SitlOptions | None:
        try:
            d = json.loads(meta["options"])
            d["start_ned_m"] = tuple(d["start_ned_m"])
            d["wind_ne_mps2"] = tuple(d["wind_ne_mps2"])
            return cls(**d)
        except (KeyError, TypeError, ValueError):
            return None


class SitlProcess:
    """`python -m sim` sending to 127.0.0.1:target_port; use as a context manager."""

    def __init__(self, options: SitlOptions, target_port: int, truth_csv: Path | None = None,
                 extra_args: tuple[str, ...] = (), ready_timeout_s: float = 15.0,
                 command: tuple[str, ...] = SIM_COMMAND, fork: bool = False) -> None:
        self.options = options
        self.argv = [sys.executable, *command, "--listen", "0", "--target",
                     f"127.0.0.1:{target_port}", *options.argv(), *extra_args]
        if truth_csv is not None:
            self.argv += ["--truth-csv", str(truth_csv)]
        self.ready_timeout_s = ready_timeout_s
        self.fork = fork and command == SIM_COMMAND
        self.forked = False  # started by fork (ras_mav/forked.py), not exec
        self.proc: subprocess.Popen[str] | ForkedChild | None = None
        self._reader: threading.Thread | None = None
        self.lines: list[tuple[float, str]] = []  # (monotonic s, line) as printed
        self.port: int | None = None  # the SITL's own UDP port, from its ready line
        self._ready = threading.Event()  # the ready line came, or the output ended
        self.ready_seen = False

    def start(self) -> SitlProcess:
        """Start it (forked from this process with `fork` when it may, else exec'd) and
        wait for its ready line."""
        if self.fork and can_fork():
            from sim.cli import main as sim_main  # imported once per process

            self.proc = ForkedChild(sim_main, self.argv[1 + len(SIM_COMMAND):])
            self.forked = True
        else:
            self.proc = subprocess.Popen(self.argv, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True,
                                         start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self._ready.wait(self.ready_timeout_s) or not self.ready_seen:
            err = ""
            if self._reader is not None and not self._reader.is_alive():
                self.proc.wait(1.0)  # it closed its output: it is ending
            if self.proc.poll() is not None and self.proc.stderr is not None:
                err = (self.proc.stderr.read().strip().splitlines() or [""])[-1]
            self.stop()
            raise LinkError(f"the built-in SITL did not start ({err or 'no ready line'})")
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        for line in self.proc.stdout:  # keep draining so the child never blocks
            line = line.rstrip()
            self.lines.append((time.monotonic(), line))
            if line.startswith("sitl: ready"):
                m = re.search(r"listen=[^:\s]+:(\d+)", line)
                self.port = int(m.group(1)) if m else None
                self.ready_seen = True
                self._ready.set()
        self._ready.set()  # end of output: a child that never got ready ended

    def events(self) -> list[str]:
        """The event texts so far (`sitl: t=12.34s armed` -> "armed")."""
        return [ln.split("s ", 1)[1] for _, ln in list(self.lines) if ln.startswith("sitl: t=")]

    def wait_event(self, text: str, timeout_s: float) -> float | None:
        """Monotonic time of the first line containing `text`, or None after timeout_s."""
        end = time.monotonic() + timeout_s
        while True:
            for t, line in list(self.lines):
                if text in line:
                    return t
            if time.monotonic() >= end:
                return None
            time.sleep(0.02)

    def stop(self, sig: int = signal.SIGTERM) -> int | None:
        """End it (and its process group); returns its exit code."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, sig)
                proc.wait(5.0)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(5.0)
        if self._reader is not None:  # it takes the last lines, then ends at EOF
            self._reader.join(1.0)
        for pipe in (proc.stdout, proc.stderr):
            if pipe is not None:
                try:
                    pipe.close()
                except OSError:
                    pass
        return proc.returncode

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
