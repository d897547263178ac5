"""The fault campaign's short seeded version: relay, SITL and fly as real processes."""

import json
import subprocess
import sys

from conftest import ROOT


def test_quick_fault_campaign_ends_as_expected(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "faults.py"), "--quick",
                        "--speed", "4", "--json", "--keep", str(tmp_path)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    rows = {row["case"]: row for row in json.loads(r.stdout)}
    assert set(rows) == {"baseline", "loss 20 %", "outage 2 s", "ground SIGKILL"}
    for row in rows.values():
        assert row["truth_safe"], row  # the SITL's truth never entered a box
        assert row["ok"], row
    assert rows["baseline"]["reached_and_stayed"] and rows["baseline"]["fly_exit"] == 0
    assert rows["loss 20 %"]["reached_and_stayed"]
    assert rows["outage 2 s"]["failsafe"] == "yes" and rows["outage 2 s"]["fly_exit"] == 1
    assert "link lost" in rows["outage 2 s"]["fly_said"] or "left" in rows["outage 2 s"]["fly_said"]
    kill = rows["ground SIGKILL"]
    assert kill["failsafe"] == "yes" and kill["log"].startswith("truncated")
    assert r.returncode == 0
