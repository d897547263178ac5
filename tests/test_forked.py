"""ForkedChild (a child forked from this process, running a function) and the SITL started by
fork: its output, exit codes, process group, the one-thread rule, and no process left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from ras_mav.forked import ForkedChild, can_fork
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port


def _talk(argv: list[str]) -> int:
    print("out", *argv)
    print("err", file=sys.stderr)
    return int(argv[0])


def _raise(argv: list[str]) -> int:
    raise ValueError("boom")


def _exits_with(argv: list[str]) -> int:
    sys.exit(int(argv[0]))


def _sleep(argv: list[str]) -> int:
    time.sleep(30)
    return 0


def test_child_output_and_exit_codes():
    child = ForkedChild(_talk, ["3", "b"])
    assert child.stdout is not None and child.stderr is not None
    assert child.stdout.read() == "out 3 b\n" and child.stderr.read() == "err\n"
    assert child.wait(10) == 3 and child.poll() == 3
    child = ForkedChild(_raise, [])
    assert child.wait(10) == 1
    assert child.stderr is not None and "ValueError: boom" in child.stderr.read()
    assert ForkedChild(_exits_with, ["4"]).wait(10) == 4


def test_child_has_its_own_process_group_and_ends_by_signal():
    child = ForkedChild(_sleep, [])
    assert os.getpgid(child.pid) == child.pid != os.getpgid(0)
    with pytest.raises(subprocess.TimeoutExpired):
        child.wait(0.1)
    os.killpg(child.pid, signal.SIGTERM)
    assert child.wait(10) == -signal.SIGTERM
    with pytest.raises(ProcessLookupError):
        os.kill(child.pid, 0)


def test_no_fork_while_another_thread_runs():
    assert can_fork()
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not can_fork()
        with pytest.raises(RuntimeError, match="more than one thread"):
            ForkedChild(_talk, ["0"])
        # SitlProcess then starts `python -m sim` instead
        sitl = SitlProcess(SitlOptions(lockstep=True), free_udp_port(), fork=True)
        with sitl:
            assert not sitl.forked and isinstance(sitl.proc, subprocess.Popen)
    finally:
        stop.set()
        t.join()


def test_forked_sitl_starts_fast_and_stops_cleanly(tmp_path):
    truth = tmp_path / "truth.csv"
    sitl = SitlProcess(SitlOptions(lockstep=True), free_udp_port(), truth, fork=True)
    t0 = time.monotonic()
    sitl.start()
    started_s = time.monotonic() - t0
    try:
        assert sitl.forked and isinstance(sitl.proc, ForkedChild) and sitl.port
        assert any("lockstep=on" in line for _, line in sitl.lines)
        assert started_s < 5.0  # no interpreter start (about 10 ms here)
    finally:
        code = sitl.stop()
    assert code == 0
    assert sitl.lines[-1][1].startswith("sitl: counters")  # its last words were read
    assert truth.read_text().startswith("t_s,n,e,d")
    assert sitl.proc is not None
    with pytest.raises(ProcessLookupError):
        os.kill(sitl.proc.pid, 0)


def test_a_forked_sitl_that_cannot_start_is_one_error(tmp_path):
    """A child that ends before its ready line fails at once, with its last stderr line."""
    from ras_mav.errors import LinkError

    sitl = SitlProcess(SitlOptions(), free_udp_port(), fork=True,
                       extra_args=("--physics-hz", "-1"))
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="did not start.*physics-hz"):
        sitl.start()
    assert time.monotonic() - t0 < 5.0 and sitl.forked
