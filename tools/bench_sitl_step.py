"""Benchmark what the built-in SITL costs per physics tick, per lockstep frame and per flight.

1. ``micro`` (in-process, no subprocess): a px4 SITL in lockstep with PX4 link rates and
   moderate air (wind, gust, position noise, lag; seed 3), armed in OFFBOARD and tracking a
   pos+vel+acc setpoint on a circle. Per physics tick: ``_physics_step()`` alone and with
   ``_send_due()``. Per lockstep frame: a real UDP client sends the frame's setpoint and a
   20 ms grant, and the SITL's own receive path (``_drain`` with the lockstep handler: grant,
   setpoint parse, 5 ticks, telemetry, truth row, step marker) is timed; its telemetry goes to
   a sink socket drained outside the timing. Medians over ``--repeats`` runs.
2. ``flights``: lockstep fly cases of a campaign spec run in this process
   (``ras_mav.campaign.execute.run_case``, one thread, so the SITL is forked); per flight
   the wall time, this process's CPU (the ground) and the reaped children's CPU (the SITL),
   from getrusage deltas.

Usage: python tools/bench_sitl_step.py micro [--repeats 7] [--ticks 5000] [--frames 1000]
       python tools/bench_sitl_step.py flights SPEC.toml --out DIR
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import socket
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from sim import SitlConfig, SitlServer
from sim.disturbances import DisturbanceConfig
from sim.lockstep import LOCKSTEP_CMD
from sim.tracking import Setpoint

MODERATE = DisturbanceConfig(wind_ne_mps2=(0.2, 0.1), gust_sigma_mps2=0.2, noise_pos_m=0.02,
                             lag_s=0.05, seed=3)
FRAME_MS = 20
RADIUS_M, OMEGA_RAD_S = 1.0, 0.8


def circle(t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A circle at 2 m height: position, velocity, acceleration (NED)."""
    c, s = math.cos(OMEGA_RAD_S * t_s), math.sin(OMEGA_RAD_S * t_s)
    w = OMEGA_RAD_S
    return (np.array([RADIUS_M * c, RADIUS_M * s, -2.0]),
            np.array([-RADIUS_M * w * s, RADIUS_M * w * c, 0.0]),
            np.array([-RADIUS_M * w * w * c, -RADIUS_M * w * w * s, 0.0]))


def _server(sink_port: int, truth_csv: Path | None) -> SitlServer:
    cfg = SitlConfig(vehicle="px4", link_rates="px4", lockstep=True, listen_port=0,
                     targets=[("127.0.0.1", sink_port)], disturbances=MODERATE,
                     start_ned_m=(1.0, 0.0, -2.0), truth_csv=truth_csv)
    srv = SitlServer(cfg)
    srv._open_truth()
    on = np.ones(3, bool)
    srv.fc.on_setpoint(Setpoint(*circle(0.0), on, on, on), 0.0)
    srv.fc.arm(0.0)
    srv.fc.set_mode(srv.persona.mode(srv.persona.offboard_mode), 0.0)
    return srv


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


def bench_ticks(ticks: int, with_send: bool) -> float:
    """Microseconds per physics tick (offboard on a fixed setpoint), optionally + telemetry."""
    sink = _sink()
    srv = _server(sink.getsockname()[1], None)
    step, send = srv._physics_step, srv._send_due
    t0 = time.perf_counter()
    for i in range(ticks):
        step()
        if with_send:
            send()
        if i & 63 == 0:
            _drain(sink)
    dt = time.perf_counter() - t0
    srv.stop()
    sink.close()
    return 1e6 * dt / ticks


def bench_frames(frames: int, truth_csv: Path | None = None) -> float:
    """Microseconds of SITL work per lockstep frame (receive path to the step marker)."""
    sink = _sink()
    srv = _server(sink.getsockname()[1], truth_csv)
    cli = sink  # the ground sends from its target port, as `fly --lockstep` does
    dest = ("127.0.0.1", srv.port)
    gnd = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    handler = srv.lockstep._datagram if srv.lockstep is not None else None
    spent = 0.0
    for k in range(frames):
        t_s = k * FRAME_MS / 1000.0
        p, v, a = circle(t_s)
        sp = gnd.set_position_target_local_ned_encode(
            int(t_s * 1000), 1, 1, mav2.MAV_FRAME_LOCAL_NED, 0x0C00, *p, *v, *a, 0.0, 0.0)
        grant = gnd.command_long_encode(1, 1, LOCKSTEP_CMD, 0, (k + 1) * FRAME_MS,
                                        0, 0, 0, 0, 0, 0)
        cli.sendto(bytes(sp.pack(gnd)), dest)
        cli.sendto(bytes(grant.pack(gnd)), dest)
        t0 = time.perf_counter()
        srv._drain(handler)
        spent += time.perf_counter() - t0
        _drain(sink)
    if srv.physics_steps != frames * FRAME_MS // srv.lockstep.tick_ms:  # type: ignore[union-attr]
        raise RuntimeError(f"frames were lost: {srv.physics_steps} ticks")
    srv.stop()
    sink.close()
    return 1e6 * spent / frames


def _median(f: Callable[[], float], repeats: int) -> tuple[float, float, float]:
    xs = [f() for _ in range(repeats)]
    return statistics.median(xs), min(xs), max(xs)


def micro(args: argparse.Namespace) -> int:
    print(f"## SITL cost in-process (median of {args.repeats}; min-max), microseconds\n")
    print("| measurement | median us | min | max |")
    print("|---|---:|---:|---:|")
    rows = [
        ("per tick: _physics_step", lambda: bench_ticks(args.ticks, False)),
        ("per tick: _physics_step + _send_due", lambda: bench_ticks(args.ticks, True)),
        ("per lockstep frame (20 ms, 5 ticks): receive to marker, truth CSV on",
         lambda: bench_frames(args.frames, Path(args.truth_csv))),
    ]
    for name, f in rows:
        med, lo, hi = _median(f, args.repeats)
        print(f"| {name} | {med:.1f} | {lo:.1f} | {hi:.1f} |", flush=True)
    return 0


def flights(args: argparse.Namespace) -> int:
    from ras_mav.campaign.cases import expand
    from ras_mav.campaign.execute import run_case
    from ras_mav.campaign.spec import load_spec

    cases = expand(load_spec(Path(args.spec)))
    print("| case | start | status | wall s | ground CPU s | SITL CPU s (user+sys) |")
    print("|---|---|---|---:|---:|---:|")
    sitl, wall = [], []
    for case in cases:
        s0, c0 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
            resource.RUSAGE_CHILDREN)
        row = run_case(case, args.out)
        s1, c1 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
            resource.RUSAGE_CHILDREN)
        g = (s1.ru_utime - s0.ru_utime) + (s1.ru_stime - s0.ru_stime)
        cu, cs = c1.ru_utime - c0.ru_utime, c1.ru_stime - c0.ru_stime
        sitl.append(cu + cs)
        wall.append(row["wall_s"])
        print(f"| {case.case_id} | {case.start} | {row['status']}/{row['passed']} "
              f"| {row['wall_s']:.2f} | {g:.2f} | {cu + cs:.2f} ({cu:.2f}+{cs:.2f}) |",
              flush=True)
    print(f"\nmedian wall {statistics.median(wall):.2f} s, median SITL CPU "
          f"{statistics.median(sitl):.2f} s per flight")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    m = sub.add_parser("micro")
    m.add_argument("--repeats", type=int, default=7)
    m.add_argument("--ticks", type=int, default=5000)
    m.add_argument("--frames", type=int, default=1000)
    m.add_argument("--truth-csv", default=os.devnull)
    f = sub.add_parser("flights")
    f.add_argument("spec")
    f.add_argument("--out", required=True)
    args = p.parse_args(argv)
    return micro(args) if args.what == "micro" else flights(args)


if __name__ == "__main__":
    sys.exit(main())
