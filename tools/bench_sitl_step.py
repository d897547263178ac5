"""Benchmark what the built-in SITL costs per physics tick, per lockstep frame and per flight.

1. ``micro`` (in-process, no subprocess): a px4 SITL in lockstep with PX4 link rates and
   moderate air (wind, gust, position noise, lag; seed 3), armed in OFFBOARD and tracking a
   pos+vel+acc setpoint on a circle. Per physics tick: ``_physics_step()`` alone and with
   ``_send_due()``. Per lockstep frame: the ground's setpoint and a 20 ms grant come over
   real UDP from the SITL's target socket, and the SITL's own receive path (``_drain`` with
   the lockstep handler: grant, setpoint parse, 5 ticks, telemetry, truth row, step marker)
   is timed; the ground's side (packing, draining the telemetry) is not. Medians over
   ``--repeats`` runs. ``--baseline REV`` runs the same on ``sim/`` as it was at git revision
   REV (extracted to a temporary folder and imported as another package), interleaved with
   this tree's, so both are measured under the same load: the ratio is the speed-up.
2. ``flights``: lockstep fly cases of a campaign spec run in this process
   (``ras_mav.campaign.execute.run_case``, one thread, so the SITL is forked); per flight
   the wall time, this process's CPU (the ground) and the reaped children's CPU (the SITL),
   from getrusage deltas. Without SPEC: the paper's mission by route-lp from four starts in
   moderate air (seed 0), the flights the README's numbers are for. Each case's truth CSV
   stays in DIR/logs/<case_id>/truth.csv (to compare two trees' trajectories).

Usage: python tools/bench_sitl_step.py micro [--repeats 7] [--ticks 5000] [--frames 1000]
           [--baseline REV] [--truth-csv PATH]
       python tools/bench_sitl_step.py flights [SPEC.toml] --out DIR
"""

from __future__ import annotations

import argparse
import importlib
import io
import json
import math
import os
import resource
import shutil
import socket
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from sim.testing import handle_received, lockstep_handler, open_truth, tick_functions

FRAME_MS = 20
RADIUS_M, OMEGA_RAD_S = 1.0, 0.8
LOCKSTEP_CMD = mav2.MAV_CMD_USER_1
ROOT = Path(__file__).resolve().parent.parent
FLIGHTS_SPEC = """[campaign]
name = "sitl-bench"
mode = "fly"
missions = [{mission}]
planners = ["route-lp"]
lockstep = true

[campaign.starts]
list = [[0.5, 0.0, 0.5, 0.0], [1.0, 0.0, 0.5, 0.0], [1.5, 0.0, 0.5, 0.0], [2.0, 0.0, 0.5, 0.0]]

[[campaign.air]]
name = "moderate"
wind_ne_mps2 = [0.2, 0.1]
gust_mps2 = 0.2
noise_pos_m = 0.02
lag_s = 0.05
seeds = 1
"""


def circle(t_s: float) -> tuple[list[float], list[float], list[float]]:
    """A circle at 2 m height: position, velocity, acceleration (NED)."""
    c, s = math.cos(OMEGA_RAD_S * t_s), math.sin(OMEGA_RAD_S * t_s)
    w = OMEGA_RAD_S
    return ([RADIUS_M * c, RADIUS_M * s, -2.0], [-RADIUS_M * w * s, RADIUS_M * w * c, 0.0],
            [-RADIUS_M * w * w * c, -RADIUS_M * w * w * s, 0.0])


class Sim:
    """One copy of the `sim` package (this tree's, or a baseline's under another name)."""

    def __init__(self, package: str) -> None:
        self.package = package
        self.mod: ModuleType = importlib.import_module(package)
        self.dist: ModuleType = importlib.import_module(package + ".disturbances")
        self.tracking: ModuleType = importlib.import_module(package + ".tracking")

    def server(self, sink_port: int, truth_csv: Path | None) -> Any:
        moderate = self.dist.DisturbanceConfig(wind_ne_mps2=(0.2, 0.1), gust_sigma_mps2=0.2,
                                               noise_pos_m=0.02, lag_s=0.05, seed=3)
        cfg = self.mod.SitlConfig(vehicle="px4", link_rates="px4", lockstep=True,
                                  listen_port=0, targets=[("127.0.0.1", sink_port)],
                                  disturbances=moderate, start_ned_m=(1.0, 0.0, -2.0),
                                  truth_csv=truth_csv)
        srv = self.mod.SitlServer(cfg)
        open_truth(srv)
        import numpy as np

        on = np.ones(3, bool)
        p, v, a = (np.array(x) for x in circle(0.0))
        srv.fc.on_setpoint(self.tracking.Setpoint(p, v, a, on, on, on), 0.0)
        srv.fc.arm(0.0)
        srv.fc.set_mode(srv.persona.mode(srv.persona.offboard_mode), 0.0)
        return srv


def baseline(rev: str, into: Path) -> Sim:
    """`sim/` at git revision `rev`, importable as package ``sim_baseline``."""
    blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "sim"], check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    shutil.move(into / "sim", into / "sim_baseline")
    sys.path.insert(0, str(into))
    return Sim("sim_baseline")


def _drain(sock: socket.socket) -> int:
    n = 0
    while True:
        try:
            sock.recv(65535)
            n += 1
        except BlockingIOError:
            return n


def _sink() -> socket.socket:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    return sink


def bench_ticks(sim: Sim, ticks: int, with_send: bool) -> float:
    """Microseconds per physics tick (offboard on a fixed setpoint), optionally + telemetry."""
    sink = _sink()
    srv = sim.server(sink.getsockname()[1], None)
    step, send = tick_functions(srv)
    spent = 0.0
    for chunk in range(0, ticks, 64):
        t0 = time.perf_counter()
        for _ in range(min(64, ticks - chunk)):
            step()
            if with_send:
                send()
        spent += time.perf_counter() - t0
        _drain(sink)
    srv.stop()
    sink.close()
    return 1e6 * spent / ticks


def bench_frames(sim: Sim, frames: int, truth_csv: Path | None = None) -> float:
    """Microseconds of SITL work per lockstep frame (receive path to the step marker)."""
    sink = _sink()  # the ground: the SITL's target, and where grants and setpoints come from
    srv = sim.server(sink.getsockname()[1], truth_csv)
    dest = ("127.0.0.1", srv.port)
    gnd = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    loop = srv.lockstep
    handler = lockstep_handler(srv)
    # as LockstepLoop._serve drains: up to the grant (where the loop has that rule)
    drain = ((lambda: handle_received(srv, handler, lambda: loop.answered))
             if hasattr(loop, "answered") else (lambda: handle_received(srv, handler)))
    spent = 0.0
    for k in range(frames):
        t_s = k * FRAME_MS / 1000.0
        p, v, a = circle(t_s)
        sp = gnd.set_position_target_local_ned_encode(
            int(t_s * 1000), 1, 1, mav2.MAV_FRAME_LOCAL_NED, 0x0C00, *p, *v, *a, 0.0, 0.0)
        grant = gnd.command_long_encode(1, 1, LOCKSTEP_CMD, 0, (k + 1) * FRAME_MS,
                                        0, 0, 0, 0, 0, 0)
        sink.sendto(bytes(sp.pack(gnd)), dest)
        sink.sendto(bytes(grant.pack(gnd)), dest)
        t0 = time.perf_counter()
        loop.answered = False
        drain()
        spent += time.perf_counter() - t0
        _drain(sink)
    if srv.physics_steps != frames * FRAME_MS // srv.lockstep.tick_ms:
        raise RuntimeError(f"frames were lost: {srv.physics_steps} ticks")
    srv.stop()
    sink.close()
    return 1e6 * spent / frames


def micro(args: argparse.Namespace) -> int:
    sims = [Sim("sim")]
    tmp = None
    if args.baseline:
        tmp = Path(tempfile.mkdtemp(prefix="bench_sitl_"))
        sims.insert(0, baseline(args.baseline, tmp))
    truth = Path(args.truth_csv)
    rows = [
        ("per tick: _physics_step", lambda s: bench_ticks(s, args.ticks, False)),
        ("per tick: _physics_step + _send_due", lambda s: bench_ticks(s, args.ticks, True)),
        ("per lockstep frame (20 ms, 5 ticks): receive to marker, truth CSV on",
         lambda s: bench_frames(s, args.frames, truth)),
    ]
    names = [("baseline " + args.baseline) if s.package != "sim" else "this tree" for s in sims]
    print(f"## SITL cost in-process, microseconds (median of {args.repeats}, interleaved)\n")
    print("| measurement | " + " | ".join(names) + (" | ratio |" if len(sims) > 1 else ""))
    print("|---|" + "---:|" * (len(sims) + (len(sims) > 1)))
    try:
        for name, f in rows:
            xs: list[list[float]] = [[] for _ in sims]
            for _ in range(args.repeats):
                for i, s in enumerate(sims):
                    xs[i].append(f(s))
            med = [statistics.median(x) for x in xs]
            ratio = f" | {med[0] / med[-1]:.2f}x" if len(sims) > 1 else ""
            print(f"| {name} | " + " | ".join(f"{m:.1f}" for m in med) + ratio + " |",
                  flush=True)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


def flights(args: argparse.Namespace) -> int:
    from ras_mav.campaign.cases import expand
    from ras_mav.campaign.execute import run_case
    from ras_mav.campaign.spec import load_spec

    spec = Path(args.spec) if args.spec else None
    if spec is None:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        spec = Path(args.out) / "spec.toml"
        mission = json.dumps(str(ROOT / "missions" / "paper.toml"))
        spec.write_text(FLIGHTS_SPEC.format(mission=mission))
    cases = expand(load_spec(spec))
    print("| case | start | status | wall s | ground CPU s | SITL CPU s (user+sys) |")
    print("|---|---|---|---:|---:|---:|")
    sitl, wall, ground = [], [], []
    for case in cases:
        s0 = resource.getrusage(resource.RUSAGE_SELF)
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        row = run_case(case, args.out)
        s1 = resource.getrusage(resource.RUSAGE_SELF)
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        g = (s1.ru_utime - s0.ru_utime) + (s1.ru_stime - s0.ru_stime)
        cu, cs = c1.ru_utime - c0.ru_utime, c1.ru_stime - c0.ru_stime
        sitl.append(cu + cs)
        wall.append(row["wall_s"])
        ground.append(g)
        print(f"| {case.case_id} | {case.start} | {row['status']}/{row['passed']} "
              f"| {row['wall_s']:.2f} | {g:.2f} | {cu + cs:.2f} ({cu:.2f}+{cs:.2f}) |",
              flush=True)
    print(f"\nmedian per flight: wall {statistics.median(wall):.2f} s, ground CPU "
          f"{statistics.median(ground):.2f} s, SITL CPU {statistics.median(sitl):.2f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    m = sub.add_parser("micro")
    m.add_argument("--repeats", type=int, default=7)
    m.add_argument("--ticks", type=int, default=5000)
    m.add_argument("--frames", type=int, default=1000)
    m.add_argument("--baseline", help="git revision whose sim/ to measure alongside")
    m.add_argument("--truth-csv", default=os.devnull)
    f = sub.add_parser("flights")
    f.add_argument("spec", nargs="?", help="campaign spec (default: see above)")
    f.add_argument("--out", required=True)
    args = p.parse_args(argv)
    return micro(args) if args.what == "micro" else flights(args)


if __name__ == "__main__":
    sys.exit(main())
