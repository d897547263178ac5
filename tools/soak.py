"""Soak: fly and analyze the paper's mission again and again in one process, watching leaks.

    python tools/soak.py                       # at least 30 min of accelerated flight
    python tools/soak.py --flight-min 2 --json # a short version

Each loop starts the built-in SITL (a child process, at `--speed`), flies the mission with
the library (`open_link`, `Recorder`, `executive.fly`), stops the SITL, reads the log back
and analyses it (`ras-mav analyze` in-process). It reports this process's RSS, threads and
open file descriptors at the start and at the end, any child process left running, and,
per flight, whether every frame the link saw and every message the recorder wrote is in the
log (no lost records).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import io
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ras_mav.cli.main import main as cli_main  # noqa: E402
from ras_mav.executive import fly  # noqa: E402
from ras_mav.link.transport import open_link  # noqa: E402
from ras_mav.mission import load_mission  # noqa: E402
from ras_mav.planning import solve_mission  # noqa: E402
from ras_mav.record import Recorder, open_flight  # noqa: E402
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port  # noqa: E402


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def children() -> list[int]:
    me, out = os.getpid(), []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                stat = Path(f"/proc/{pid}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == me:
                out.append(int(pid))
    return out


def one_flight(mission, plan, speed: float, log: Path) -> dict:
    port = free_udp_port()
    with SitlProcess(SitlOptions.for_mission(mission, speed), port):
        rec = Recorder(log).start()
        link = open_link(f"udpin:127.0.0.1:{port}", tap=rec.frame)
        try:
            result = fly(mission, plan, link, rec, speed=speed)
        finally:
            link.close()
            rec.close()
    flight = open_flight(log)
    frames_seen = link.rx_count + link.tx_count
    messages_read = sum(len(v) for v in flight.messages.values())
    with contextlib.redirect_stdout(io.StringIO()):
        analyze_exit = cli_main(["analyze", str(log), "--json"])
    return {"ok": result.ok, "reason": result.reason, "flight_time_s": result.flight_time_s,
            "frames_seen": frames_seen, "frames_logged": len(flight.frames),
            "messages_written": rec.messages_written, "messages_read": messages_read,
            "analyze_exit": analyze_exit, "truncated": flight.truncated}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", default=str(ROOT / "missions" / "paper.toml"))
    ap.add_argument("--speed", type=float, default=20.0)
    ap.add_argument("--flight-min", type=float, default=30.0,
                    help="stop after this much vehicle flight time (minutes)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    mission = load_mission(args.mission)
    plan = solve_mission(mission).plan
    assert plan is not None
    work = Path(tempfile.mkdtemp(prefix="ras-mav-soak-"))
    log = work / "flight.mcap"
    start = {"rss_mb": rss_mb(), "threads": threading.active_count(), "fds": open_fds()}
    rss_after_first = None
    flights, flown_s, t0 = [], 0.0, time.monotonic()
    while flown_s < args.flight_min * 60.0:
        row = one_flight(mission, plan, args.speed, log)
        gc.collect()
        row["rss_mb"] = rss_mb()
        flights.append(row)
        flown_s += row["flight_time_s"] + 10.0  # + takeoff, go to start, land (about 10 s)
        if rss_after_first is None:
            rss_after_first = rss_mb()
    time.sleep(0.5)
    end = {"rss_mb": rss_mb(), "threads": threading.active_count(), "fds": open_fds(),
           "children": children()}
    rss = [r["rss_mb"] for r in flights]
    half = len(rss) // 2
    lost_frames = sum(r["frames_seen"] - r["frames_logged"] for r in flights)
    lost_messages = sum(r["messages_written"] - r["messages_read"] for r in flights)
    report = {
        "flights": len(flights),
        "flight_min_accelerated": round(flown_s / 60.0, 1),
        "wall_min": round((time.monotonic() - t0) / 60.0, 1),
        "speed": args.speed,
        "all_ok": all(r["ok"] and r["analyze_exit"] == 0 for r in flights),
        "start": start,
        "rss_after_first_mb": rss_after_first,
        "rss_median_first_half_mb": statistics.median(rss[:max(1, half)]),
        "rss_median_second_half_mb": statistics.median(rss[half:]),
        "rss_per_flight_mb": rss,
        "end": end,
        "lost_frames": lost_frames,
        "lost_messages": lost_messages,
        "truncated_logs": sum(r["truncated"] for r in flights),
        "failures": [r for r in flights if not (r["ok"] and r["analyze_exit"] == 0)],
        "frames_per_flight_median": statistics.median(r["frames_logged"] for r in flights),
    }
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print("| measure | start | end |\n|---|---|---|")
        print(f"| RSS (MB) | {start['rss_mb']:.1f} (after 1st flight "
              f"{rss_after_first:.1f}) | {end['rss_mb']:.1f} |")
        print(f"| RSS median over the first / second half of the flights (MB) | "
              f"{report['rss_median_first_half_mb']:.1f} | "
              f"{report['rss_median_second_half_mb']:.1f} |")
        print(f"| threads | {start['threads']} | {end['threads']} |")
        print(f"| open fds | {start['fds']} | {end['fds']} |")
        print(f"| child processes | 0 | {len(end['children'])} |")
        print(f"\n{report['flights']} flights, {report['flight_min_accelerated']} min of flight "
              f"at speed {args.speed:g} in {report['wall_min']} min wall; all flown and "
              f"analysed OK: {report['all_ok']}; lost frames {lost_frames}, lost messages "
              f"{lost_messages}, truncated logs {report['truncated_logs']}.")
        for r in report["failures"]:
            print(f"- flight not OK: {r['reason']} (analyze exit {r['analyze_exit']})")
    leak_free = (end["threads"] <= start["threads"] and end["fds"] <= start["fds"] + 2
                 and not end["children"])
    return 0 if report["all_ok"] and leak_free and lost_frames == 0 and lost_messages == 0 \
        else 1


if __name__ == "__main__":
    sys.exit(main())
