"""Benchmark of `ras-mav fly` on the built-in SITL; prints a Markdown table.

- setpoint send-interval jitter (median, p99, max of |interval - nominal|) at 50 Hz, at
  speed 1 (real time) and speed 10;
- wall time of a whole `fly --sitl` (plan, take-off, flight, stay, landing) at each speed;
- bytes and messages logged per second of flight (vehicle time);
- with `--live`, each speed is also flown with the live view (`fly --foxglove PORT`) and a
  real Foxglove WebSocket client subscribed to every channel, to show what the view costs.

Usage: python tools/bench_fly.py [--speeds 1,10,20] [--mission missions/paper.toml] [--live]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ras_mav.record import open_flight  # noqa: E402
from ras_mav.sitl_process import free_tcp_port  # noqa: E402


def _margin_mission(src: Path, out: Path) -> Path:
    out.write_text(src.read_text().replace("margin = 0.0", "margin = 0.1"))
    return out


def _viewer(url: str, stop: threading.Event, counts: dict[str, int]) -> None:
    """A Foxglove WebSocket client subscribed to every advertised channel until `stop`."""
    import websockets

    async def run() -> None:
        while not stop.is_set():
            try:
                ws = await websockets.connect(url, open_timeout=2, subprotocols=[
                    "foxglove.websocket.v1", "foxglove.sdk.v1"])
                break
            except OSError:
                await asyncio.sleep(0.05)
        else:
            return
        async with ws:
            n = 0
            while not stop.is_set():
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return
                if isinstance(raw, str):
                    msg = json.loads(raw)
                    if msg.get("op") == "advertise":
                        subs = [{"id": n + i, "channelId": c["id"]}
                                for i, c in enumerate(msg["channels"])]
                        n += len(subs)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    counts["messages"] = counts.get("messages", 0) + 1

    asyncio.run(run())


def run_once(mission: Path, speed: float, log: Path, live: bool = False) -> dict:
    import subprocess

    extra: list[str] = []
    stop, counts = threading.Event(), {"messages": 0}
    viewer = None
    if live:
        port = free_tcp_port()
        extra = ["--foxglove", str(port)]
        viewer = threading.Thread(target=_viewer, args=(f"ws://127.0.0.1:{port}", stop, counts),
                                  daemon=True)
        viewer.start()
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _RUNNER, str(mission), "--sitl", "--speed",
                        f"{speed:g}", "--log", str(log), *extra], capture_output=True,
                       text=True, timeout=600, cwd=ROOT)
    wall = time.perf_counter() - t0
    stop.set()
    if viewer is not None:
        viewer.join(5)
    fl = open_flight(log)
    sp = fl.setpoints
    stream = np.array([p == "stream" for p in sp.phase])
    t_ns = sp.t_mono_ns[stream]
    k = sp.t_s[stream]
    nominal_s = np.diff(k) / speed  # the wall interval each pair should have
    err_ms = np.abs(np.diff(t_ns) / 1e6 - nominal_s * 1e3)
    if len(err_ms) == 0:
        err_ms = np.array([np.nan])
        k = np.array([0.0])
    states = fl.states
    flight_s = float(states.t_s[-1] - states.t_s[0]) if len(states.t_s) > 1 else float("nan")
    n_msgs = sum(len(v) for v in fl.messages.values())
    return {"speed": speed, "live": live, "viewer_msgs": counts["messages"],
            "exit": r.returncode, "reason": _reason(r.stdout), "wall_s": wall,
            "jitter_median_ms": float(np.median(err_ms)), "jitter_p99_ms":
            float(np.percentile(err_ms, 99)), "jitter_max_ms": float(np.max(err_ms)),
            "skipped": int(round((k[-1] - k[0]) * 50 + 1 - len(k))),
            "bytes_per_s": log.stat().st_size / flight_s, "msgs_per_s": n_msgs / flight_s,
            "flight_s": flight_s}


def _reason(stdout: str) -> str:
    return next((ln.split(":", 1)[1].strip() for ln in stdout.splitlines()
                 if ln.startswith("flight:")), "")


_RUNNER = """
import argparse, sys
from ras_mav.cli import fly
p = argparse.ArgumentParser(prog="ras-mav")
fly.add_parser(p.add_subparsers())
a = p.parse_args(["fly", *sys.argv[1:]])
sys.exit(a.run(a))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default="1,10,20")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "paper.toml"))
    ap.add_argument("--live", action="store_true",
                    help="also fly each speed with the live view and a subscribed client")
    ap.add_argument("--repeat", type=int, default=1, help="flights per speed (and mode)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        mission = _margin_mission(Path(args.mission), Path(tmp) / "bench.toml")
        for s in [float(x) for x in args.speeds.split(",")]:
            for k in range(args.repeat):
                for live in ((False, True) if args.live else (False,)):
                    rows.append(run_once(mission, s, Path(tmp) / f"f{s:g}-{k}-{live}.mcap",
                                         live))
    print("| speed | live view (msgs to viewer) | exit | wall time s | flight s (vehicle) | "
          "jitter median ms | p99 ms | max ms | skipped | log bytes/s | log msgs/s | outcome |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        view = f"yes ({r['viewer_msgs']})" if r["live"] else "no"
        print(f"| {r['speed']:g} | {view} | {r['exit']} | {r['wall_s']:.1f} | "
              f"{r['flight_s']:.1f} | "
              f"{r['jitter_median_ms']:.3f} | {r['jitter_p99_ms']:.3f} | {r['jitter_max_ms']:.3f}"
              f" | {r['skipped']} | {r['bytes_per_s']:.0f} | {r['msgs_per_s']:.0f} |"
              f" {r['reason'][:60]} |")
    if args.live or args.repeat > 1:
        print("\n| speed | live view | flights | median of jitter medians ms | median p99 ms | "
              "worst max ms | completed |")
        print("|---|---|---|---|---|---|---|")
        for sp in sorted({r["speed"] for r in rows}):
            for live in sorted({r["live"] for r in rows}):
                g = [r for r in rows if r["speed"] == sp and r["live"] == live]
                print(f"| {sp:g} | {'yes' if live else 'no'} | {len(g)} | "
                      f"{np.median([r['jitter_median_ms'] for r in g]):.3f} | "
                      f"{np.median([r['jitter_p99_ms'] for r in g]):.3f} | "
                      f"{max(r['jitter_max_ms'] for r in g):.3f} | "
                      f"{sum(r['reason'].startswith('completed') for r in g)}/{len(g)} |")
    print("\njitter: |send interval − nominal interval| in wall ms between consecutive streamed "
          "setpoints; per second of flight = per vehicle second from first to last telemetry.")


if __name__ == "__main__":
    main()
