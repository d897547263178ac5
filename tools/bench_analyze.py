"""Benchmark: messages per second analysed by `ras-mav analyze`, for 1 min, 10 min, 1 h logs.

Each log is a real flight on the SITL (`python -m sim` at --speed, default 20) recorded by
the real Recorder: the paper's field flown along a fixed axis-by-axis plan, then a stay in
the target for the rest of the duration (setpoints at 50 Hz throughout, full telemetry),
on the ideal vehicle (`--vehicle ideal`: PX4's cascade overshoots the plan's bang-bang
corners, and the logs should hold the spec so that every check runs to the end).
Analysis = open_flight (GC paused, as the CLI does) + analyze + the Markdown summary;
figures and HTML are timed separately on the shortest log. Medians of --repeat runs.

    python tools/bench_analyze.py [--durations 60,600,3600] [--speed 20] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ras_mav.analyze import html, report
from ras_mav.analyze.session import axis_plan, record_flight
from ras_mav.mission import load_mission
from ras_mav.record import open_flight
from ras_mav.sitl_process import SitlOptions

ROOT = Path(__file__).resolve().parent.parent
WAYPOINTS = [(4.5, 0.5), (4.5, 4.5)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", default="60,600,3600", help="flight seconds, comma list")
    ap.add_argument("--speed", type=float, default=20.0, help="SITL speed factor")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", metavar="DIR", help="keep the generated logs here")
    ap.add_argument("--reuse", action="store_true", help="reuse logs already in --keep DIR")
    args = ap.parse_args(argv)
    durations = [float(x) for x in args.durations.split(",")]
    mission = load_mission(ROOT / "missions" / "paper.toml")
    plan = axis_plan(mission, WAYPOINTS)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-analyze-"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for dur in durations:
        path = work / f"flight-{int(dur)}s.mcap"
        t = time.perf_counter()
        if not (args.reuse and path.exists()):
            options = SitlOptions.for_mission(mission, args.speed, airborne=True,
                                              vehicle="ideal")
            record_flight(mission, plan, path, options, stay_s=max(1.0, dur - plan.duration_s))
        gen_s = time.perf_counter() - t
        times, n_msgs, ok = [], 0, None
        for _ in range(args.repeat):
            t = time.perf_counter()
            log = open_flight(path)
            rep = report.analyze(log)
            report.markdown(rep)
            times.append(time.perf_counter() - t)
            n_msgs = sum(len(v) for v in log.messages.values())
            ok = rep.ok
        med = statistics.median(times)
        rows.append((dur, path.stat().st_size, n_msgs, med, n_msgs / med, gen_s, ok))
        print(f"  {dur:.0f} s: {n_msgs} messages, {med:.2f} s", file=sys.stderr)
    first = open_flight(work / f"flight-{int(durations[0])}s.mcap")
    t = time.perf_counter()
    html.render(report.analyze(first))
    html_s = time.perf_counter() - t
    print(f"### ras-mav analyze: throughput (SITL speed {args.speed:g}, median of "
          f"{args.repeat})\n")
    print("| flight | file MB | messages | analyse s (median) | messages/s | s per flight "
          "hour | spec | generate s |")
    print("|---|---|---|---|---|---|---|---|")
    for dur, size, n, med, rate, gen_s, ok in rows:
        print(f"| {dur / 60:g} min | {size / 1e6:.1f} | {n} | {med:.2f} | {rate:,.0f} | "
              f"{med * 3600 / dur:.1f} | {'held' if ok else 'violated'} | {gen_s:.0f} |")
    base = rows[0]
    print(f"\nLinearity: time per message relative to the {base[0] / 60:g} min log: "
          + ", ".join(f"{r[0] / 60:g} min {(r[3] / r[2]) / (base[3] / base[2]):.2f}x"
                      for r in rows))
    print(f"\nHTML report with figures ({base[0] / 60:g} min log): {html_s:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
