"""`ras-mav replay` against fresh SITL processes on 127.0.0.1: re-fly and reproduce."""

from __future__ import annotations

import json

import pytest

from ras_mav.analyze import replay, report
from ras_mav.record import open_flight
from ras_mav.sitl_process import SitlProcess, free_udp_port
from tests.conftest import ROOT, run_cli


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    mission = ROOT / "missions" / "paper.toml"  # plans with its own 0.1 margin
    log = d / "orig.mcap"
    # speed 5, not 10: at 10 the ground streams at 500 Hz of wall time, which a loaded CI
    # machine cannot always hold (setpoints skipped, the flight aborted)
    r = run_cli("fly", str(mission), "--sitl", "--speed", "5", "--log", str(log), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return log


def test_replay_sitl_check_reproduces_the_flight(flight, tmp_path):
    """re-flown on a fresh seeded SITL: the two flown tracks agree within REPLAY_TOL_M."""
    new = tmp_path / "again.mcap"
    r = run_cli("replay", str(flight), "--sitl", "--check", "--log", str(new), "--json",
                timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout)
    assert out["check"]["ok"] and out["check"]["max_m"] <= replay.REPLAY_TOL_M
    assert out["check"]["compared_s"] > 8.0
    orig, again = open_flight(flight), open_flight(new)
    assert out["frames_sent"] == sum(1 for f in orig.frames if f.direction == "tx")
    # byte for byte the same frames went out, and the new log is a flight log in its own right
    assert [f.raw for f in again.frames if f.direction == "tx"] == \
        [f.raw for f in orig.frames if f.direction == "tx"]
    rep = report.analyze(again)
    assert rep.ok and len(again.setpoints.t_s) == len(orig.setpoints.t_s)


def test_replay_to_url_records_a_new_log(flight, tmp_path):
    """--to udpin:... with a SITL started by hand; the new log analyses like the original."""
    port = free_udp_port()
    orig = open_flight(flight)
    opts = replay.sitl_options_of(orig, 0.5)
    new = tmp_path / "to.mcap"
    with SitlProcess(opts, port):
        r = run_cli("replay", str(flight), "--to", f"udpin:127.0.0.1:{port}", "--speed", "0.5",
                    "--log", str(new), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "replay:" in r.stdout
    dev = replay.deviation(orig, open_flight(new))
    assert dev.ok, dev


def test_replay_bad_input_is_one_line(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_text("no")
    r = run_cli("replay", str(bad), "--sitl")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = run_cli("replay", str(bad), "--to", "nonsense://x")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
