"""Hostile inputs too big or too odd to keep as files: written on demand, deterministically.

Each function writes its files into a folder and returns {name: path}. The kinds follow
issue 17: sizes and counts past the limits, nesting and digit bombs, logs whose topics look
like a flight's but whose fields are wrong, and MCAP chunks that inflate past what they
claim. `tests/test_hostile.py` runs each through the CLI (one line, exit 2, nothing
written); the README's reliability section counts them.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import zstandard

from ras_mav.record import Recorder
from ras_mav.record import schemas as S

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
PAPER = """name = "paper"
[dynamics]
tau_s = 0.1
[start]
x = 0.5
y = 0.5
"""


def missions(out: Path) -> dict[str, Path]:
    """Name -> mission file; the expected key is in each file's first line."""
    boxes = "".join(f"[[unsafe]]\nx = [{1 + (i % 100) * 0.03}, {1.01 + (i % 100) * 0.03}]\n"
                    f"y = [{1 + (i // 100) * 0.03}, {1.01 + (i // 100) * 0.03}]\n"
                    for i in range(10_000))
    files = {
        "boxes-10000": "# expect: unsafe\n" + PAPER + boxes,
        "oversize": "# expect: (file)\n" + PAPER + "#" * (1 << 20) + "\n",
        "deep-array": "# expect: (syntax)\n" + PAPER + "deep = " + "[" * 5000 + "]" * 5000,
        "deep-tables": "# expect: (syntax)\n" + PAPER + "[" + ".".join(["t"] * 100) + "]\n",
        "int-5000-digits": "# expect: (syntax)\n" + PAPER.replace(
            "[start]", "[planner]\nseed = " + "9" * 5000 + "\n[start]"),
        "int-30-digits": "# expect: (content)\n" + PAPER.replace(
            "[start]", "[planner]\nseed = " + "9" * 30 + "\n[start]"),
    }
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, text in files.items():
        paths[name] = out / f"{name}.toml"
        paths[name].write_text(text)
    return paths


def plan_dict(steps: int = 3, tau: float = 0.1) -> dict:
    """A well-formed plan for paper.toml's start (inputs zero: it stays put)."""
    return {"format": "ras-mav.plan/1", "mission": "paper", "planner": "x", "params": {},
            "seed": 0, "tau": tau, "x0": [0.5, 0.0, 0.5, 0.0], "reach_index": 0,
            "inputs": [[0.0, 0.0]] * steps, "states": [[0.5, 0.0, 0.5, 0.0]] * (steps + 1),
            "stats": {}}


def plans(out: Path) -> dict[str, tuple[Path, str]]:
    """Name -> (plan file, the key its error must name)."""
    out.mkdir(parents=True, exist_ok=True)
    texts = {
        "steps-100001": (json.dumps(plan_dict(100_001)), "inputs"),
        "oversize": (json.dumps(plan_dict()), "(file)"),  # made sparse past 16 MiB below
        "deep-100000": ("[" * 100_000 + "]" * 100_000, "(content)"),
        "deep-100": (json.dumps({**plan_dict(), "stats": json.loads("[" * 100 + "]" * 100)}),
                     "(content)"),
        "int-5000-digits": (json.dumps(plan_dict()).replace('"seed": 0', '"seed": ' + "7" * 5000),
                            "(content)"),
        "nan-literal": (json.dumps(plan_dict()).replace('"tau": 0.1', '"tau": NaN'), "(content)"),
        "tau-1e308": (json.dumps(plan_dict(tau=1e308)), "tau"),
        "tau-1e-7": (json.dumps(plan_dict(tau=1e-7)), "tau"),
    }
    paths = {}
    for name, (text, key) in texts.items():
        paths[name] = (out / f"{name}.json", key)
        paths[name][0].write_text(text)
    with open(paths["oversize"][0], "r+b") as fh:
        fh.truncate((16 << 20) + 1)
    return paths


def _log(path: Path, fill) -> Path:
    rec = Recorder(path).start()
    fill(rec)
    rec.close()
    return path


def logs(out: Path) -> dict[str, Path]:
    """Name -> a flight log whose topics look like a flight's but whose fields are wrong
    (written by the project's own Recorder), or whose chunk is a decompression bomb."""
    out.mkdir(parents=True, exist_ok=True)
    frame = {"index": 0, "t_mono_ns": 1, "direction": "rx", "raw_b64": "", "sysid": 1,
             "compid": 1, "seq": 0, "msgid": 0, "name": "HEARTBEAT", "signed": False,
             "crc_ok": True}
    no_t = {k: v for k, v in frame.items() if k != "t_mono_ns"}
    setpoint = {"t_s": 0.0, "t_mono_ns": 1, "type_mask": 0, "pos_ned_m": [0, 0, 0]}
    plan_bad = {**plan_dict(), "params": [1, 2]}
    kinds = {
        "frame-no-t_mono_ns": lambda r: r.message(S.MAVLINK_RX, no_t),
        "frame-raw-number": lambda r: r.message(S.MAVLINK_RX, {**frame, "raw_b64": 5}),
        "setpoint-no-t_s": lambda r: r.message(S.SETPOINT, {k: v for k, v in setpoint.items()
                                                            if k != "t_s"}),
        "setpoint-pos-string": lambda r: r.message(S.SETPOINT, {**setpoint, "pos_ned_m": "x"}),
        "state-t_s-list": lambda r: r.message(S.VEHICLE_STATE, {"t_s": [1], "t_mono_ns": 1,
                                                                 "armed": 1, "landed": 0}),
        "phase-no-phase": lambda r: r.message(S.PHASE, {"t_mono_ns": 1}),
        "plan-params-list": lambda r: r.attach(S.ATTACH_PLAN, json.dumps(plan_bad).encode()),
        "plan-deep": lambda r: r.attach(S.ATTACH_PLAN, b"[" * 100_000 + b"]" * 100_000),
    }
    paths = {name: _log(out / f"{name}.mcap", fill) for name, fill in kinds.items()}
    paths["zstd-bomb-1GiB"] = _bomb(out / "zstd-bomb-1GiB.mcap", 1 << 30, 1 << 20)
    paths["zstd-claims-1GiB"] = _bomb(out / "zstd-claims-1GiB.mcap", 1 << 20, 1 << 30)
    return paths


def _bomb(path: Path, inflates_to: int, claims: int) -> Path:
    """A one-chunk MCAP file whose zstd records inflate to `inflates_to` bytes of zeros
    while the chunk record says `claims` (no content size in the zstd frame)."""
    cctx = zstandard.ZstdCompressor(level=3, write_content_size=False)
    comp = cctx.compressobj()
    piece, parts = bytes(16 << 20), []
    for _ in range(inflates_to // len(piece)):
        parts.append(comp.compress(piece))
    parts.append(comp.flush())
    data = b"".join(parts)
    comp_name = b"zstd"
    body = (struct.pack("<QQQI", 0, 0, claims, 0) + struct.pack("<I", len(comp_name))
            + comp_name + struct.pack("<Q", len(data)) + data)
    header_body = struct.pack("<I", 0) + struct.pack("<I", 0)  # profile "", library ""
    header = struct.pack("<BQ", 0x01, len(header_body)) + header_body
    chunk = struct.pack("<BQ", 0x06, len(body)) + body
    path.write_bytes(MAGIC + header + chunk)  # no footer: read as a cut log, chunk by chunk
    return path
