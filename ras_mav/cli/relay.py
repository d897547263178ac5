"""`ras-mav relay`: a fault-injecting UDP relay between a ground tool and a vehicle."""

from __future__ import annotations

import argparse
import signal
import sys
import time

from ras_mav.cli._common import SEED, add_target_system, number
from ras_mav.errors import UsageError
from ras_mav.fileio import check_output, write_json_atomic
from ras_mav.relay import Relay, parse_faults


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "relay", help="fault-injecting UDP relay between a ground tool and a vehicle",
        description="Forward MAVLink datagrams between a vehicle and a ground tool on "
        "127.0.0.1 with seeded faults per direction. Point the vehicle at "
        "127.0.0.1:VEHICLE_PORT (e.g. ras-mav sitl --target 127.0.0.1:VEHICLE_PORT).",
        epilog="faults: --fault DIR:KEY=VALUE with DIR up (ground->vehicle), down or both; "
        "KEY one of loss, duplicate, reorder (probabilities), burst_rate_hz, "
        "burst_mean_s (bursts of total loss), delay_s, jitter_s (seconds), "
        "outage=START,DURATION (seconds; DURATION inf = "
        "permanent, repeatable). Example: --fault both:loss=0.1 --fault up:outage=5,2")
    p.add_argument("--ground", required=True, metavar="HOST:PORT",
                   help="where the ground tool listens (udpin), e.g. 127.0.0.1:14540")
    p.add_argument("--vehicle-port", type=number(0, 65535, integer=True), default=0,
                   help="port the vehicle sends to (default: a free one, printed)")
    p.add_argument("--fault", action="append", default=[], metavar="DIR:KEY=VALUE")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the fault draws")
    p.add_argument("--duration", type=number(0.001, 1e7, "s"),
                   help="stop after this many seconds")
    p.add_argument("--stats-json", metavar="FILE",
                   help="write the counters here every second and at exit")
    add_target_system(p, "send the ground's datagrams to")
    p.set_defaults(run=run)


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError("--ground", "HOST:PORT", text)
    return host, int(port)


def run(args: argparse.Namespace) -> int:
    if args.stats_json:
        check_output(args.stats_json, "--stats-json")
    up, down = parse_faults(args.fault)
    ground = _address(args.ground)
    if not 0 <= args.vehicle_port < 65536:
        raise UsageError("--vehicle-port", "a port number", args.vehicle_port)
    try:
        relay = Relay(ground, up, down, seed=args.seed, vehicle_port=args.vehicle_port,
                      target_system=args.target_system)
    except OSError as exc:
        raise UsageError("--vehicle-port", "a free port", f"{args.vehicle_port}: {exc}") from None
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    relay.start()
    print(f"relay: ready vehicle_port={relay.vehicle_port} ground={ground[0]}:{ground[1]} "
          f"seed={args.seed}", flush=True)
    t0 = time.monotonic()
    try:
        while not stopping and (args.duration is None or time.monotonic() - t0 < args.duration):
            time.sleep(min(1.0, 0.1 if args.duration else 1.0))
            if args.stats_json:
                write_json_atomic(args.stats_json, relay.stats.to_dict())
    except KeyboardInterrupt:
        pass
    finally:
        relay.stop()
        if args.stats_json:
            write_json_atomic(args.stats_json, relay.stats.to_dict())
        print(f"relay: stopped {relay.stats_json()}", file=sys.stdout, flush=True)
    return 0
