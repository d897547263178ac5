"""Command line: `python -m sim ...` and `ras-mav sitl ...` (which calls main(argv)).

Prints one `sitl: ready ...` line once listening, then one line per event, and a final
counters line on exit (Ctrl-C, SIGTERM or --duration). Exit 0 on a clean stop.
"""

from __future__ import annotations

import argparse
import math
import signal
import stat
import sys
import threading
from pathlib import Path
from typing import NoReturn

from .config import SitlConfig
from .disturbances import DisturbanceConfig
from .lockstep import tick_ms
from .params import SPECS
from .persona import PERSONAS
from .server import SitlServer


def _floats(n: int, what: str):
    def parse(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        if len(parts) != n:
            raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers")
        try:
            return tuple(float(p) for p in parts)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{what}: {exc}") from None

    return parse


def _gust(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"gust: {exc}") from None
    if len(vals) == 1:
        vals.append(2.0)
    if len(vals) != 2 or vals[0] < 0 or vals[1] <= 0:
        raise argparse.ArgumentTypeError("gust: SIGMA[,TAU_S] with SIGMA >= 0, TAU_S > 0")
    return vals[0], vals[1]


def _hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"target {text!r}: expected HOST:PORT")
    return host, int(port)


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not name or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"param {text!r}: expected NAME=NUMBER")
    return name.strip().upper(), number


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, found {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, found {text!r}")
    return v


def _ranged(lo: float, hi: float, integer: bool = False):
    """A number in [lo, hi] (no nan, no inf), the range named in the error."""
    span = f"[{int(lo)}, {int(hi)}]" if integer else f"[{lo:g}, {hi:g}]"
    want = f"a whole number in {span}" if integer else f"a number in {span}"

    def parse(text: str) -> float:
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, found {text!r}") from None
        if not (math.isfinite(v) and lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"expected {want}, found {text!r}")
        return v

    return parse


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, not the whole usage
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="sitl",
        description="Double-integrator multicopter SITL speaking MAVLink 2 over UDP (PX4-like).",
    )
    p.add_argument("--autopilot", choices=sorted(PERSONAS), default="px4")
    p.add_argument("--speed", type=_ranged(0.01, 100), default=1.0,
                   help="vehicle clock speed factor, 0.01-100")
    p.add_argument("--instance", type=_ranged(0, 1000, True), default=0,
                   help="added to all default ports, 0-1000")
    p.add_argument(
        "--start",
        type=_floats(3, "start"),
        default=(0.0, 0.0, 0.0),
        metavar="N,E,D",
        help="start position, m, local NED (D<0 is airborne)",
    )
    p.add_argument(
        "--home",
        type=_floats(3, "home"),
        default=None,
        metavar="LAT,LON,ALT",
        help="home latitude, longitude (deg) and altitude AMSL (m)",
    )
    p.add_argument(
        "--target",
        type=_hostport,
        action="append",
        default=None,
        metavar="HOST:PORT",
        help="send to (repeatable); default :14540 and :14550",
    )
    p.add_argument(
        "--listen",
        type=_ranged(0, 65535, True),
        default=None,
        metavar="PORT",
        help="local UDP port (default 14580+instance, 0 = ephemeral)",
    )
    p.add_argument("--bind", default="127.0.0.1", metavar="HOST", help="local bind address")
    p.add_argument(
        "--wind",
        type=_floats(2, "wind"),
        default=(0.0, 0.0),
        metavar="N,E",
        help="constant disturbance acceleration, m/s^2",
    )
    p.add_argument(
        "--gust",
        type=_gust,
        default=(0.0, 2.0),
        metavar="SIGMA[,TAU_S]",
        help="gust acceleration std (m/s^2) and correlation time (s)",
    )
    p.add_argument(
        "--gust-pulse",
        type=_floats(4, "gust-pulse"),
        default=(),
        metavar="T_S,DUR_S,N,E",
        help="a gust pulse: N,E m/s^2 from T_S for DUR_S seconds of simulated time",
    )
    p.add_argument("--noise-pos", type=_ranged(0, 100), default=0.0, metavar="M")
    p.add_argument("--noise-vel", type=_ranged(0, 100), default=0.0, metavar="MPS")
    p.add_argument("--lag-s", type=_ranged(0, 10), default=0.0, metavar="S",
                   help="actuator lag tau")
    p.add_argument("--seed", type=_ranged(0, 2**63 - 1, True), default=0)
    p.add_argument("--signing-key", default=None, metavar="HEX64")
    p.add_argument("--signing-key-file", type=Path, default=None, metavar="PATH")
    p.add_argument(
        "--accel-max",
        type=_positive,
        default=None,
        help="MPC_ACC_HOR, m/s^2 (ideal: per axis, default 1; px4: auto modes, default 3)",
    )
    p.add_argument(
        "--speed-max",
        type=_positive,
        default=None,
        help="MPC_XY_VEL_MAX, m/s (ideal: per axis, default 1; px4: norm, default 12)",
    )
    p.add_argument(
        "--vehicle",
        choices=("ideal", "px4"),
        default="px4",
        help="ideal: the paper's double integrator; px4: PX4's position controller + tilt lag",
    )
    p.add_argument(
        "--px4-defaults",
        action="store_true",
        help="every PX4 default at once (now the defaults): --vehicle px4 --takeoff-floor "
        "--link-rates px4",
    )
    p.add_argument(
        "--takeoff-floor",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="PX4: MIS_TAKEOFF_ALT is the minimum NAV_TAKEOFF height (default; "
        "--no-takeoff-floor: any height)",
    )
    p.add_argument(
        "--rc",
        action="store_true",
        help="a valid RC is present (PX4's manual failsafe fall-backs can run)",
    )
    p.add_argument(
        "--gcs-target",
        type=_hostport,
        action="append",
        default=None,
        metavar="HOST:PORT",
        help="send to (repeatable) on a normal-mode link (PX4 GCS rates)",
    )
    p.add_argument(
        "--link-rates",
        choices=("px4", "compat"),
        default="px4",
        help="px4 (default): PX4's per-link stream tables; compat: one table on every link",
    )
    p.add_argument(
        "--param",
        type=_param,
        action="append",
        default=None,
        metavar="NAME=VALUE",
        help="starting parameter value (repeatable), e.g. COM_OBL_RC_ACT=0",
    )
    p.add_argument("--physics-hz", type=_ranged(10, 10000), default=250.0)
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="vehicle time advances only as the ground grants it (see README, Lockstep); "
        "--speed is then unused",
    )
    p.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="stop after S seconds of wall time",
    )
    p.add_argument(
        "--truth-csv",
        type=Path,
        default=None,
        metavar="PATH",
        help="true state at 50 Hz vehicle time",
    )
    return p


class KeyFileError(ValueError):
    pass


def _parse_key(text: str) -> bytes:
    text = text.strip()
    if len(text) != 64:
        raise KeyFileError("signing key must be 64 hex digits (32 bytes)")
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise KeyFileError("signing key must be 64 hex digits (32 bytes)") from None


def _load_key(args: argparse.Namespace) -> bytes | None:
    if args.signing_key is not None and args.signing_key_file is not None:
        raise KeyFileError("give --signing-key or --signing-key-file, not both")
    if args.signing_key is not None:
        return _parse_key(args.signing_key)
    if args.signing_key_file is None:
        return None
    path: Path = args.signing_key_file
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        raise KeyFileError(f"signing key file: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(
            f"signing key file {path} must not be group/world accessible (chmod 600)"
        )
    data = path.read_bytes()
    if len(data) == 32:
        return data
    return _parse_key(data.decode("ascii", "replace"))


class ParamArgError(ValueError):
    pass


def _start_params(args: argparse.Namespace) -> dict[str, float]:
    """--param values plus --accel-max / --speed-max, each checked against its range."""
    specs = {s.name: s for s in SPECS}
    values = dict(args.param or [])
    if args.accel_max is not None:
        values["MPC_ACC_HOR"] = args.accel_max
    if args.speed_max is not None:
        values["MPC_XY_VEL_MAX"] = args.speed_max
    for name, value in values.items():
        spec = specs.get(name)
        if spec is None:
            raise ParamArgError(f"--param {name}: unknown parameter")
        if not spec.min_value <= value <= spec.max_value or (spec.integer and value != int(value)):
            kind = "an integer " if spec.integer else ""
            raise ParamArgError(
                f"--param {name}={value:g}: expected {kind}in [{spec.min_value:g}, "
                f"{spec.max_value:g}]"
            )
    return values


def config_from_args(args: argparse.Namespace) -> SitlConfig:
    dist = DisturbanceConfig(
        wind_ne_mps2=tuple(args.wind),
        gust_sigma_mps2=args.gust[0],
        gust_tau_s=args.gust[1],
        pulse=tuple(args.gust_pulse),
        noise_pos_m=args.noise_pos,
        noise_vel_mps=args.noise_vel,
        lag_s=args.lag_s,
        seed=args.seed,
    )
    cfg = SitlConfig(
        autopilot=args.autopilot,
        speed=args.speed,
        instance=args.instance,
        start_ned_m=tuple(args.start),
        targets=args.target,
        gcs_targets=args.gcs_target,
        listen_port=args.listen,
        bind_host=args.bind,
        vehicle="px4" if args.px4_defaults else args.vehicle,
        # MIS_TAKEOFF_ALT's floor is PX4's (navigator takeoff.cpp); ArduPilot has none
        takeoff_floor=(args.takeoff_floor or args.px4_defaults) and args.autopilot == "px4",
        rc_present=args.rc,
        link_rates="px4" if args.px4_defaults else args.link_rates,
        params=_start_params(args),
        disturbances=dist,
        signing_key=_load_key(args),
        physics_hz=args.physics_hz,
        truth_csv=args.truth_csv,
        duration_s=args.duration,
        lockstep=args.lockstep,
    )
    if args.home is not None:
        cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_m = args.home
    return cfg


def _say(line: str) -> None:
    print(line, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the SITL until Ctrl-C, SIGTERM or --duration; 0 on a clean stop."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cfg = config_from_args(args)
        if cfg.lockstep:
            tick_ms(cfg.physics_hz)
    except (KeyFileError, ParamArgError, ValueError) as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    cfg.on_event = _say
    try:
        server = SitlServer(cfg)
    except OSError as exc:
        print(
            f"sitl: error: cannot bind {cfg.bind_host}:{cfg.resolved_listen_port()}: "
            f"{exc.strerror}",
            file=sys.stderr,
        )
        return 1
    stop = threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        server.start()
        _say(server.ready_line())
        while not stop.is_set() and server._thread is not None and server._thread.is_alive():
            stop.wait(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        _say(server.counters_line())
        sys.stdout.flush()
    return 0
