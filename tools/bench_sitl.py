"""Benchmark the built-in SITL: the speed factor it sustains, and loopback latency.

Runs the SITL as a subprocess (``python -m sim``) so it has its own interpreter and GIL, and
measures from the outside over 127.0.0.1:

1. For each speed factor, the achieved physics rate (steps per vehicle second, from the
   SITL's final counters line) and stream rates (LOCAL_POSITION_NED and ATTITUDE frames per
   vehicle second, counted by a raw UDP listener), against the nominal 250 / 30 / 20 Hz.
   A speed "holds" when the vehicle clock keeps up with S x wall time (>= 98 %) and both
   stream rates stay >= 95 % of nominal.
2. At speed 1: command -> COMMAND_ACK round trip, and setpoint -> telemetry latency (an
   acceleration setpoint flips the sign of the reported pitch in ATTITUDE), with ATTITUDE at
   its default 20 Hz and at 250 Hz. Baseline in the same run: a Python UDP echo round trip.

Usage: python tools/bench_sitl.py [--window-s 3] [--samples 200] [--speeds 1,2,5,...]
"""

from __future__ import annotations

import argparse
import re
import socket
import statistics
import subprocess
import sys
import threading
import time

from pymavlink import mavutil

MAV = mavutil.mavlink
NOMINAL_PHYSICS_HZ = 250.0
NOMINAL_HZ = {MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0, MAV.MAVLINK_MSG_ID_ATTITUDE: 20.0}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _sitl(args: list[str]) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim", "--listen", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline()
    if not line.startswith("sitl: ready"):
        proc.kill()
        raise RuntimeError(f"SITL did not start: {line!r}")
    return proc, int(re.search(r"listen=[\d.]+:(\d+)", line).group(1))


def _percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def bench_speed(speed: float, window_s: float) -> dict:
    """Achieved physics and stream rates at one speed factor, per vehicle second."""
    port = _free_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    rx.bind(("127.0.0.1", port))
    rx.settimeout(0.2)
    args = ["--target", f"127.0.0.1:{port}", "--speed", f"{speed:g}", "--start", "0,0,-10"]
    proc, sitl_port = _sitl([*args, "--duration", f"{window_s + 0.5:g}"])
    # arm: the vehicle then runs its position-hold loop every physics step (the costly path)
    packer = MAV.MAVLink(None, srcSystem=255, srcComponent=190)
    arm = packer.command_long_encode(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    rx.sendto(bytes(arm.pack(packer)), ("127.0.0.1", sitl_port))
    counts = dict.fromkeys(NOMINAL_HZ, 0)
    first_ms: dict[int, int] = {}
    last_ms: dict[int, int] = {}
    t_end = time.monotonic() + window_s + 2.0
    while time.monotonic() < t_end:
        try:
            data = rx.recv(2048)
        except TimeoutError:
            if proc.poll() is not None:
                break
            continue
        if len(data) < 12 or data[0] != 0xFD:
            continue
        msgid = data[7] | data[8] << 8 | data[9] << 16
        if msgid in counts:
            counts[msgid] += 1
            # time_boot_ms leads both payloads; MAVLink 2 strips trailing zero bytes
            ms = int.from_bytes(data[10 : 10 + min(4, data[1])], "little")
            first_ms.setdefault(msgid, ms)
            last_ms[msgid] = ms
    out, _ = proc.communicate(timeout=10)
    rx.close()
    m = re.search(r"counters t=([\d.]+)s steps=(\d+)", out)
    t_vehicle_s, steps = float(m.group(1)), int(m.group(2))
    wall_s = window_s + 0.5
    rates = {}
    for mid, n in counts.items():
        span_s = (last_ms.get(mid, 0) - first_ms.get(mid, 0)) / 1000.0
        rates[mid] = (n - 1) / span_s if span_s > 0 else 0.0
    return {
        "speed": speed,
        "clock": t_vehicle_s / (wall_s * speed),
        "physics_hz": steps / t_vehicle_s if t_vehicle_s > 0 else 0.0,
        "lpn_hz": rates[MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED],
        "att_hz": rates[MAV.MAVLINK_MSG_ID_ATTITUDE],
        "frames_per_wall_s": sum(counts.values()) / wall_s,
        "armed": "commands=1" in out,
    }


def holds(row: dict) -> bool:
    return (
        row["clock"] >= 0.98
        and row["armed"]
        and row["physics_hz"] >= 0.98 * NOMINAL_PHYSICS_HZ
        and row["lpn_hz"] >= 0.95 * NOMINAL_HZ[MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
        and row["att_hz"] >= 0.95 * NOMINAL_HZ[MAV.MAVLINK_MSG_ID_ATTITUDE]
    )


def bench_udp_echo(samples: int) -> list[float]:
    """Baseline: Python UDP round trip on loopback through an echo thread."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    srv.bind(("127.0.0.1", 0))
    srv.settimeout(1.0)
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            try:
                data, addr = srv.recvfrom(2048)
            except TimeoutError:
                continue
            srv.sendto(data, addr)

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    cli = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cli.settimeout(1.0)
    out = []
    for _ in range(samples):
        t0 = time.perf_counter()
        cli.sendto(b"x" * 60, srv.getsockname())
        cli.recv(2048)
        out.append(time.perf_counter() - t0)
    stop.set()
    th.join(2.0)
    cli.close()
    srv.close()
    return out


def _acc_setpoint(link, a_n: float) -> None:
    link.mav.set_position_target_local_ned_send(
        0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 0x0C3F, 0, 0, 0, 0, 0, 0, a_n, 0, 0, 0, 0
    )


def bench_latency(samples: int) -> dict[str, list[float]]:
    """Command->ACK and setpoint->ATTITUDE latency at speed 1 (wall seconds)."""
    port = _free_port()
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    proc, _ = _sitl(["--target", f"127.0.0.1:{port}", "--start", "0,0,-20", "--duration", "600"])
    res: dict[str, list[float]] = {"ack": [], "sp_att_20hz": [], "sp_att_250hz": []}
    try:
        link.wait_heartbeat(timeout=5)
        for _ in range(samples):
            t0 = time.perf_counter()
            link.mav.command_long_send(1, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, 9999, 0, 0, 0, 0, 0, 0)
            if link.recv_match(type="COMMAND_ACK", blocking=True, timeout=1) is not None:
                res["ack"].append(time.perf_counter() - t0)
        link.mav.command_long_send(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        _acc_setpoint(link, 0.0)
        link.set_mode("OFFBOARD")
        link.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        for key, interval_us in (("sp_att_20hz", 0), ("sp_att_250hz", 4000)):
            link.mav.command_long_send(
                1,
                1,
                MAV.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                MAV.MAVLINK_MSG_ID_ATTITUDE,
                interval_us,
                0,
                0,
                0,
                0,
                0,
            )
            a_n = 0.5
            for _ in range(samples):
                a_n = -a_n
                time.sleep(0.02)
                while link.recv_match(blocking=False) is not None:
                    pass
                t0 = time.perf_counter()
                _acc_setpoint(link, a_n)
                deadline = t0 + 1.0
                while time.perf_counter() < deadline:
                    att = link.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
                    # pitch = atan(-a_n / g): its sign shows the new acceleration is applied
                    if att is not None and att.pitch * a_n < 0:
                        res[key].append(time.perf_counter() - t0)
                        break
    finally:
        proc.kill()
        proc.communicate(timeout=5)
        link.close()
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--window-s", type=float, default=3.0)
    p.add_argument("--samples", type=int, default=200)
    p.add_argument("--speeds", default="1,2,5,10,20,40,80")
    args = p.parse_args(argv)
    speeds = [float(s) for s in args.speeds.split(",")]

    print("## SITL speed factor sweep (rates per vehicle second; nominal 250 / 30 / 20 Hz)\n")
    print(
        "| speed | vehicle clock / (S x wall) | physics Hz | LOCAL_POSITION_NED Hz "
        "| ATTITUDE Hz | frames/s wall | holds |"
    )
    print("|---:|---:|---:|---:|---:|---:|:---:|")
    best = None
    for s in speeds:
        row = bench_speed(s, args.window_s)
        ok = holds(row)
        best = s if ok else best
        print(
            f"| {s:g} | {row['clock']:.3f} | {row['physics_hz']:.1f} | {row['lpn_hz']:.1f} "
            f"| {row['att_hz']:.1f} | {row['frames_per_wall_s']:.0f} | {'yes' if ok else 'no'} |",
            flush=True,
        )
    print(f"\nHighest speed factor that holds: {best:g}\n" if best else "\nNo speed held\n")

    print(f"## Loopback latency at speed 1 ({args.samples} samples each, milliseconds)\n")
    print("| measurement | median ms | p99 ms | n |")
    print("|---|---:|---:|---:|")
    rows = [("baseline: Python UDP echo round trip", bench_udp_echo(args.samples))]
    lat = bench_latency(args.samples)
    rows += [
        ("COMMAND_LONG -> COMMAND_ACK round trip", lat["ack"]),
        ("setpoint -> ATTITUDE shows it (ATTITUDE 20 Hz)", lat["sp_att_20hz"]),
        ("setpoint -> ATTITUDE shows it (ATTITUDE 250 Hz)", lat["sp_att_250hz"]),
    ]
    for name, xs in rows:
        if xs:
            print(
                f"| {name} | {1e3 * statistics.median(xs):.2f} | "
                f"{1e3 * _percentile(xs, 0.99):.2f} | {len(xs)} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
