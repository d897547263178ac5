"""Peak memory (max RSS) of each command on the largest input its limits let through.

Each case runs `ras-mav ...` in a fresh child process and reports its own
peak RSS (VmHWM), the wall time and the exit status. The inputs are made
here: a 100,000-step plan (the most a plan file may hold), a 200,000-setpoint compile
(the cap), a plan file at the 16 MiB limit made of one long list (the worst shape for the
JSON parser), a mission at 1 MiB, 200 boxes (the cap), a zstd chunk that inflates to 1 GiB,
and real flight logs of 1 and 10 minutes (SITL at --speed) for analyze's cost per MB.

    python tools/measure_memory.py [--speed 20] [--skip-logs]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "corpus"))
# VmHWM (this process's own peak), not ru_maxrss, which a child inherits from its parent
PROBE = ("import sys; from ras_mav.cli.main import main; rc = main(sys.argv[1:]);"
         "sys.stdout.flush(); hwm = [ln for ln in open('/proc/self/status')"
         " if ln.startswith('VmHWM')];"
         "print('RSS', int(hwm[0].split()[1]) // 1024, rc, file=sys.stderr)")


def measure(*args: str) -> tuple[int, int, float]:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                       timeout=900)
    wall = time.perf_counter() - t
    line = [x for x in r.stderr.splitlines() if x.startswith("RSS ")][-1].split()
    return int(line[1]), int(line[2]), wall


def main(argv: list[str] | None = None) -> int:
    import hostile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=20.0, help="SITL speed for the logs")
    ap.add_argument("--skip-logs", action="store_true", help="no flight logs (fast)")
    ap.add_argument("--durations", default="60,600,3600", help="flight log seconds")
    ap.add_argument("--only", default="", help="comma list: run only cases whose name "
                    "contains one of these")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="ras-mav-mem-"))
    paper = str(ROOT / "missions" / "paper.toml")
    plan = hostile.plan_dict(100_000)
    (work / "long.json").write_text(json.dumps(plan))
    worst = hostile.plan_dict()
    worst["stats"] = {"x": [0] * ((16 << 20) // 2 - 400)}
    (work / "worst.json").write_text(json.dumps(worst, separators=(",", ":")))
    mission = (ROOT / "missions" / "paper.toml").read_text()
    (work / "big.toml").write_text(mission + "#" * ((1 << 20) - len(mission.encode()) - 2)
                                   + "\n")
    boxes = "".join(f"[[unsafe]]\nx = [{0.6 + (i % 20) * 0.2}, {0.65 + (i % 20) * 0.2}]\n"
                    f"y = [{1.0 + (i // 20) * 0.3}, {1.05 + (i // 20) * 0.3}]\n"
                    for i in range(200))
    (work / "boxes.toml").write_text(hostile.PAPER + boxes)
    logs = hostile.logs(work / "logs")
    cases = [
        ("plan paper.toml (default planner)", ["plan", paper, "--out", str(work / "p")]),
        ("plan, 200 boxes (the cap), default time limit",
         ["plan", str(work / "boxes.toml"), "--out", str(work / "b"), "--no-figures"]),
        ("plan, mission file at the 1 MiB limit",
         ["plan", str(work / "big.toml"), "--out", str(work / "m"), "--no-figures"]),
        ("verify, 100,000 steps (the cap)",
         ["verify", str(work / "long.json"), "--mission", paper]),
        ("verify, plan file at 16 MiB, one long list", ["verify", str(work / "worst.json"),
                                                        "--mission", paper]),
        ("compile, 200,000 setpoints (the cap)",
         ["compile", str(work / "long.json"), "--mission", paper, "--rate", "20",
          "--out", str(work / "s.json")]),
        ("analyze, zstd chunk inflating to 1 GiB", ["analyze", str(logs["zstd-bomb-1GiB"])]),
    ]
    if not args.skip_logs:
        from ras_mav.analyze.session import axis_plan, record_flight
        from ras_mav.mission import load_mission
        from ras_mav.sitl_process import SitlOptions

        m = load_mission(paper)
        p = axis_plan(m, [(4.5, 0.5), (4.5, 4.5)])
        for dur in (int(x) for x in args.durations.split(",")):
            path = work / f"flight-{dur}s.mcap"
            record_flight(m, p, path, SitlOptions.for_mission(m, args.speed, airborne=True,
                                                        vehicle="ideal"),
                          stay_s=max(1.0, dur - p.duration_s))
            mb = path.stat().st_size / 1e6
            cases.append((f"analyze, {dur // 60} min flight log ({mb:.1f} MB)",
                           ["analyze", str(path)]))
    print("| command and input | peak RSS (MB) | wall (s) | exit |")
    print("|---|---|---|---|")
    for name, argv_ in cases:
        if args.only and not any(w in name for w in args.only.split(",")):
            continue
        rss, rc, wall = measure(*argv_)
        print(f"| {name} | {rss} | {wall:.1f} | {rc} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
