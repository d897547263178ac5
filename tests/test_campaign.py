"""`ras-mav campaign` in plan mode on the local pool: a seeded grid on the paper's field,
spec errors, results read back with pyarrow, worker deaths, --resume after a kill, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import MISSIONS, run_cli

from ras_mav.campaign import expand, load_spec
from ras_mav.cli.main import main

# A mission whose target is a 1 mm pinhole: reachable (the geometric check lets it through),
# but rrt-paper practically never stops inside it, so it searches until its time limit and
# each case lasts a known time (a worker can be killed in the middle of one).
WALLED = """
name = "walled"
[target]
x = [4.5, 4.501]
y = [4.5, 4.501]
[start]
x = 0.5
y = 0.5
[planner]
name = "rrt-paper"
time_limit_s = {limit}
max_iterations = 400000
"""


def write_spec(tmp: Path, body: str, name: str = "spec.toml") -> Path:
    path = tmp / name
    path.write_text(body)
    return path


def grid_spec(tmp: Path, nx: int, ny: int, name: str = "grid") -> Path:
    return write_spec(tmp, f"""
[campaign]
name = "{name}"
missions = ["{(MISSIONS / 'paper.toml').as_posix()}"]
planners = ["route-lp"]
[campaign.starts]
grid = [{nx}, {ny}]
""", f"{name}.toml")


def walled_spec(tmp: Path, starts: int, limit_s: float) -> Path:
    (tmp / "walled.toml").write_text(WALLED.format(limit=limit_s))
    xs = ", ".join(f"[{0.3 + 0.2 * i}, 0.0, 0.5, 0.0]" for i in range(starts))
    return write_spec(tmp, f"""
[campaign]
name = "walled"
missions = ["walled.toml"]
[campaign.starts]
list = [{xs}]
""", "walled-spec.toml")


def descendants(pid: int) -> dict[int, int]:
    """{descendant pid: depth below pid}, from /proc."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                parent[int(d.name)] = int(fields[1])
            except (OSError, IndexError, ValueError):
                pass
    out: dict[int, int] = {}
    frontier = {pid: 0}
    while frontier:
        nxt = {}
        for p, depth in frontier.items():
            for child, par in parent.items():
                if par == p and child not in out:
                    out[child] = depth + 1
                    nxt[child] = depth + 1
        frontier = nxt
    return out


def pool_workers(pid: int) -> set[int]:
    """The pool's worker processes: children of its forkserver (grandchildren of pid)."""
    return {p for p, depth in descendants(pid).items() if depth == 2}


def start_campaign(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ras_mav", "campaign", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def wait_for(cond, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def parts(out: Path) -> list[Path]:
    return sorted((out / "results.parquet").glob("part-*.parquet"))


def test_plan_grid_on_the_paper_field(tmp_path):
    """A 6x6 grid: one row per case with a stable id; starts inside boxes are invalid rows;
    every other start is solved and verified; the report is self-contained."""
    spec = grid_spec(tmp_path, 6, 6)
    out = tmp_path / "out"
    r = run_cli("campaign", str(spec), "--out", str(out), "--workers", "2", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["ran"] == 36 and summary["failures"] == 0
    table = pq.read_table(out / "results.parquet")
    rows = table.to_pylist()
    ids = [row["case_id"] for row in rows]
    assert len(ids) == 36 == len(set(ids))
    assert sorted(ids) == sorted(c.case_id for c in expand(load_spec(spec)))
    mission = load_spec(spec).missions[0][1]
    for row in rows:
        inside = any(b.contains(row["start_x"], row["start_y"]) for b in mission.problem.unsafe)
        assert row["status"] == ("invalid" if inside else "solved"), row
        if inside:
            assert "inside unsafe box" in row["message"] and not row["passed"]
        else:
            assert row["verified"] and row["passed"] and row["min_clearance"] > 0
            assert 0 <= row["reach_time_s"] <= row["flight_duration_s"]
            assert row["planning_time_s"] > 0 and row["margin_used"] >= 0
        assert row["start_vx"] == row["start_vy"] == 0.0 and row["attempts"] == 1
    assert {row["start_x"] for row in rows} == {(i + 0.5) * 5 / 6 for i in range(6)}
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 and "Worst cases" in html
    assert 'src="http' not in html and "<script" not in html  # nothing fetched from outside
    (out / "report.html").unlink()
    r = run_cli("campaign", "--report", str(out))
    assert r.returncode == 0 and (out / "report.html").exists()
    again = run_cli("campaign", str(spec), "--out", str(out))
    assert again.returncode == 2 and "--resume" in again.stderr


@pytest.mark.parametrize(("body", "key", "expected"), [
    ('[campaign]\nmissions = ["M"]\nbogus = 1\n[campaign.starts]\ngrid = [2, 2]\n',
     "campaign.bogus", "unknown key 'bogus'"),
    ('[campaign]\nmissions = ["no-such.toml"]\n[campaign.starts]\ngrid = [2, 2]\n',
     "campaign.missions[0]", "an existing mission file"),
    ('[campaign]\nmissions = ["M"]\n[campaign.starts]\ngrid = [0, 3]\n',
     "campaign.starts.grid", "whole numbers > 0"),
    ('[campaign]\nmissions = ["M"]\nmode = "fly"\n[campaign.starts]\ngrid = [2, 2]\n'
     '[[campaign.air]]\nname = "a"\nwindy = 1\n', "campaign.air[0].windy", "unknown key"),
    ('[campaign]\nmissions = ["M"]\n[campaign.starts]\ngrid = [2, 2]\nrandom = 5\n',
     "campaign.starts", "exactly one of grid, random, list"),
    ('[campaign]\nmissions = ["M"]\nplanners = ["nope"]\n[campaign.starts]\ngrid = [2, 2]\n',
     "campaign.planners[0]", "a planner among"),
    ('[campaign]\nmissions = ["M"]\n[campaign.starts]\ngrid = [2, 2]\n[[campaign.faults]]\n'
     'name = "f"\nrelay = ["both:lost=0.2"]\n', "campaign.faults[0].relay", "--fault"),
    ('[campaign]\n[campaign.starts]\ngrid = [2, 2]\n', "campaign.missions", "nothing"),
])
def test_spec_errors_are_one_line_exit_2(tmp_path, capsys, body, key, expected):
    spec = write_spec(tmp_path, body.replace('"M"', f'"{(MISSIONS / "paper.toml").as_posix()}"'))
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(spec) in err and f": {key}: " in err and expected in err, err
    assert not out.exists()  # nothing half-written


def test_a_case_that_kills_two_workers_is_worker_died(tmp_path):
    """SIGKILL the worker running the only case, then the fresh worker it was retried on."""
    spec = walled_spec(tmp_path, 1, limit_s=30.0)
    out = tmp_path / "out"
    proc = start_campaign(str(spec), "--out", str(out), "--workers", "1", "--json")
    try:
        killed: set[int] = set()
        for _ in range(2):
            pid = wait_for(lambda: next(iter(pool_workers(proc.pid) - killed), None), 30,
                           "a fresh worker")
            time.sleep(0.5)  # mid-case: the case takes 30 s
            os.kill(pid, signal.SIGKILL)
            killed.add(pid)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 1, stderr
    (row,) = pq.read_table(out / "results.parquet").to_pylist()
    assert row["status"] == "worker_died" and row["attempts"] == 2
    assert "killed 2 worker processes (last by signal 9)" in row["message"]
    assert json.loads(stdout)["statuses"] == {"worker_died": 1}


def test_a_killed_worker_s_case_is_retried_once_no_case_lost(tmp_path):
    spec = walled_spec(tmp_path, 4, limit_s=1.5)
    out = tmp_path / "out"
    proc = start_campaign(str(spec), "--out", str(out), "--workers", "2")
    try:
        workers = wait_for(lambda: pool_workers(proc.pid) if len(pool_workers(proc.pid)) == 2
                           else None, 30, "two workers")
        time.sleep(0.7)
        os.kill(min(workers), signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert sorted(r["case_id"] for r in rows) == sorted(c.case_id
                                                        for c in expand(load_spec(spec)))
    assert [r["status"] for r in rows] == ["timeout"] * 4
    assert sorted(r["attempts"] for r in rows) == [1, 1, 1, 2]


def test_resume_after_a_kill_runs_exactly_the_missing_cases(tmp_path):
    spec = grid_spec(tmp_path, 40, 40, "resume")  # 1600 cases: more than a 2 s batch
    out = tmp_path / "out"
    proc = start_campaign(str(spec), "--out", str(out), "--workers", "2")
    try:
        wait_for(lambda: parts(out), 60, "a first part file")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
    wait_for(lambda: not pool_workers(proc.pid), 10, "the workers to go")
    before = pq.read_table(out / "results.parquet").to_pylist()
    first = {p.name for p in parts(out)}
    assert 0 < len(before) < 1600
    r = run_cli("campaign", str(spec), "--out", str(out), "--resume", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["ran"] == 1600 - len(before) and summary["skipped"] == len(before)
    rows = pq.read_table(out / "results.parquet").to_pylist()
    ids = [row["case_id"] for row in rows]
    assert len(ids) == 1600 == len(set(ids))
    assert first <= {p.name for p in parts(out)}  # what was saved stays as it was
    r = run_cli("campaign", str(spec), "--out", str(out), "--resume", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["ran"] == 0


def test_ctrl_c_stops_cleanly_with_what_is_done_saved(tmp_path):
    spec = grid_spec(tmp_path, 40, 40, "sigint")  # 1600 cases: more than a 2 s batch
    out = tmp_path / "out"
    proc = start_campaign(str(spec), "--out", str(out), "--workers", "2")
    try:
        wait_for(lambda: parts(out), 60, "a first part file")
        children = set(descendants(proc.pid))
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert children  # workers, the forkserver and its resource tracker: all end by themselves
    wait_for(lambda: not {p for p in children if Path(f"/proc/{p}").exists()}, 10,
             "every process of the campaign to end")
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert 0 < len(rows) < 1600 and len({r["case_id"] for r in rows}) == len(rows)
    assert (out / "report.html").exists()


def test_progress_bar_on_a_terminal_and_plain_lines_otherwise():
    import io

    from ras_mav.campaign.progress import Progress

    tty, plain = io.StringIO(), io.StringIO()
    bars = [Progress(4, stream=tty, tty=True), Progress(4, stream=plain, tty=False)]
    for p in bars:
        p.row({"status": "solved", "mode": "plan", "passed": True})
        p.row({"status": "error", "mode": "plan", "passed": False})
        p.tick(force=True)
        p.finish()
    assert tty.getvalue().startswith("\r[###############") and "2/4 cases" in tty.getvalue()
    assert "1 failed" in tty.getvalue() and "ETA" in tty.getvalue()
    lines = plain.getvalue().splitlines()
    assert lines and all(ln.startswith("campaign: 2/4 cases") for ln in lines)
    assert "\r" not in plain.getvalue()


# one fly case at the paper's start; {} takes more [campaign] keys (e.g. lockstep = false)
FLY_ONE = f"""
[campaign]
mode = "fly"
missions = ["{(MISSIONS / 'paper.toml').as_posix()}"]
{{}}
[campaign.starts]
list = [[0.5, 0.0, 0.5, 0.0]]
"""


def test_fly_mode_defaults_to_lockstep_and_the_clock_is_in_the_case_id(tmp_path):
    """Fly cases run on the lockstep SITL unless `lockstep = false` (then the wall clock at
    `speed`); a fault with times flies on the wall clock, with a note; the clock is part of
    the case id."""
    body = FLY_ONE + """[[campaign.faults]]
name = "direct"
relay = []
[[campaign.faults]]
name = "late"
relay = ["down:delay_s=0.05"]
"""
    on = load_spec(write_spec(tmp_path, body.format(""), "on.toml"))
    off = load_spec(write_spec(tmp_path, body.format("lockstep = false"), "off.toml"))
    assert on.lockstep and not off.lockstep and not off.notes
    assert len(on.notes) == 1 and "'late'" in on.notes[0] and "wall clock" in on.notes[0]
    direct, late = expand(on)
    assert direct.lockstep and direct.clock == "lockstep"
    assert not late.lockstep and late.clock == "wall x10"
    assert [c.clock for c in expand(off)] == ["wall x10", "wall x10"]
    assert direct.case_id != expand(off)[0].case_id and late.case_id == expand(off)[1].case_id


def _affinity_after_pin(core, out) -> None:  # in a child process: pin, then report
    from ras_mav.campaign.pool import pin_to

    pin_to(core)
    out.put(sorted(os.sched_getaffinity(0)))


def test_lockstep_fly_workers_get_a_core_each_and_nothing_else_is_pinned(tmp_path):
    """A pool of lockstep flights pins worker i to usable core i (the flight's threads and
    its SITL then wake each other within one core); plan cases, wall-clock flights, more
    workers than cores and --no-pin leave the scheduler alone."""
    import multiprocessing as mp

    from ras_mav.campaign.pool import cores_for

    cpus = sorted(os.sched_getaffinity(0))
    body = FLY_ONE
    lock = expand(load_spec(write_spec(tmp_path, body.format(""), "on.toml")))
    wall = expand(load_spec(write_spec(tmp_path, body.format("lockstep = false"), "off.toml")))
    plan = expand(load_spec(grid_spec(tmp_path, 2, 2)))
    assert cores_for(1, lock) == cpus[:1]
    assert cores_for(len(cpus), lock) == cpus
    assert cores_for(len(cpus) + 1, lock) == [None] * (len(cpus) + 1)
    assert cores_for(1, lock, pin=False) == cores_for(1, wall) == cores_for(1, plan) == [None]
    ctx = mp.get_context("forkserver")
    out = ctx.Queue()
    for core, want in ((cpus[-1], [cpus[-1]]), (None, cpus)):
        child = ctx.Process(target=_affinity_after_pin, args=(core, out))
        child.start()
        assert out.get(timeout=30) == want
        child.join(10)


def test_chunk_size_starts_at_one_and_follows_the_cases_wall_time():
    from ras_mav.campaign.pool import CHUNK_MAX, CHUNK_S, ChunkSize

    size = ChunkSize(workers=2)
    assert size(10_000) == 1  # nothing measured yet
    for _ in range(20):
        size.add({"wall_s": 0.005})
    assert size(10_000) == round(CHUNK_S / 0.005) and size(10_000) <= CHUNK_MAX
    assert size(16) == 2  # a fair share of what is left: the last chunks stay small
    slow = ChunkSize(workers=2)
    slow.add({"wall_s": 3.0})  # a flight: one at a time
    assert slow(10_000) == 1


def test_a_death_inside_a_chunk_blames_only_the_case_it_died_in(tmp_path):
    """Fast cases go in chunks; a slow case inside a chunk is killed twice. Every case has
    exactly one row, the slow one is worker_died (attempts 2), and the fast cases of the
    killed chunks, done or not when their worker died, are run again and not blamed."""
    from ras_mav.campaign.pool import LocalPool

    (tmp_path / "walled.toml").write_text(WALLED.format(limit=30.0))
    fast = [[0.3 + 4.4 * i / 99, 0.0, 0.3 + 1.9 * j, 0.0] for j in range(2) for i in range(100)]
    starts = fast[:150] + [[0.5, 0.0, 0.5, 0.0]] + fast[150:]
    spec = write_spec(tmp_path, f"""
[campaign]
name = "chunks"
missions = ["{(MISSIONS / 'paper.toml').as_posix()}", "walled.toml"]
[campaign.starts]
list = {starts}
""")
    cases = expand(load_spec(spec))
    paper = [c for c in cases if c.mission == "paper"]
    slow = next(c for c in cases if c.mission == "walled" and c.start == (0.5, 0.0, 0.5, 0.0))
    cases = paper[:150] + [slow] + paper[150:]
    rows: list[dict] = []
    stalls = {"kills": 0}

    def tick() -> None:  # rows stopped coming for 1 s: the worker is in the slow case
        if stalls["kills"] < 2 and time.monotonic() - stalls.get("last", time.monotonic()) > 1.0:
            (pid,) = pool_workers(os.getpid())
            os.kill(pid, signal.SIGKILL)
            stalls["kills"] += 1
            stalls["last"] = time.monotonic()

    def on_row(row: dict) -> None:
        rows.append(row)
        stalls["last"] = time.monotonic()

    LocalPool(1, str(tmp_path)).run(cases, on_row, tick)
    by_id = {r["case_id"]: r for r in rows}
    assert len(rows) == len(by_id) == len(cases)  # none lost, none twice
    assert by_id[slow.case_id]["status"] == "worker_died"
    assert by_id[slow.case_id]["attempts"] == 2
    others = [r for r in rows if r["case_id"] != slow.case_id]
    assert {r["attempts"] for r in others} == {1}
    assert {r["status"] for r in others} <= {"solved", "invalid"}
