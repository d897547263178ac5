"""Honest logs: a write error in the recorder (disk full, file-size limit, the file removed)
never passes silently. The flight carries on to its normal end; `fly` then says
`log incomplete: <reason>; last complete data at t = ... s`, --json has "log_ok": false,
and the exit status is 1. Everything before the failure stays readable."""

from __future__ import annotations

import json
import os
import re
import resource
import subprocess
import sys
import time

import pytest
from conftest import ROOT

from ras_mav.record import Recorder, open_flight
from ras_mav.record import schemas as S

PAPER = str(ROOT / "missions" / "paper.toml")


def _fly(log, *extra, preexec=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ras_mav", "fly", PAPER, "--sitl", "--speed",
                           "10", "--log", str(log), *extra], capture_output=True, text=True,
                          timeout=180, preexec_fn=preexec)


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 450 kB tmpfs (the whole log is about 740 kB); skipped where mounting is refused,
    the file-size-limit test below covers the same path everywhere."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=450k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_full_disk_mid_flight_is_reported(tiny_tmpfs):
    log = tiny_tmpfs / "f.mcap"
    r = _fly(log)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    # the flight went on to its normal end (the spec verdict can suffer from CPU load only)
    assert "flight: completed:" in r.stdout and "landed and disarmed" in r.stdout, r.stdout
    m = re.search(r"log incomplete: No space left on device \(ENOSPC\); last complete data "
                  r"at t = ([0-9.]+) s (\(setpoint stream time|after the log started)", r.stdout)
    assert m, r.stdout
    # what is in the file is readable, cut, and ends where fly said
    from ras_mav.analyze import report

    flight = open_flight(log)
    assert flight.truncated and flight.states.t_s.size > 0
    if m.group(2).startswith("(setpoint"):  # the disk filled while streaming
        assert report.analyze(flight).truncated_from_s() == pytest.approx(float(m.group(1)),
                                                                          abs=0.3)
    else:  # before the stream (PX4's onboard link sends 100 Hz ATTITUDE until preflight)
        first_ns = min(msgs[0].log_time_ns for msgs in flight.messages.values() if msgs)
        cut_s = (flight.truncated_after_ns - first_ns) / 1e9
        # fly counts from the recorder's start; never more than the file holds
        assert 0 < float(m.group(1)) <= cut_s + 0.3, (m.group(1), cut_s)


def _limit_file_size() -> None:
    # CPython ignores SIGXFSZ, so a write past the limit fails with EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))


def test_file_size_limit_mid_flight_is_reported_in_json(tmp_path):
    log = tmp_path / "f.mcap"
    r = _fly(log, "--json", preexec=_limit_file_size)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    out = json.loads(r.stdout[r.stdout.index("{"):])
    assert out["completed"] is True  # the flight itself went on to its end
    assert out["log_ok"] is False
    assert out["log_error"].startswith("File too large (EFBIG); last complete data at t = ")
    assert log.stat().st_size <= 150_000
    assert open_flight(log).truncated


def test_a_good_log_says_so_in_json(tmp_path):
    from conftest import run_cli

    r = run_cli("fly", PAPER, "--sitl", "--speed", "10", "--log", str(tmp_path / "f.mcap"),
                "--json", timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout[r.stdout.index("{"):])
    assert out["log_ok"] is True and out["log_error"] is None


def test_recorder_on_a_full_device_reports_not_a_traceback(capfd):
    rec = Recorder("/dev/full", flush_interval_s=0.05).start()
    for i in range(200):
        rec.message(S.PHASE, {"t_mono_ns": i, "phase": "x" * 100, "detail": ""})
    time.sleep(0.3)
    assert rec.failure == "No space left on device (ENOSPC)"
    rec.message(S.PHASE, {"t_mono_ns": 1, "phase": "after", "detail": ""})  # still no raise
    rec.close()
    assert not rec.ok and rec.last_complete_t_s >= 0.0
    assert "Traceback" not in capfd.readouterr().err


def test_removed_log_file_is_noticed(tmp_path):
    path = tmp_path / "f.mcap"
    rec = Recorder(path, flush_interval_s=0.05).start()
    rec.message(S.PHASE, {"t_mono_ns": time.monotonic_ns(), "phase": "one", "detail": ""})
    time.sleep(0.3)
    assert rec.ok and rec.last_complete_t_s > 0.0
    kept = rec.last_complete_t_s
    os.unlink(path)
    rec.message(S.PHASE, {"t_mono_ns": time.monotonic_ns(), "phase": "two", "detail": ""})
    time.sleep(0.3)
    rec.close()
    assert rec.failure == "the log file was removed or replaced while writing"
    assert rec.last_complete_t_s == pytest.approx(kept)


class _Collect:
    def __init__(self) -> None:
        self.topics: list[str] = []

    def publish(self, topic: str, schema_name: str, data: bytes, log_time_ns: int) -> None:
        json.loads(data)
        self.topics.append(topic)


def test_sinks_keep_getting_messages_after_a_write_error():
    sink = _Collect()
    rec = Recorder("/dev/full", flush_interval_s=0.05)
    rec.add_sink(sink)
    rec.start()
    for i in range(50):
        rec.message(S.PHASE, {"t_mono_ns": i, "phase": "x" * 200, "detail": ""})
    time.sleep(0.3)
    rec.message(S.VEHICLE_POSE, {"timestamp": S.stamp(1), "frame_id": S.NED_FRAME,
                                 "pose": S.pose([1.0, 2.0, -3.0])})
    rec.close()
    assert rec.failure is not None
    assert sink.topics.count(S.PHASE) == 50 and sink.topics[-2:] == [S.VEHICLE_POSE, S.TF]
