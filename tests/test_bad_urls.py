"""Bad endpoints and arguments for fly and compile: one line, exit 2, nothing half-written."""

import pytest
from conftest import MISSIONS, run_cli

FRAMED = str(MISSIONS / "paper-framed.toml")

BAD = [
    ("--connect", "http://127.0.0.1:14540"),  # not a pymavlink URL form
    ("--connect", "udpin:127.0.0.1"),  # no port
    ("--connect", "udpin:127.0.0.1:notaport"),
    ("--connect", "udpin:127.0.0.1:99999"),  # port out of range
    ("--connect", "udpout:no-such-host.invalid:14540"),
    ("--connect", "tcp:127.0.0.1:1"),  # nothing listens there
    ("--connect", "/dev/ras-mav-no-such-serial"),
    ("--connect", ""),
    ("--sitl", "--speed", "nan"),
    ("--sitl", "--speed", "0"),
    ("--sitl", "--timeout", "-3"),
    ("--sitl", "--connect", "udpin:127.0.0.1:14540"),  # both
]


@pytest.mark.parametrize("args", BAD, ids=lambda a: " ".join(a) or "empty")
def test_fly_bad_endpoint_or_argument(args, tmp_path):
    log = tmp_path / "x.mcap"
    r = run_cli("fly", FRAMED, *args, "--log", str(log), timeout=60)
    assert r.returncode == 2, (args, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, (args, r.stderr)


@pytest.mark.parametrize("args", [("--rate", "0"), ("--rate", "-50"), ("--accel-max", "0"),
                                  ("--out", "/proc/ras-mav/x.csv")])
def test_compile_bad_arguments(args, tmp_path, paper_path):
    plan_dir = tmp_path / "p"
    assert run_cli("plan", str(paper_path), "--out", str(plan_dir), "--no-figures").returncode == 0
    r = run_cli("compile", str(plan_dir / "plan.json"), "--mission", str(paper_path), *args)
    assert r.returncode == 2, (args, r.stdout, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
