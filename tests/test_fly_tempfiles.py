"""fly's temporary log `.NAME.ras-mav-PID.<random>.part`: a later fly removes a stale one.

A ground killed before its vehicle first answers leaves its temporary log behind. The next
`fly` to the same log name removes those older than a minute whose process is gone, and
leaves alone a fresh one, a live process's one, another log's and anything not ras-mav's.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from ras_mav.sitl_process import free_udp_port
from tests.test_fly import _mission, run_fly


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait(10)
    return proc.pid


def _temp(folder, log_name: str, pid: int, age_s: float, tag: str = "ras-mav-"):
    path = folder / f".{log_name}.{tag}{pid}.{int(age_s):08d}.part"
    path.write_bytes(b"partial")
    then = time.time() - age_s
    os.utime(path, (then, then))
    return path


def test_a_later_fly_removes_stale_temporary_logs(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    dead = _dead_pid()
    stale = _temp(logs, "f.mcap", dead, 120)
    fresh = _temp(logs, "f.mcap", dead, 5)
    live = _temp(logs, "f.mcap", os.getpid(), 120)
    other_log = _temp(logs, "g.mcap", dead, 120)
    not_ours = _temp(logs, "f.mcap", dead, 120, tag="")
    mission = _mission(tmp_path, """
        [frame]
        m_per_unit = 1.0
        origin_ned_m = [0.0, 0.0]
        alt_m = 2.0
    """, "framed.toml")
    r = run_fly(str(mission), "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "--timeout",
                "0.5", "--log", str(logs / "f.mcap"))
    assert r.returncode == 1 and "no heartbeat" in r.stderr  # no vehicle: the flight failed
    assert not stale.exists()
    assert fresh.exists() and live.exists() and other_log.exists() and not_ours.exists()
    left = sorted(p.name for p in logs.iterdir())
    assert left == sorted([fresh.name, live.name, other_log.name, not_ours.name, "f.mcap"])
