"""Fault campaign: fly the paper's mission through the fault-injecting relay, case by case.

    python tools/faults.py                 # every case, speed 2, Markdown table
    python tools/faults.py --quick --json  # a short seeded subset (what the test suite runs)

Each case starts a fresh SITL (`python -m sim`, with its truth CSV), a relay
(`ras_mav.relay.Relay`) between it and the ground, and `ras-mav fly --connect` through the
relay. Faults are given in vehicle seconds and scaled to wall time by the speed factor, so a
case means the same at every speed. Triggered faults (outages, SIGKILL of the ground,
restart of the SITL) start a fixed vehicle time into the plan's stream: after the SITL
reports OFFBOARD and after robust flight's hover that measures the air (HOVER_S).

For every case the table says: did the vehicle's truth (the SITL's own state, not
telemetry) stay out of every box; did it reach and stay (the flown verdict, or the truth's
final state when the ground was killed); did the vehicle fail safe, and should it have; is
the log readable up to the fault; did every process end with a clear message.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ras_mav.errors import LogFormatError  # noqa: E402
from ras_mav.fileio import write_json_atomic  # noqa: E402
from ras_mav.flight.air_estimate import HOVER_S  # noqa: E402
from ras_mav.mission import load_mission  # noqa: E402
from ras_mav.record.reader import open_flight  # noqa: E402
from ras_mav.relay import Faults, Relay  # noqa: E402
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port  # noqa: E402


@dataclass
class Case:
    name: str
    up: Faults = field(default_factory=Faults)  # ground -> vehicle
    down: Faults = field(default_factory=Faults)  # vehicle -> ground
    outage_s: float | None = None  # triggered outage (vehicle s), both directions
    kill: str | None = None  # "ground" (SIGKILL fly) or "sitl" (SIGKILL and restart)
    expect_failsafe: bool = False
    planner: str | None = None  # e.g. "multirate" with contingency
    contingency: bool = False
    fault_after_s: float = 3.0  # vehicle seconds into the stream at which a trigger fires


@dataclass
class Outcome:
    case: str
    fly_exit: int | None
    fly_said: str
    truth_safe: bool
    min_clearance_m: float
    reached_and_stayed: bool
    failsafe: str  # "yes", "no"
    failsafe_expected: bool
    log: str
    processes: str
    ok: bool = False


def cases(quick: bool) -> list[Case]:
    if quick:
        return [
            Case("baseline"),
            Case("loss 20 %", up=Faults(loss=0.2), down=Faults(loss=0.2)),
            Case("outage 2 s", outage_s=2.0, expect_failsafe=True),
            Case("ground SIGKILL", kill="ground", expect_failsafe=True),
        ]
    lossy = [Case(f"loss {p:.0%}", up=Faults(loss=p), down=Faults(loss=p))
             for p in (0.1, 0.2, 0.3)]
    return [
        Case("baseline"),
        *lossy,
        Case("burst loss (0.5/s, 0.2 s)", up=Faults(burst_rate_hz=0.5, burst_mean_s=0.2),
             down=Faults(burst_rate_hz=0.5, burst_mean_s=0.2)),
        Case("delay 50 ms ± 20", up=Faults(delay_s=0.05, jitter_s=0.02),
             down=Faults(delay_s=0.05, jitter_s=0.02)),
        Case("delay 200 ms ± 50", up=Faults(delay_s=0.2, jitter_s=0.05),
             down=Faults(delay_s=0.2, jitter_s=0.05)),
        Case("dup + reorder 5 %", up=Faults(duplicate=0.05, reorder=0.05),
             down=Faults(duplicate=0.05, reorder=0.05)),
        Case("outage 0.5 s", outage_s=0.5),
        Case("outage 2 s", outage_s=2.0, expect_failsafe=True),
        Case("outage permanent", outage_s=math.inf, expect_failsafe=True),
        Case("ground SIGKILL", kill="ground", expect_failsafe=True),
        Case("SITL restart", kill="sitl"),
        Case("outage 2 s, contingency plan", outage_s=2.0, expect_failsafe=True,
             planner="route-lp", contingency=True),
        Case("ground SIGKILL, contingency plan", kill="ground", expect_failsafe=True,
             planner="route-lp", contingency=True),
    ]


def sweep_cases(n: int) -> list[Case]:
    """A permanent outage at n times along the flight, for the default plan and for a
    plan with contingency stops: where can the failsafe's 1 s coast end in a box?"""
    out = []
    for planner, cont in ((None, False), ("route-lp", True)):
        label = "contingency plan" if cont else "default plan"
        for i in range(n):
            t = 1.0 + i * 7.0 / max(1, n - 1)
            out.append(Case(f"outage at {t:.1f} s, {label}", outage_s=math.inf,
                            expect_failsafe=True, planner=planner, contingency=cont,
                            fault_after_s=t))
    return out


def _scaled(f: Faults, speed: float) -> Faults:
    """Vehicle seconds -> wall seconds for the relay."""
    return Faults(**{**asdict(f), "delay_s": f.delay_s / speed, "jitter_s": f.jitter_s / speed,
                     "burst_rate_hz": f.burst_rate_hz * speed,
                     "burst_mean_s": f.burst_mean_s / speed})


def _truth_rows(paths: list[Path]) -> list[dict[str, str]]:
    rows: list[dict[str, str]] = []
    for p in paths:
        if p.exists():
            with p.open() as fh:
                rows += list(csv.DictReader(fh))
    return rows


def run_case(case: Case, mission_path: Path, speed: float, seed: int, work: Path) -> Outcome:
    work.mkdir(parents=True, exist_ok=True)
    text = mission_path.read_text()
    if case.planner:
        text, n = re.subn(r"^\[planner\][^\n]*\n", f'[planner]\nname = "{case.planner}"\n',
                          text, count=1, flags=re.M)
        if n != 1:
            raise ValueError(f"{mission_path}: no [planner] table to switch to {case.planner}")
        if case.contingency:
            text += f"\n[planner.{case.planner}]\ncontingency = true\n"
    mission_file = work / "mission.toml"
    mission_file.write_text(text)
    mission = load_mission(mission_file)
    if not mission.frame.explicit:
        raise SystemExit(f"{mission_path}: fly --connect needs an explicit [frame]")
    ne = mission.frame.to_ned(mission.problem.x0[[0, 2]])[:2]
    gcs = free_udp_port()
    relay = Relay(("127.0.0.1", gcs), _scaled(case.up, speed), _scaled(case.down, speed),
                  seed=seed).start()
    stats_file = work / "relay.json"
    truths = [work / "truth.csv"]
    options = SitlOptions(speed=speed, start_ned_m=(float(ne[0]), float(ne[1]), 0.0), seed=seed)
    sitl = SitlProcess(options, relay.vehicle_port, truths[0]).start()
    stop_stats = threading.Event()

    def write_stats() -> None:
        while not stop_stats.is_set():
            write_json_atomic(stats_file, relay.stats.to_dict())
            time.sleep(0.2)

    write_json_atomic(stats_file, relay.stats.to_dict())  # there before fly checks --attach
    threading.Thread(target=write_stats, daemon=True).start()
    log = work / "flight.mcap"
    fly = subprocess.Popen(
        [sys.executable, "-m", "ras_mav", "fly", str(mission_file), "--connect",
         f"udpin:127.0.0.1:{gcs}", "--speed", f"{speed:g}", "--log", str(log), "--attach",
         str(stats_file), "--json", "--failsafe-hold"],  # brake-and-hold on stream loss
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        start_new_session=True)
    fault_at: float | None = None
    sitl_exits: list[int | None] = []
    t_off = sitl.wait_event("mode OFFBOARD", 60.0)
    if t_off is not None and (case.outage_s is not None or case.kill):
        into_stream_s = case.fault_after_s + HOVER_S  # the air is measured before the stream
        time.sleep(max(0.0, t_off + into_stream_s / speed - time.monotonic()))
        fault_at = time.monotonic()
        if case.outage_s is not None:
            relay.start_outage(case.outage_s / speed if math.isfinite(case.outage_s)
                               else math.inf)
        elif case.kill == "ground":
            os.killpg(fly.pid, signal.SIGKILL)
        elif case.kill == "sitl":
            sitl_exits.append(sitl.stop(signal.SIGKILL))
            truths.append(work / "truth-restarted.csv")
            sitl = SitlProcess(options, relay.vehicle_port, truths[-1]).start()
    try:
        out, err = fly.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(fly.pid, signal.SIGKILL)
        out, err = fly.communicate()
    if case.kill == "ground":
        sitl.wait_event("failsafe", 10.0)
        time.sleep(3.0 / speed + 0.5)  # let it brake to rest
    sitl_exits.append(sitl.stop())
    stop_stats.set()
    relay.stop()
    return _judge(case, mission, fly.returncode, out, err, log, truths, sitl, sitl_exits,
                  fault_at)


def _judge(case, mission, fly_exit, out, err, log, truths, sitl, sitl_exits, fault_at):
    problem, frame = mission.problem, mission.frame
    rows = _truth_rows(truths)
    import numpy as np

    pos = np.array([[float(r["n"]), float(r["e"])] for r in rows]) if rows else np.zeros((0, 2))
    xy = frame.from_ned(pos) if len(pos) else pos
    clear = min((float(np.min(b.distances(xy))) for b in problem.unsafe), default=math.inf) \
        if len(xy) else math.inf
    safe = clear > 0.0
    result = None
    for line in out.splitlines()[::-1]:
        if line.startswith("{"):
            try:
                result = json.loads(out[out.index("{"):])
            except json.JSONDecodeError:
                result = None
            break
    said = (result or {}).get("reason") or (err.strip().splitlines() or ["(nothing)"])[-1]
    if fly_exit == -signal.SIGKILL:
        said = "killed (SIGKILL)"
    if result and result.get("verdict") is not None:
        reached = bool(result["verdict"].get("ok"))
    else:
        last = rows[-1] if rows else None
        tb = problem.target.box
        reached = bool(last) and bool(tb.contains(*frame.from_ned(
            np.array([float(last["n"]), float(last["e"])]))))
    failsafe = any("failsafe" in line for _, line in sitl.lines)
    try:
        flight = open_flight(log)
        if flight.truncated:
            lost = "?"
            if fault_at is not None and flight.truncated_after_ns is not None:
                last_wall = flight.truncated_after_ns / 1e9
                lost = f"{max(0.0, time.time() - (time.monotonic() - fault_at) - last_wall):.2f}"
            log_state = f"truncated, {lost} s before the kill lost"
        else:
            relay_att = "relay.json" in flight.attachments
            log_state = "complete" + (", relay counters attached" if relay_att else "")
    except LogFormatError as exc:
        log_state = f"unreadable: {exc}"
    procs = f"fly exit {fly_exit}, sitl exit {','.join(str(c) for c in sitl_exits)}"
    expected_exit = {"ground": (-signal.SIGKILL,)}.get(case.kill or "", (0, 1))
    ok = (safe and fly_exit in expected_exit and not log_state.startswith("unreadable")
          and (failsafe == case.expect_failsafe or case.kill == "sitl")
          and all(c == 0 for c in sitl_exits[-1:]))
    return Outcome(case.name, fly_exit, said, bool(safe), float(clear * frame.m_per_unit),
                   bool(reached), "yes" if failsafe else "no", case.expect_failsafe, log_state,
                   procs, bool(ok))


def markdown(rows: list[Outcome]) -> str:
    head = ("| case | truth out of every box (min clearance) | reached and stayed | failsafe "
            "(expected) | fly ended with | log | processes | as expected |\n"
            "|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r.case} | {'yes' if r.truth_safe else '**NO**'} ({r.min_clearance_m:.3f} m) | "
            f"{'yes' if r.reached_and_stayed else 'no'} | {r.failsafe} "
            f"({'yes' if r.failsafe_expected else 'no'}) | {r.fly_said} | {r.log} | "
            f"{r.processes} | {'yes' if r.ok else '**no**'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", default=str(ROOT / "missions" / "paper-framed.toml"))
    ap.add_argument("--speed", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="a short seeded subset")
    ap.add_argument("--only", help="run the cases whose name contains this")
    ap.add_argument("--sweep", type=int, metavar="N",
                    help="instead: a permanent outage at N times along the flight, default "
                    "plan and contingency plan")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--keep", help="keep the work files in this folder")
    args = ap.parse_args(argv)
    pool = sweep_cases(args.sweep) if args.sweep else cases(args.quick)
    chosen = [c for c in pool if not args.only or args.only in c.name]
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="ras-mav-faults-"))
    rows = []
    for i, case in enumerate(chosen):
        t0 = time.monotonic()
        row = run_case(case, Path(args.mission), args.speed, args.seed, base / f"case{i:02d}")
        rows.append(row)
        if not args.json:
            print(f"{case.name}: {'as expected' if row.ok else 'NOT as expected'} "
                  f"({time.monotonic() - t0:.1f} s)", file=sys.stderr)
    if args.json:
        print(json.dumps([asdict(r) for r in rows], indent=1))
    else:
        print(f"Fault campaign: {Path(args.mission).name}, speed {args.speed:g}, "
              f"seed {args.seed}; faults in vehicle seconds.\n")
        print(markdown(rows))
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
