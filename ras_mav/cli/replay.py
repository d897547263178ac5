"""`ras-mav replay FLIGHT.mcap --to URL | --sitl [--check]`: re-stream a recorded flight."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ras_mav.analyze import replay
from ras_mav.cli._common import add_target_system, number, print_json
from ras_mav.errors import UsageError
from ras_mav.fileio import check_output
from ras_mav.link.transport import open_link
from ras_mav.record import open_flight


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="re-send a log's recorded frames to an endpoint, recording a new log",
        description="Re-send every frame the ground sent in FLIGHT.mcap (heartbeats, "
        "commands, setpoints) byte for byte with its original timing, to --to URL or to a "
        "fresh built-in SITL started as the original was (--sitl), and record the session "
        "as a new flight log. --check compares the two flown tracks: exit 0 within "
        f"{replay.REPLAY_TOL_M:g} m, 1 beyond, 2 bad input.")
    p.add_argument("log", help="flight log (.mcap) to replay")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--to", metavar="URL",
                       help="pymavlink URL of the endpoint (udpin:HOST:PORT, udpout:..., tcp:...)")
    where.add_argument("--sitl", action="store_true",
                       help="a fresh SITL with the recorded start, disturbances and seed")
    p.add_argument("--speed", type=number(0.01, 100), default=None,
                   help="playback rate against the recording (2 = twice as fast; with --sitl "
                   "the SITL's speed factor scales too). Default 1; with --sitl, slowed so "
                   f"the SITL runs at most {replay.SITL_SPEED_MAX:g}x, where host jitter stays "
                   "within the tolerance")
    p.add_argument("--log", dest="out", default=None, metavar="NEW.mcap",
                   help="the new flight log (default: FLIGHT.replay.mcap beside FLIGHT)")
    p.add_argument("--check", action="store_true",
                   help="report the largest deviation between the two flown tracks")
    p.add_argument("--tolerance", type=number(1e-6, 1000, "m"), default=replay.REPLAY_TOL_M,
                   metavar="M",
                   help=f"--check tolerance, m (default {replay.REPLAY_TOL_M:g})")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_target_system(p, "with --to, replay to")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path(args.log).with_suffix(".replay.mcap")
    check_output(out, "--log")
    src = open_flight(args.log)
    if out.resolve() == Path(args.log).resolve():
        raise UsageError("--log", "a new file, not the log being replayed", str(out))
    if args.to:
        open_link(args.to).close()  # a bad URL fails here, in one line, before any sending
        result = replay.replay(src, args.to, out, 1.0 if args.speed is None else args.speed,
                               target_system=args.target_system)
    else:
        if args.target_system is not None:
            raise UsageError("--target-system", "--to URL (the built-in SITL is system 1)",
                             "--sitl")
        speed = args.speed
        if speed is None:
            speed = min(1.0, replay.SITL_SPEED_MAX / replay.sitl_options_of(src).speed)
        result = replay.replay_sitl(src, out, speed)
    dev = None
    if args.check:
        dev = replay.deviation(src, open_flight(out), args.tolerance)
    if args.json:
        print_json({**result.to_dict(), "check": dev.to_dict() if dev else None})
    else:
        print(f"replay: {result.frames_sent} frames ({result.setpoints} setpoints) in "
              f"{result.duration_wall_s:.1f} s wall -> {out}")
        if dev is not None:
            verdict = "REPRODUCED" if dev.ok else "DEVIATES"
            print(f"check: {verdict}: largest deviation {dev.max_m:.4f} m at t = "
                  f"{dev.at_t_s:.2f} s (RMS {dev.rms_m:.4f} m over {dev.compared_s:.1f} s), "
                  f"tolerance {dev.tolerance_m:g} m")
    sys.stdout.flush()
    return 0 if dev is None or dev.ok else 1
