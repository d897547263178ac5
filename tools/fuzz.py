"""Hostile input during a flight: seeded fuzz at the SITL and at the ground's port.

    python tools/fuzz.py                    # 100,000 datagrams in each of the two runs
    python tools/fuzz.py --count 6000 --json

Two runs of the paper's mission, `ras-mav fly --connect` to a `python -m sim`, while a
fuzzer (`sim.fuzz.hostile_datagrams`) sends half of its datagrams to the vehicle's port and
half to the ground's:
- **signed**: both sides sign (`--signing-key-file`) and every kind of hostile frame is sent,
  including well-formed commands from a stranger (disarm, land, mode changes, setpoints);
- **unsigned**: no signing, and only frames a vehicle must reject on their own (malformed,
  bad CRC, wrong length, unknown ids, NaN/inf/huge setpoints, other sysids, unknown
  commands); well-formed commands from a stranger are obeyed by PX4 too, which is what
  signing is for.
For each run: the flight completes and its flown verdict holds, the SITL's truth never
enters a box, the vehicle's mode sequence is the ground's own, and the counts of rejected
frames on each side (the SITL's counters, BAD_DATA frames in the ground's flight log).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ras_mav.mission import load_mission  # noqa: E402
from ras_mav.record.reader import open_flight  # noqa: E402
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port  # noqa: E402
from sim.fuzz import KINDS, MALFORMED_KINDS, hostile_datagrams  # noqa: E402

_ACCEPTED = ("t", "steps", "rx_datagrams", "rx_frames", "commands", "setpoints")
GROUND_MODES = ["mode TAKEOFF", "mode LOITER", "mode OFFBOARD", "mode LAND"]  # fly's own


def fuzz_run(signed: bool, count: int, seed: int, speed: float, work: Path) -> dict:
    work.mkdir(parents=True, exist_ok=True)
    mission_file = ROOT / "missions" / "paper-framed.toml"
    mission = load_mission(mission_file)
    ne = mission.frame.to_ned(mission.problem.x0[[0, 2]])[:2]
    gcs = free_udp_port()
    key_args: list[str] = []
    if signed:
        key = work / "key.hex"
        key.write_text(np.random.default_rng(seed + 99).bytes(32).hex())
        os.chmod(key, 0o600)
        key_args = ["--signing-key-file", str(key)]
    truth = work / "truth.csv"
    options = SitlOptions(speed=speed, start_ned_m=(float(ne[0]), float(ne[1]), 0.0))
    sitl = SitlProcess(options, gcs, truth, extra_args=tuple(key_args)).start()
    port = sitl.port
    kinds = KINDS if signed else MALFORMED_KINDS
    frames = [d for _, d in hostile_datagrams(np.random.default_rng(seed), count, kinds=kinds)]
    sent = {"vehicle": 0, "ground": 0}
    stop = threading.Event()

    def fuzz() -> None:
        # From arming on, paced to spread over the flight (about 15 vehicle seconds of it).
        while not stop.is_set() and "armed" not in sitl.events():
            time.sleep(0.01)
        t0, rate = time.monotonic(), count / (15.0 / speed)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i, data in enumerate(frames):
                if stop.is_set():
                    return
                # alternate sides, shifted each cycle of kinds, so every kind reaches both
                side = "vehicle" if (i + i // len(kinds)) % 2 == 0 else "ground"
                s.sendto(data, ("127.0.0.1", port if side == "vehicle" else gcs))
                sent[side] += 1
                if i % 20 == 19:
                    time.sleep(max(0.0, t0 + i / rate - time.monotonic()))

    log = work / "flight.mcap"
    fly = subprocess.Popen(
        [sys.executable, "-m", "ras_mav", "fly", str(mission_file), "--connect",
         f"udpin:127.0.0.1:{gcs}", "--speed", f"{speed:g}", "--log", str(log), "--json",
         *key_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        start_new_session=True)
    fuzzer = threading.Thread(target=fuzz, daemon=True)
    fuzzer.start()
    try:
        out, err = fly.communicate(timeout=600)
    except subprocess.TimeoutExpired:
        os.killpg(fly.pid, signal.SIGKILL)
        out, err = fly.communicate()
    stop.set()
    fuzzer.join()
    sitl.stop()
    last = sitl.lines[-1][1] if sitl.lines else ""
    counters = dict(re.findall(r"(\w+)=(\d+)", last))
    events = sitl.events()
    modes = [e for e in events if e.startswith("mode ")]
    result = json.loads(out[out.index("{"):]) if "{" in out else {}
    flight = open_flight(log)
    bad_ground = sum(1 for f in flight.frames if f.direction == "rx" and not f.crc_ok)
    import csv

    with truth.open() as fh:
        pos = np.array([[float(r["n"]), float(r["e"])] for r in csv.DictReader(fh)])
    xy = mission.frame.from_ned(pos)
    clearance = min(float(np.min(b.distances(xy))) for b in mission.problem.unsafe)
    unexpected_modes = [m for m in modes if m not in GROUND_MODES]
    arms = events.count("armed")
    ok = (fly.returncode == 0 and bool(result.get("verdict", {}).get("ok"))
          and clearance > 0 and not unexpected_modes and arms == 1)
    return {
        "run": "signed" if signed else "unsigned",
        "datagrams": sent["vehicle"] + sent["ground"],
        "to_vehicle": sent["vehicle"],
        "to_ground": sent["ground"],
        "kinds": len(kinds),
        "fly_exit": fly.returncode,
        "flown_ok": bool(result.get("verdict", {}).get("ok")),
        "fly_said": result.get("reason", (err.strip().splitlines() or [""])[-1]),
        "fly_stderr_tail": err.strip().splitlines()[-6:],
        "truth_min_clearance_m": clearance,
        "modes": modes,
        "armings": arms,
        "sitl_rejected": {k: int(v) for k, v in counters.items() if k not in _ACCEPTED},
        "sitl_accepted": {k: int(v) for k, v in counters.items() if k in _ACCEPTED},
        "sitl_rx_datagrams": int(counters.get("rx_datagrams", 0)),
        "ground_bad_frames_logged": bad_ground,
        "ok": ok,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=100_000, help="datagrams per run")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--only", choices=["signed", "unsigned"])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    base = Path(tempfile.mkdtemp(prefix="ras-mav-fuzz-"))
    runs = [s for s in (True, False) if args.only in (None, "signed" if s else "unsigned")]
    rows = [fuzz_run(s, args.count, args.seed, args.speed, base / ("signed" if s else "unsigned"))
            for s in runs]
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print("| run | datagrams (vehicle / ground) | flight | flown verdict | truth min "
              "clearance | modes | SITL rejected | ground BAD_DATA logged |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            rej = ", ".join(f"{k} {v}" for k, v in sorted(r["sitl_rejected"].items()) if v)
            print(f"| {r['run']} | {r['datagrams']} ({r['to_vehicle']} / {r['to_ground']}) | "
                  f"exit {r['fly_exit']}: {r['fly_said']} | "
                  f"{'holds' if r['flown_ok'] else 'FAILS'} | {r['truth_min_clearance_m']:.3f} m | "
                  f"{' → '.join(m[5:] for m in r['modes'])} | {rej} | "
                  f"{r['ground_bad_frames_logged']} |")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
