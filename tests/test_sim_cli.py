"""`python -m sim` as a user runs it: ready line, events, truth CSV, clean SIGTERM exit."""

import csv
import os
import signal
import subprocess
import sys
import time

from pymavlink import mavutil

from sim.cli import build_parser, config_from_args
from sim.testing import command, free_udp_port

MAV = mavutil.mavlink


def _start(args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "sim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_cli_ready_events_truth_and_sigterm(tmp_path):
    gcs = free_udp_port()
    truth = tmp_path / "truth.csv"
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}", source_system=255)
    proc = _start(
        [
            "--listen",
            "0",
            "--target",
            f"127.0.0.1:{gcs}",
            "--speed",
            "2",
            "--start",
            "1,2,-3",
            "--truth-csv",
            str(truth),
            "--duration",
            "30",
        ]
    )
    try:
        ready = proc.stdout.readline()
        assert ready.startswith("sitl: ready") and f"127.0.0.1:{gcs}" in ready
        assert link.wait_heartbeat(timeout=5) is not None
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert "armed" in proc.stdout.readline()
        time.sleep(1.2)  # truth is flushed at least once a second
        rows = list(csv.reader(truth.open()))
        assert rows[0] == ["t_s", "n", "e", "d", "vn", "ve", "vd", "armed", "mode"]
        assert len(rows) > 20 and [float(x) for x in rows[1][1:4]] == [1.0, 2.0, -3.0]
        assert rows[-1][7] == "1" and rows[-1][8] == "LOITER"
        dt = float(rows[2][0]) - float(rows[1][0])
        assert abs(dt - 0.02) < 1e-3
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
        assert out.strip().splitlines()[-1].startswith("sitl: counters")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=5)
        link.close()


def test_cli_duration_stops_by_itself():
    proc = _start(
        ["--listen", "0", "--target", f"127.0.0.1:{free_udp_port()}", "--duration", "0.5"]
    )
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    lines = out.strip().splitlines()
    assert lines[0].startswith("sitl: ready") and lines[-1].startswith("sitl: counters")


def test_cli_key_file_must_be_private(tmp_path):
    key = tmp_path / "key"
    secret = "ab" * 32
    key.write_text(secret)
    os.chmod(key, 0o644)
    proc = _start(["--listen", "0", "--signing-key-file", str(key), "--duration", "1"])
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 2 and "chmod 600" in err
    assert secret not in out + err
    os.chmod(key, 0o600)
    args = build_parser().parse_args(["--signing-key-file", str(key)])
    assert config_from_args(args).signing_key == bytes.fromhex(secret)


def test_cli_defaults_follow_px4_ports():
    cfg = config_from_args(build_parser().parse_args(["--instance", "2"]))
    assert cfg.resolved_targets() == [("127.0.0.1", 14542), ("127.0.0.1", 14552)]
    assert cfg.resolved_listen_port() == 14582 and cfg.bind_host == "127.0.0.1"
    bad = _start(["--signing-key", "1234"])
    out, err = bad.communicate(timeout=10)
    assert bad.returncode == 2 and "1234" not in out


def test_cli_px4_fidelity_options():
    args = build_parser().parse_args(
        ["--vehicle", "px4", "--takeoff-floor", "--rc", "--gcs-target", "127.0.0.1:14551",
         "--target", "127.0.0.1:14541", "--link-rates", "px4", "--param", "com_obl_rc_act=3",
         "--speed-max", "2"]
    )
    cfg = config_from_args(args)
    assert cfg.vehicle == "px4" and cfg.takeoff_floor and cfg.rc_present
    assert cfg.link_rates == "px4"
    assert cfg.params == {"COM_OBL_RC_ACT": 3.0, "MPC_XY_VEL_MAX": 2.0}
    assert cfg.resolved_links() == [("onboard", [("127.0.0.1", 14541)]),
                                    ("normal", [("127.0.0.1", 14551)])]
    cfg = config_from_args(build_parser().parse_args(["--px4-defaults"]))
    assert (cfg.vehicle, cfg.takeoff_floor, cfg.link_rates) == ("px4", True, "px4")
    cfg = config_from_args(build_parser().parse_args([]))  # PX4's defaults are the defaults
    assert (cfg.vehicle, cfg.takeoff_floor, cfg.link_rates) == ("px4", True, "px4")
    cfg = config_from_args(build_parser().parse_args(
        ["--vehicle", "ideal", "--no-takeoff-floor", "--link-rates", "compat"]))
    assert (cfg.vehicle, cfg.takeoff_floor, cfg.link_rates) == ("ideal", False, "compat")
    for bad, why in ((["--param", "NOPE=1"], "unknown parameter"),
                     (["--param", "COM_OBL_RC_ACT=9"], "expected an integer in [0, 7]"),
                     (["--param", "COM_OBL_RC_ACT=2.5"], "integer"),
                     (["--param", "MPC_XY_P"], "NAME=NUMBER"),
                     (["--vehicle", "real"], "invalid choice")):
        proc = _start(["--listen", "0", "--duration", "1", *bad])
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 2 and why in err, (bad, err)
        assert "Traceback" not in err
        assert err.strip().splitlines()[-1].startswith("sitl: error:")
