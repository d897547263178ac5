"""Hostile input (issue 17): every bad file, argument and URL gets one line and the right exit
status, bounded work, and nothing written or damaged.

Kinds: special files as inputs (FIFO, directory, devices), special files as outputs (a
device node, a FIFO, a symlink to a device, /proc), oversize and bomb inputs
(`tests/corpus/hostile.py`), hostile command lines (`tests/corpus/args.txt`), plans that do
not match their mission, the umask, the previous log kept, and the top-level catch-all.
"""

from __future__ import annotations

import json
import os
import shlex
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from ras_mav.cli.main import main
from ras_mav.record import Recorder
from ras_mav.record import schemas as S
from tests.conftest import MISSIONS, ROOT, run_cli

sys.path.insert(0, str(ROOT / "tests" / "corpus"))
import hostile  # noqa: E402

ARGS = [line for line in (ROOT / "tests" / "corpus" / "args.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")]


def one_line(r: subprocess.CompletedProcess | Result) -> str:
    err = r.stderr.strip()
    assert "Traceback" not in r.stderr, r.stderr
    assert len(err.splitlines()) == 1, r.stderr
    return err


class Result:
    """What the CLI did in this process (same entry point as the console script)."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def cli(capsys):
    """Run the CLI in this process (fast); argparse's exits count as the exit status."""

    def run(*args: str) -> Result:
        capsys.readouterr()
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
        out = capsys.readouterr()
        return Result(rc, out.out, out.err)

    return run


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    plan = d / "plan" / "plan.json"
    r = run_cli("plan", str(MISSIONS / "paper.toml"), "--out", str(plan.parent), "--no-figures")
    assert r.returncode == 0, r.stderr
    log = d / "small.mcap"
    with Recorder(log) as rec:
        rec.message(S.LOG, {"message": "hello"})
    return {"dir": d, "plan": plan, "log": log}


def special_files(d: Path) -> dict[str, Path]:
    """Name -> a path that is not a regular file (all safe to hand over as input)."""
    d.mkdir(parents=True, exist_ok=True)
    fifo = d / "fifo"
    if not fifo.exists():
        os.mkfifo(fifo)
    link = d / "link-to-zero"
    if not link.exists():
        link.symlink_to("/dev/zero")
    return {"fifo": fifo, "directory": d, "dev-zero": Path("/dev/zero"),
            "dev-urandom": Path("/dev/urandom"), "symlink-to-device": link}


SPECIAL_KIND = {"fifo": "FIFO", "directory": "directory", "dev-zero": "character device",
                "dev-urandom": "character device", "symlink-to-device": "character device"}


@pytest.mark.parametrize("role", ["mission", "plan", "log", "key", "attach"])
def test_special_files_as_input_are_refused_at_once(role, work, tmp_path, cli):
    """a FIFO never blocks (run in a child with a timeout), a device is never read: one
    line naming what was found."""
    for kind, path in special_files(tmp_path / "s").items():
        args = {
            "mission": ["plan", str(path), "--out", str(tmp_path / "o")],
            "plan": ["verify", str(path), "--mission", str(MISSIONS / "paper.toml")],
            "log": ["analyze", str(path)],
            "key": ["fly", "--signing-key-file", str(path), "--log", str(tmp_path / "f.mcap")],
            "attach": ["fly", "--attach", str(path), "--log", str(tmp_path / "f.mcap")],
        }[role]
        r = run_cli(*args, timeout=60) if kind == "fifo" else cli(*args)
        assert r.returncode == 2, (kind, r.stderr)
        assert SPECIAL_KIND[kind] in one_line(r), (kind, r.stderr)
    assert not (tmp_path / "o").exists() and not (tmp_path / "f.mcap").exists()


def _device_like_outputs(d: Path) -> dict[str, Path]:
    """Output paths that must be refused. A device node of our own (as root, a copy of
    /dev/full's numbers in a temporary folder) and a symlink to /dev/full: a buggy rename
    would replace only these, never the real /dev/full."""
    d.mkdir(parents=True, exist_ok=True)
    out = {"fifo": d / "out.fifo", "symlink-to-dev-full": d / "link-to-full",
           "directory": d / "a-dir", "proc": Path("/proc/self/status")}
    os.mkfifo(out["fifo"])
    out["symlink-to-dev-full"].symlink_to("/dev/full")
    out["directory"].mkdir()
    if os.geteuid() == 0:
        node = d / "full-node"
        os.mknod(node, stat.S_IFCHR | 0o666, os.stat("/dev/full").st_rdev)
        out["device-node"] = node
    return out


@pytest.mark.parametrize("option", ["--tlog", "--report", "--salvage"])
def test_analyze_refuses_a_special_output_before_any_work(option, work, tmp_path, cli):
    for kind, path in _device_like_outputs(tmp_path / option.strip("-")).items():
        before = os.lstat(path).st_mode
        r = cli("analyze", str(work["log"]), option, str(path))
        assert r.returncode == 2, (kind, r.stdout, r.stderr)
        assert str(path) in one_line(r) and r.stdout == ""
        assert os.lstat(path).st_mode == before, kind  # still what it was
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_special_outputs_of_every_writer(work, tmp_path, cli):
    outs = _device_like_outputs(tmp_path / "o")
    for kind, path in outs.items():
        before = os.lstat(path).st_mode
        for args in (["compile", str(work["plan"]), "--mission", str(MISSIONS / "paper.toml"),
                      "--out", str(path)],
                     ["fly", "--log", str(path)],
                     ["relay", "--ground", "127.0.0.1:14540", "--duration", "1",
                      "--stats-json", str(path)]):
            r = cli(*args)
            assert r.returncode == 2, (kind, args, r.stderr)
            one_line(r)
            assert os.lstat(path).st_mode == before, (kind, args)


@pytest.mark.parametrize("line", ARGS, ids=[a.split("|", 1)[1].strip()[:60] for a in ARGS])
def test_hostile_command_lines(line, work, tmp_path, cli):
    code, text = line.split("|", 1)
    out = tmp_path / "out"
    args = shlex.split(text.format(mission=MISSIONS / "paper.toml",
                                   framed=MISSIONS / "paper-framed.toml", plan=work["plan"],
                                   log=work["log"], out=out))
    r = cli(*args)
    assert r.returncode == int(code), (args, r.stdout, r.stderr)
    err = one_line(r)
    assert "np.float64" not in err
    assert not out.exists() or not any(out.rglob("*")), list(out.rglob("*"))


def test_generated_missions(tmp_path, cli):
    for name, path in hostile.missions(tmp_path).items():
        key = path.read_text().split("\n", 1)[0].split("expect:", 1)[1].strip()
        r = cli("plan", str(path), "--out", str(tmp_path / "o"))
        assert r.returncode == 2, (name, r.stderr)
        assert f"{path}: {key}:" in one_line(r), name
    assert not (tmp_path / "o").exists()


def test_generated_plans(tmp_path, cli):
    for name, (path, key) in hostile.plans(tmp_path).items():
        r = cli("verify", str(path), "--mission", str(MISSIONS / "paper.toml"))
        assert r.returncode == 2, (name, r.stderr)
        assert f"{path}: {key}:" in one_line(r), name


def test_generated_logs_and_bombs_in_bounded_memory(tmp_path, cli):
    """wrong fields under flight topics, and zstd chunks that inflate past their claim:
    one line, exit 2, and (for the 1 GiB bomb) well under the chunk cap in memory."""
    for name, path in hostile.logs(tmp_path).items():
        r = cli("analyze", str(path), "--json")
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert str(path) in one_line(r), name
    # VmHWM, not ru_maxrss: a child keeps its parent's ru_maxrss across fork and exec, so
    # under a big pytest process ru_maxrss reports the parent's peak, not the child's.
    probe = ("import sys; from ras_mav.cli.main import main; rc = main(sys.argv[1:]);"
             "hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')];"
             "print(int(hwm[0].split()[1]) // 1024, rc)")
    r = subprocess.run([sys.executable, "-c", probe, "analyze",
                        str(tmp_path / "zstd-bomb-1GiB.mcap")],
                       capture_output=True, text=True, timeout=60)
    rss_mb, rc = map(int, r.stdout.split())
    assert rc == 2 and rss_mb < 400, (rss_mb, r.stderr)


def _plan_variant(work, tmp_path, **change) -> Path:
    data = json.loads(work["plan"].read_text())
    data.update(change)
    path = tmp_path / "variant.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("change,key", [({"tau": 0.05}, "tau"),
                                        ({"x0": [0.6, 0.0, 0.5, 0.0]}, "x0"),
                                        ({"mission": "another"}, "mission")])
def test_verify_a_plan_for_another_mission_is_bad_input(change, key, work, tmp_path, cli):
    path = _plan_variant(work, tmp_path, **change)
    r = cli("verify", str(path), "--mission", str(MISSIONS / "paper.toml"))
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"{path}: {key}:" in one_line(r)


def test_verify_time_limit_bounds_the_work(work, tmp_path, cli):
    data = json.loads(work["plan"].read_text())
    n = 100_000  # the largest plan a file may hold; the 1 ms limit passes during the check
    data["inputs"] = data["inputs"] + [[0.0, 0.0]] * (n - len(data["inputs"]))
    data["states"] = data["states"] + [data["states"][-1]] * (n + 1 - len(data["states"]))
    path = tmp_path / "long.json"
    path.write_text(json.dumps(data))
    r = cli("verify", str(path), "--mission", str(MISSIONS / "paper.toml"),
            "--time-limit", "0.001")
    assert r.returncode == 1 and "time limit" in one_line(r), r.stderr


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_follow_the_umask(umask, mode, tmp_path):
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "ras_mav", "plan", str(MISSIONS / "paper.toml"),
                        "--out", str(out)], capture_output=True, text=True, timeout=120,
                       preexec_fn=lambda: os.umask(umask))
    assert r.returncode == 0, r.stderr
    for f in ("plan.json", "path.png"):
        assert stat.S_IMODE((out / f).stat().st_mode) == mode, f
    assert not list(out.glob(".*"))  # no temporary file left


def test_failed_connect_keeps_the_previous_log(tmp_path):
    from ras_mav.sitl_process import free_udp_port

    log = tmp_path / "flight.mcap"
    log.write_bytes(b"the previous flight")
    for url, code in (("nonsense:::", 2), (f"udpin:127.0.0.1:{free_udp_port()}", None)):
        r = run_cli("fly", str(MISSIONS / "paper-framed.toml"), "--connect", url, "--timeout",
                    "0.5", "--log", str(log), timeout=60)
        assert r.returncode != 0 and (code is None or r.returncode == code), r.stderr
        assert "Traceback" not in r.stderr
        assert log.read_bytes() == b"the previous flight", url
        assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.mcap"]


def test_an_unexpected_error_is_one_line_and_a_hint(monkeypatch, capsys, tmp_path):
    import ras_mav.cli.plan as plan_cli

    def broken(*_a, **_k):
        raise RuntimeError("a bug\nover two lines")

    monkeypatch.setattr(plan_cli, "solve_mission", broken)
    args = ["plan", str(MISSIONS / "paper.toml"), "--out", str(tmp_path / "o")]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "internal error: RuntimeError: a bug over" \
        in err and "--debug" in err and "report" in err
    assert main([*args, "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_planning_time_limit_is_held(tmp_path, cli):
    """200 boxes and a 1 ms limit: the planner's stages are longer, the limit still ends it."""
    boxes = "".join(f"[[unsafe]]\nx = [{0.6 + (i % 20) * 0.2}, {0.65 + (i % 20) * 0.2}]\n"
                    f"y = [{1.0 + (i // 20) * 0.3}, {1.05 + (i // 20) * 0.3}]\n"
                    for i in range(200))
    mission = tmp_path / "boxes.toml"
    mission.write_text(hostile.PAPER + boxes)
    import time

    t0 = time.monotonic()
    r = cli("plan", str(mission), "--time-limit", "0.001", "--out", str(tmp_path / "o"))
    # the planner's own limit (TIMEOUT) or, past its grace, the backstop's one line
    assert r.returncode == 1, r.stdout + r.stderr
    assert "timeout" in r.stdout or "time limit of 0.001 s" in one_line(r), r.stdout + r.stderr
    assert time.monotonic() - t0 < 10 and not (tmp_path / "o" / "plan.json").exists()


def test_a_log_past_its_size_limit_is_refused_before_reading(tmp_path, cli):
    """A real log made sparse past the default limit (96 MiB, about 75 min of PX4-rate
    flight): one line naming the limit and the size found, exit 2; under --max-input-mb it
    is read (and found damaged, not too big)."""
    from ras_mav.fileio import LIMITS_BYTES

    path = hostile.logs(tmp_path / "l")["frame-raw-number"]
    big = tmp_path / "big.mcap"
    big.write_bytes(path.read_bytes())
    with big.open("r+b") as fh:
        fh.truncate(LIMITS_BYTES["log"] + 1)
    r = cli("analyze", str(big))
    assert r.returncode == 2
    assert "expected a log file of at most 96 MiB" in one_line(r), r.stderr
    r = cli("analyze", str(big), "--max-input-mb", "200")
    assert r.returncode == 2 and "at most" not in one_line(r), r.stderr
