"""`fly --sitl --autopilot ardupilot`: GUIDED instead of OFFBOARD, same mission, same verdict."""

from conftest import run_cli

from ras_mav.record import open_flight


def test_fly_the_ardupilot_persona(tmp_path, paper_path):
    log = tmp_path / "ap.mcap"
    r = run_cli("fly", str(paper_path), "--sitl", "--autopilot", "ardupilot", "--speed", "5",
                "--log", str(log), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "connected: ardupilot vehicle" in r.stdout and "flown verdict: SATISFIED" in r.stdout
    flight = open_flight(log)
    assert flight.metadata["vehicle"]["autopilot"] == "ardupilot"
    heartbeats = [m.data for m in flight.messages.get("/mavlink/rx/HEARTBEAT", [])
                  if m.data.get("autopilot") == 3]
    assert heartbeats
    assert any(h["custom_mode"] == 4 for h in heartbeats)  # GUIDED
    assert any(h["custom_mode"] == 9 for h in heartbeats)  # LAND
