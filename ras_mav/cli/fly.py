"""`ras-mav fly MISSION|PLAN`: plan (for a mission), verify, compile, fly, record, judge.

`--sitl` runs the built-in SITL as a child process (`python -m sim`) at the mission's start
with its speed factor and disturbances, and always stops it; `--connect URL` flies a real
endpoint and refuses to without an explicit [frame] in the mission. `--lockstep` flies on a
LockstepClock (ras_mav/lockstep.py): the ground grants the SITL its vehicle time frame by
frame, so the flight runs as fast as the CPU allows and repeats bit for bit.

The log is recorded into a temporary file beside `--log` and renamed over it when the
vehicle first answers: a bad URL or a silent endpoint never touches a previous log (a
silent endpoint's record is kept only where no log was before), while a ground killed
mid-flight still leaves its truncated log at the `--log` path. The temporary name is
`.NAME.ras-mav-PID.<random>.part`; a ground killed before its vehicle answered leaves one,
which a later `fly` to the same log removes once it is older than STALE_TEMP_S and its
process is gone.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ras_mav import fileio
from ras_mav.cli._common import add_target_system, hard_deadline, in_range, print_json
from ras_mav.cli._planning import add_planning_options, mission_for_plan_start, planning_choice
from ras_mav.clock import WALL, Clock
from ras_mav.compiler import check_plan_for_mission
from ras_mav.errors import LinkError, UsageError
from ras_mav.executive import FlightResult, fly
from ras_mav.link.lockstep import lockstep_line, lockstep_metadata, wait_for_lock
from ras_mav.link.signing import load_key_file
from ras_mav.link.transport import BoundUdp, bind_udp, link_on, open_link
from ras_mav.lockstep import LockstepClock
from ras_mav.mission import Mission, load_mission
from ras_mav.plan import Plan
from ras_mav.planning import solve_mission
from ras_mav.record import Recorder
from ras_mav.sitl_process import SitlOptions, SitlProcess
from ras_mav.verify import verify

if TYPE_CHECKING:
    from ras_mav.live import LiveView

DEFAULT_MISSION = "missions/paper.toml"
STALE_TEMP_S = 60.0  # a temporary log older than this whose fly process is gone is removed
_TEMP_TAG = "ras-mav-"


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
    p.add_argument("--speed", type=float, help="SITL speed factor, 0.01-100 "
                   "(default: the mission's)")
    p.add_argument("--lockstep", action="store_true",
                   help="lockstep: vehicle time advances only as both sides have processed "
                   "it (as fast as the CPU allows, reproducible); --sitl starts the SITL with "
                   "--lockstep, --connect needs a vehicle started so")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4",
                   help="SITL persona (with --sitl)")
    p.add_argument("--vehicle", choices=["px4", "ideal"], default="px4",
                   help="SITL vehicle (with --sitl): px4, PX4's position controller and tilt "
                   "lag (default), or ideal, the paper's stiff double integrator")
    p.add_argument("--log", default="out/flight.mcap", help="flight log (default out/flight.mcap)")
    p.add_argument("--hold", action="store_true", help="hold in the target instead of landing")
    p.add_argument("--failsafe-hold", action="store_true",
                   help="PX4: set the stream-loss failsafe COM_OBL_RC_ACT to Hold (5) for the "
                   "flight and restore it after (PX4's default 0 returns home without RC)")
    p.add_argument("--as-gcs", action="store_true",
                   help="send the ground's heartbeat as a GCS (MAV_TYPE_GCS), so PX4's "
                   "data-link-loss failsafe NAV_DLL_ACT watches this link; use only where "
                   "ras-mav is the vehicle's only ground link")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="heartbeat wait, s (default 5)")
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
    add_target_system(p, "fly")
    add_planning_options(p.add_argument_group("planning (a mission source; as in `plan`)"))
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    in_range("--speed", args.speed, 0.01, 100)
    if args.lockstep and args.speed is not None:
        raise UsageError("--speed", "no speed factor with --lockstep (it runs as fast as the "
                         "CPU allows)", f"--speed {args.speed:g}")
    in_range("--timeout", args.timeout, 0.01, 3600, "s")
    log = fileio.check_output(args.log, "--log")
    attachments = [(Path(name), fileio.read_bytes(name, "attachment", _attach_error(name)))
                   for name in args.attach]
    mission, plan = _mission_and_plan(args)
    speed = args.speed if args.speed is not None else mission.flight.speed
    if args.lockstep:
        speed = 1.0  # ground time is vehicle time
    if args.connect is not None and not mission.frame.explicit:
        raise UsageError("--connect", "a mission with an explicit [frame] (m_per_unit, "
                         "origin_ned_m, alt_m) to fly a real endpoint",
                         f"no complete [frame] in {mission.path}")
    key = load_key_file(args.signing_key_file) if args.signing_key_file else None
    sitl = None
    url: str | BoundUdp
    try:
        if args.connect is not None:
            url, clock_rate = args.connect, 1.0 if args.lockstep else args.speed
        else:
            sitl, url = _start_sitl(mission, speed, args.autopilot, args.signing_key_file,
                                    args.lockstep, args.vehicle)
            clock_rate = speed
        sitl_meta = sitl.options.to_metadata() if sitl is not None else None
        result, log_problem = _fly_logged(mission, plan, url, log, args, clock_rate, key,
                                          sitl_meta, attachments)
    finally:
        if sitl is not None:
            sitl.stop()
            if isinstance(url, BoundUdp):
                url.close()  # if the link never took it
    _report(result, log, args.json, log_problem)
    if result.interrupted:
        return 130
    return 0 if result.ok and log_problem is None else 1


def _mission_and_plan(args: argparse.Namespace) -> tuple[Mission, Plan]:
    src = args.source
    if src.endswith(".json"):
        for opt in ("planner", "seed", "max_iterations"):
            if getattr(args, opt) is not None:
                raise UsageError(f"--{opt.replace('_', '-')}", "a mission to plan (not a plan)",
                                 src)
        if args.param or args.contingency:
            raise UsageError("--param/--contingency", "a mission to plan (not a plan)", src)
        if not args.mission:
            raise UsageError("--mission", "the mission file that PLAN was made for", "nothing")
        mission = load_mission(args.mission)
        plan = Plan.read(src)
        mission = mission_for_plan_start(args.start, mission, plan.x0, src)
        check_plan_for_mission(mission, plan, src)
        v = verify(mission.problem, plan)
        if not v.ok:
            fv = v.first_violation
            raise UsageError(src, "a plan that satisfies its mission's spec",
                             f"{fv.name} fails ({fv.detail})" if fv else "a failing plan")
        return mission, plan
    mission = load_mission(src)
    mission = planning_choice(args, mission).mission(mission)
    with hard_deadline(mission.planner.time_limit_s, "planning",
                       "raise it with [planner] time_limit_s"):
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


def _fly_logged(mission: Mission, plan: Plan, url: str | BoundUdp, log: Path,
                args: argparse.Namespace,
                clock_rate: float | None, key: bytes | None = None,
                sitl_meta: dict[str, str] | None = None,
                attachments: Sequence[tuple[Path, bytes]] = ()
                ) -> tuple[FlightResult, str | None]:
    """Fly with the recorder (and the live view if asked); also return why the log is
    incomplete (None: it is whole)."""
    tty = sys.stderr.isatty()

    def progress(line: str) -> None:
        if line.startswith("["):
            if tty:  # overwrite the whole last line: no tail of a longer one stays
                sys.stderr.write("\r" + line[:110].ljust(110))
                sys.stderr.flush()
        else:
            if tty:
                sys.stderr.write("\n")
            print(line, flush=True)

    tmp = _log_temp(log)
    existed = log.exists()
    clock: Clock = LockstepClock() if args.lockstep else WALL
    rec = Recorder(tmp, clock=clock)
    live = _live_view(args.foxglove, rec)
    rec.start()
    promoted: list[bool] = []
    opened = False

    def tap(frame: Any) -> None:
        rec.frame(frame)
        if not promoted and frame.direction == "rx":  # the vehicle answered: the log is real
            promoted.append(True)
            rec.rename(log)

    try:
        link = (link_on(url, tap=tap, clock=clock, signing_key=key)
                if isinstance(url, BoundUdp) else open_link(url, tap=tap, signing_key=key,
                                                            clock=clock))
        opened = True
        rec.metadata("signing", {"enabled": str(key is not None).lower(),
                                 "key_id": link.signing_key_id or ""})
        if sitl_meta is not None:
            rec.metadata("sitl", sitl_meta)
        try:
            wait_for_lock(link, args.timeout)
            result = fly(mission, plan, link, rec, hold=args.hold, speed=clock_rate,
                         failsafe_hold=args.failsafe_hold, as_gcs=args.as_gcs,
                         progress=progress, heartbeat_timeout_s=args.timeout,
                         target_system=args.target_system)
            if isinstance(clock, LockstepClock):
                progress(lockstep_line(clock))
                rec.metadata("lockstep", lockstep_metadata(clock))
        except LinkError as exc:
            rec.log(f"error: {exc}", 4)
            raise
        finally:
            link.close()
            if tty:
                sys.stderr.write("\n")
    finally:
        for path, data in attachments:
            _attach(rec, path, data)
        rec.close()
        if not promoted and opened and not existed:  # a silent endpoint: keep its record
            fileio.promote(tmp, log, "--log")
        elif not promoted:  # a bad URL, or nothing answered: the previous log stays as it was
            tmp.unlink(missing_ok=True)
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


def _log_temp(log: Path) -> Path:
    """The log's new temporary file, after removing this log name's stale ones (left by a
    fly killed before its vehicle answered: older than STALE_TEMP_S, its process gone)."""
    head = f".{log.name}.{_TEMP_TAG}"
    for old in log.parent.glob(f"{glob.escape(head)}*.part"):
        pid = old.name[len(head):].split(".", 1)[0]
        try:
            if not pid.isdigit() or _alive(int(pid)) or \
                    time.time() - old.stat().st_mtime < STALE_TEMP_S:
                continue
            old.unlink()
        except OSError:
            continue  # gone already, or not ours to remove
    return fileio.new_temp(log, "--log", tag=f"{_TEMP_TAG}{os.getpid()}.")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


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


def _attach_error(name: str) -> Any:
    return lambda want, found: UsageError("--attach", want, f"{name}: {found}")


def _attach(rec: Recorder, path: Path, data: bytes) -> None:
    """Attach the file as it is now (a relay's counters change until the end); fall back
    to what was read at the start if it can no longer be read."""
    try:
        data = fileio.read_bytes(path, "attachment", _attach_error(str(path)))
    except UsageError as exc:
        rec.log(f"attached {path} as read at the start: {exc}", 3)
    media = "application/json" if path.suffix == ".json" else "application/octet-stream"
    rec.attach(path.name, data, media)


def _start_sitl(mission: Mission, speed: float, autopilot: str,
                key_file: str | None = None, lockstep: bool = False, vehicle: str = "px4"
                ) -> tuple[SitlProcess, BoundUdp]:
    """`python -m sim` at the mission's start (on the ground), sending to the ground's port,
    bound first (no other process can take it before the link opens on it)."""
    bound = bind_udp()
    port = bound.port
    options = SitlOptions.for_mission(mission, speed, autopilot, vehicle=vehicle)
    options.lockstep = lockstep
    extra = ("--signing-key-file", key_file) if key_file else ()
    try:
        sitl = SitlProcess(options, port, extra_args=extra).start()
    except BaseException:
        bound.close()
        raise
    pace = "lockstep" if lockstep else f"speed {speed:g}"
    print(f"sitl: started ({pace}, {autopilot}, {vehicle} vehicle), link {bound.url}")
    return sitl, bound


def _report(result: FlightResult, log: Path, as_json: bool, log_problem: str | None) -> None:
    if as_json:
        print_json({**result.to_dict(), "log": str(log), "log_ok": log_problem is None,
                    "log_error": log_problem})
        return
    if not result.flown:
        print(f"not flown: {result.reason}")
        print(f"  flown verdict: not flown ({result.sent_setpoints} stream setpoints sent)")
    else:
        print(f"flight: {'completed' if result.completed else 'ABORTED'}: {result.reason}")
    if result.flown and result.stream is not None:
        print(f"  {result.sent_setpoints} of {len(result.stream)} setpoints sent at "
              f"{result.stream.rate_hz:g} Hz (transit included), stretch "
              f"{result.stream.stretch:g}, skipped {result.skipped_setpoints}, max tracking "
              f"error {result.max_track_error_m:.3f} m")
    if result.flown and result.verdict is not None:
        ok = "SATISFIED" if result.completed else "not satisfied (the flight did not complete)"
        print(f"  flown verdict: {ok if result.verdict.ok else 'FAILED'}")
        for line in result.verdict.summary_lines():
            print("  " + line)
    elif result.flown:
        print("  flown verdict: none (too little track from the plan's start to judge)")
    if result.foreign_frames:
        print(f"  link: {sum(result.foreign_frames.values())} frames from other systems "
              "ignored (" + ", ".join(f"system {s}: {n}" for s, n in
                                      result.foreign_frames.items()) + ")")
    if log_problem is not None:
        print(f"  log incomplete: {log_problem} ({log})")
    else:
        print(f"  log {log}")
