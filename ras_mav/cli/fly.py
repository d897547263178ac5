"""`ras-mav fly MISSION|PLAN`: plan (for a mission), verify, compile, fly, record, judge.

`--sitl` runs the built-in SITL as a child process (`python -m sim`) at the mission's start
with its speed factor and disturbances, and always stops it; `--connect URL` flies a real
endpoint and refuses to without an explicit [frame] in the mission.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ras_mav.cli._common import print_json
from ras_mav.cli._planning import add_planning_options, planning_choice
from ras_mav.compiler import check_plan_for_mission
from ras_mav.errors import LinkError, UsageError
from ras_mav.executive import FlightResult, fly
from ras_mav.link.signing import load_key_file
from ras_mav.link.transport import open_link
from ras_mav.mission import Mission, load_mission
from ras_mav.plan import Plan
from ras_mav.planning import solve_mission
from ras_mav.record import Recorder
from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port
from ras_mav.verify import verify

if TYPE_CHECKING:
    from ras_mav.live import LiveView

DEFAULT_MISSION = "missions/paper.toml"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fly", help="fly a mission or plan over MAVLink and record it to MCAP",
                       description="Plan (when given a mission), verify, compile and fly over "
                       "MAVLink, record every frame to MCAP, and check the flown track "
                       "against the spec. Exit 0 flown and satisfied, 1 the flight or the "
                       "spec failed, 2 bad input.")
    p.add_argument("source", nargs="?", default=DEFAULT_MISSION,
                   help=f"mission (.toml) or plan (.json); default {DEFAULT_MISSION}")
    p.add_argument("--mission", help="the mission a plan.json was made for")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--sitl", action="store_true", help="fly the built-in SITL (default)")
    where.add_argument("--connect", metavar="URL",
                       help="MAVSDK-style udp://:14540, udpin://HOST:PORT, udpout://HOST:PORT, "
                       "tcp://HOST:PORT, serial:///dev/ttyUSB0:57600, or pymavlink's "
                       "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, a serial device")
    p.add_argument("--speed", type=float, help="SITL speed factor (default: the mission's)")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4",
                   help="SITL persona (with --sitl)")
    p.add_argument("--log", default="out/flight.mcap", help="flight log (default out/flight.mcap)")
    p.add_argument("--hold", action="store_true", help="hold in the target instead of landing")
    p.add_argument("--timeout", type=float, default=5.0, help="heartbeat wait, s (default 5)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--signing-key-file", metavar="FILE",
                   help="MAVLink 2 signing key (32 bytes or 64 hex digits, chmod 600): sign "
                   "every frame, accept only signed ones; --sitl gives the SITL the same key")
    p.add_argument("--attach", action="append", default=[], metavar="FILE",
                   help="attach this file to the flight log when it closes (e.g. a relay's "
                   "counters); repeatable")
    p.add_argument("--foxglove", nargs="?", type=int, const=8765, metavar="PORT",
                   help="serve the flight live to Foxglove (WebSocket, ws://127.0.0.1:PORT, "
                   "default 8765; 0 picks a free port); needs ras-mav[live]")
    add_planning_options(p.add_argument_group("planning (a mission source; as in `plan`)"))
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    mission, plan = _mission_and_plan(args)
    speed = args.speed if args.speed is not None else mission.flight.speed
    if not (math.isfinite(speed) and speed > 0):
        raise UsageError("--speed", "a positive number", args.speed)
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError("--timeout", "a positive number of seconds", args.timeout)
    if args.connect is not None and not mission.frame.explicit:
        raise UsageError("--connect", "a mission with an explicit [frame] (m_per_unit, "
                         "origin_ned_m, alt_m) to fly a real endpoint",
                         f"no complete [frame] in {mission.path}")
    log = Path(args.log)
    key = load_key_file(args.signing_key_file) if args.signing_key_file else None
    sitl = None
    try:
        if args.connect is not None:
            url, clock_rate = args.connect, args.speed
        else:
            sitl, url = _start_sitl(mission, speed, args.autopilot, args.signing_key_file)
            clock_rate = speed
        sitl_meta = sitl.options.to_metadata() if sitl is not None else None
        result, log_problem = _fly_logged(mission, plan, url, log, args, clock_rate, key,
                                          sitl_meta)
    finally:
        if sitl is not None:
            sitl.stop()
    _report(result, log, args.json, log_problem)
    if result.interrupted:
        return 130
    return 0 if result.ok and log_problem is None else 1


def _mission_and_plan(args: argparse.Namespace) -> tuple[Mission, Plan]:
    src = args.source
    if src.endswith(".json"):
        for opt in ("planner", "seed", "start", "max_iterations"):
            if getattr(args, opt) is not None:
                raise UsageError(f"--{opt.replace('_', '-')}", "a mission to plan (not a plan)",
                                 src)
        if args.param or args.contingency:
            raise UsageError("--param/--contingency", "a mission to plan (not a plan)", src)
        if not args.mission:
            raise UsageError("--mission", "the mission file that PLAN was made for", "nothing")
        mission = load_mission(args.mission)
        plan = Plan.read(src)
        check_plan_for_mission(mission, plan, src)
        v = verify(mission.problem, plan)
        if not v.ok:
            fv = v.first_violation
            raise UsageError(src, "a plan that satisfies its mission's spec",
                             f"{fv.name} fails ({fv.detail})" if fv else "a failing plan")
        return mission, plan
    mission = load_mission(src)
    mission = planning_choice(args, mission).mission(mission)
    result = solve_mission(mission)
    if result.plan is None:
        raise UsageError(src, "a mission its planner can solve",
                         f"{result.status.value}: {result.message}")
    v = verify(mission.problem, result.plan)
    if not v.ok:
        fv = v.first_violation
        raise UsageError(src, "a plan that passes the verifier", fv.name if fv else "failed")
    print(f"{mission.name}: planned with {mission.planner.name} (seed {mission.planner.seed}), "
          f"{result.plan.n_steps} steps, verified")
    return mission, result.plan


def _fly_logged(mission: Mission, plan: Plan, url: str, log: Path, args: argparse.Namespace,
                clock_rate: float | None, key: bytes | None = None,
                sitl_meta: dict[str, str] | None = None) -> tuple[FlightResult, str | None]:
    """Fly with the recorder (and the live view if asked); also return why the log is
    incomplete (None: it is whole)."""
    tty = sys.stderr.isatty()

    def progress(line: str) -> None:
        if line.startswith("["):
            if tty:
                sys.stderr.write("\r" + line[:110])
                sys.stderr.flush()
        else:
            if tty:
                sys.stderr.write("\n")
            print(line, flush=True)

    rec = Recorder(log)
    live = _live_view(args.foxglove, rec)
    rec.start()
    try:
        link = open_link(url, tap=rec.frame, signing_key=key)
        rec.metadata("signing", {"enabled": str(key is not None).lower(),
                                 "key_id": link.signing_key_id or ""})
        if sitl_meta is not None:
            rec.metadata("sitl", sitl_meta)
        try:
            result = fly(mission, plan, link, rec, hold=args.hold, speed=clock_rate,
                         progress=progress, heartbeat_timeout_s=args.timeout)
        except LinkError as exc:
            rec.log(f"error: {exc}", 4)
            raise
        finally:
            link.close()
            if tty:
                sys.stderr.write("\n")
    finally:
        for name in args.attach:
            _attach(rec, Path(name))
        rec.close()
        if live is not None:
            live.close()
            for err in rec.sink_errors:
                print(f"foxglove: the live view stopped: {err}", flush=True)
    if rec.failure is None:
        return result, None
    if rec.last_complete_stream_t_s is not None:
        when = f"{rec.last_complete_stream_t_s:.2f} s (setpoint stream time, as analyze counts)"
    else:
        when = f"{rec.last_complete_t_s:.2f} s after the log started (wall clock)"
    return result, f"{rec.failure}; last complete data at t = {when}"


def _live_view(port: int | None, rec: Recorder) -> LiveView | None:
    if port is None:
        return None
    if not 0 <= port <= 65535:
        raise UsageError("--foxglove", "a TCP port in 0..65535", port)
    from ras_mav.live import LiveView

    live = LiveView(port)
    rec.add_sink(live)
    print(f"foxglove: live view at {live.url} (Foxglove: Open connection, Foxglove WebSocket)",
          flush=True)
    return live


def _attach(rec: Recorder, path: Path) -> None:
    try:
        data = path.read_bytes()
    except OSError as exc:
        rec.log(f"could not attach {path}: {exc.strerror}", 3)
        return
    media = "application/json" if path.suffix == ".json" else "application/octet-stream"
    rec.attach(path.name, data, media)


def _start_sitl(mission: Mission, speed: float, autopilot: str,
                key_file: str | None = None) -> tuple[SitlProcess, str]:
    """`python -m sim` at the mission's start (on the ground), sending to a fresh port."""
    port = free_udp_port()
    options = SitlOptions.for_mission(mission, speed, autopilot)
    extra = ("--signing-key-file", key_file) if key_file else ()
    sitl = SitlProcess(options, port, extra_args=extra).start()
    print(f"sitl: started (speed {speed:g}, {autopilot}), link udpin:127.0.0.1:{port}")
    return sitl, f"udpin:127.0.0.1:{port}"


def _report(result: FlightResult, log: Path, as_json: bool, log_problem: str | None) -> None:
    if as_json:
        print_json({**result.to_dict(), "log": str(log), "log_ok": log_problem is None,
                    "log_error": log_problem})
        return
    print(f"flight: {'completed' if result.completed else 'ABORTED'}: {result.reason}")
    if result.stream is not None:
        print(f"  {len(result.stream)} setpoints at {result.stream.rate_hz:g} Hz, stretch "
              f"{result.stream.stretch:g}, skipped {result.skipped_setpoints}, max tracking "
              f"error {result.max_track_error_m:.3f} m")
    if result.verdict is not None:
        print(f"  flown verdict: {'SATISFIED' if result.verdict.ok else 'FAILED'}")
        for line in result.verdict.summary_lines():
            print("  " + line)
    if log_problem is not None:
        print(f"  log incomplete: {log_problem} ({log})")
    else:
        print(f"  log {log}")
