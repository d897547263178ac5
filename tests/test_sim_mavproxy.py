"""MAVProxy flies the SITL, driven through its stdin like a person at the MAV> prompt."""

import queue
import re
import subprocess
import sys
import threading
import time

import pytest

from sim import SitlConfig, SitlServer
from sim.testing import free_udp_port


class MavProxy:
    """A MAVProxy subprocess with a line reader thread; always killed on exit."""

    def __init__(self, port: int, state_dir) -> None:
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self._mark = 0  # expect() looks at every line since the last send()
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "MAVProxy.mavproxy",
                f"--master=udpin:127.0.0.1:{port}",
                f"--state-basedir={state_dir}",
                "--source-system=255",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=state_dir,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, command: str) -> None:
        self._mark = len(self.seen)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float) -> str:
        rx = re.compile(pattern)
        for line in self.seen[self._mark :]:
            if rx.search(line):
                return line
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            if rx.search(line):
                return line
        raise AssertionError(f"MAVProxy never printed {pattern!r}; saw {self.seen[-20:]}")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()  # MAVProxy ignores SIGTERM for seconds; it keeps no state we need
            self.proc.wait(timeout=5)
        self._reader.join(timeout=2)


@pytest.fixture
def sitl_and_proxy(request, tmp_path):
    port = free_udp_port()
    cfg = SitlConfig(listen_port=0, targets=[("127.0.0.1", port)], speed=4.0, **request.param)
    srv = SitlServer(cfg).start()
    proxy = MavProxy(port, tmp_path)
    try:
        yield srv, proxy
    finally:
        proxy.close()
        srv.stop()


@pytest.mark.parametrize("sitl_and_proxy", [{"autopilot": "px4"}], indirect=True)
def test_mavproxy_px4_params_takeoff_land(sitl_and_proxy):
    srv, mp = sitl_and_proxy
    mp.expect(r"Detected vehicle 1:1", 10)
    mp.expect(r"Received \d+ parameters", 10)
    mp.send("param set MPC_XY_VEL_MAX 0.7")
    mp.expect(r"MPC_XY_VEL_MAX", 5)
    assert srv.wait_for(lambda s: srv.params["MPC_XY_VEL_MAX"] == pytest.approx(0.7), 3)
    mp.send("arm throttle")
    mp.expect(r"ARMED", 5)
    # MAVProxy's `mode NAME` cannot encode PX4 main/sub modes; send DO_SET_MODE directly
    mp.send("long DO_SET_MODE 1 4 2")
    mp.expect(r"Mode TAKEOFF", 5)
    mp.expect(r"takeoff complete", 10)
    assert srv.truth().pos_ned_m[2] < -2.3
    mp.send("long DO_SET_MODE 1 4 6")
    mp.expect(r"Mode LAND", 5)
    mp.expect(r"DISARMED", 15)
    truth = srv.truth()
    assert truth.landed and not truth.armed and truth.pos_ned_m[2] == 0.0


@pytest.mark.parametrize("sitl_and_proxy", [{"autopilot": "ardupilot"}], indirect=True)
def test_mavproxy_ardupilot_guided_takeoff_land(sitl_and_proxy):
    srv, mp = sitl_and_proxy
    mp.expect(r"Detected vehicle 1:1", 10)
    mp.send("mode GUIDED")
    mp.expect(r"Mode GUIDED", 5)
    mp.send("arm throttle")
    mp.expect(r"ARMED", 5)
    mp.send("takeoff 2")
    mp.expect(r"NAV_TAKEOFF: ACCEPTED", 5)
    assert srv.wait_for(lambda s: s.pos_ned_m[2] < -1.9, 10)
    mp.send("mode LAND")
    mp.expect(r"Mode LAND", 5)
    mp.expect(r"DISARMED", 15)
    assert not srv.truth().armed
