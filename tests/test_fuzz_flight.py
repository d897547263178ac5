"""Hostile input during a real flight (the short seeded version of tools/fuzz.py)."""

import json
import subprocess
import sys

from conftest import ROOT


def test_fuzz_during_a_flight_changes_nothing(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "fuzz.py"), "--count", "4000",
                        "--speed", "4", "--json"], capture_output=True, text=True, timeout=300,
                       cwd=ROOT)
    rows = {row["run"]: row for row in json.loads(r.stdout)}
    assert set(rows) == {"signed", "unsigned"}
    for row in rows.values():
        why = (row["run"], row["fly_said"], row.get("fly_stderr_tail"))
        assert row["fly_exit"] == 0 and row["flown_ok"], why
        assert row["truth_min_clearance_m"] > 0 and row["armings"] == 1, row
        assert row["modes"][-2:] == ["mode OFFBOARD", "mode LAND"], row
        assert row["datagrams"] >= 3000 and row["to_ground"] > 1000, row
        assert row["ground_bad_frames_logged"] > 500, row
        rejected = row["sitl_rejected"]
        for name in ("bad_crc", "truncated", "unknown_msgid", "bad_prefix"):
            assert rejected.get(name, 0) > 50, (name, row)
    assert rows["signed"]["sitl_rejected"]["unsigned_rejected"] > 300
    assert rows["unsigned"]["sitl_rejected"]["bad_setpoint"] > 50
    assert rows["unsigned"]["sitl_rejected"]["not_for_us"] > 50
    assert r.returncode == 0
