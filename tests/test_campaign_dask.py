"""--scheduler: the same cases on a real local Dask cluster (`dask scheduler` and two `dask
worker` processes on 127.0.0.1, free ports): the same rows as the local pool, a worker killed
mid-run loses no case, an unreachable scheduler is one line and exit 2 within 10 s."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import run_cli
from test_campaign import grid_spec, walled_spec

pytest.importorskip("distributed")  # the [cluster] extra; part of [test]

# Columns that differ between runs by nature (timings, which process ran a case).
_TIMING = {"planning_time_s", "wall_s", "attempts"}


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask(*args: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=log.open("w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


@pytest.fixture
def cluster(tmp_path):
    port = _free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
                   log=tmp_path / "scheduler.log")]
    workers = []
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
                time.sleep(0.2)
        for i in range(2):
            workers.append(_dask("worker", address, "--nthreads", "1", "--no-nanny",
                                 "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}",
                                 log=tmp_path / f"worker{i}.log"))
        procs += workers
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address, workers
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)


def _rows(out: Path) -> list[dict]:
    rows = pq.read_table(out / "results.parquet").to_pylist()
    return sorted(({k: v for k, v in r.items() if k not in _TIMING} for r in rows),
                  key=lambda r: r["case_id"])


def test_dask_gives_the_pool_s_rows_and_survives_a_killed_worker(tmp_path, cluster):
    address, workers = cluster
    spec = grid_spec(tmp_path, 5, 5, "dask")
    on_dask, on_pool = tmp_path / "dask", tmp_path / "pool"
    r = run_cli("campaign", str(spec), "--out", str(on_dask), "--scheduler", address, "--json",
                timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["ran"] == 25
    r = run_cli("campaign", str(spec), "--out", str(on_pool), "--workers", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    assert _rows(on_dask) == _rows(on_pool)

    # four 1.5 s cases on two workers; one worker is SIGKILLed in the middle of its case
    slow = walled_spec(tmp_path, 4, limit_s=1.5)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "ras_mav", "campaign", str(slow), "--out",
                             str(out), "--scheduler", address, "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        from distributed import Client  # wait until tasks run, then kill worker 0 mid-case

        with Client(address, timeout="30s") as client:
            while not any(client.processing().values()):
                assert time.monotonic() < deadline, "no task ever started"
                time.sleep(0.05)
            busy = [name for name, tasks in client.processing().items() if tasks]
        time.sleep(0.5)
        victim = workers[0]
        os.killpg(victim.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert busy
    assert proc.returncode == 1, stderr  # every case ran and timed out: failures, exit 1
    assert json.loads(stdout)["statuses"] == {"timeout": 4}
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 4 == len({r["case_id"] for r in rows})
    assert [r["status"] for r in rows] == ["timeout"] * 4


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    spec = grid_spec(tmp_path, 2, 2, "nowhere")
    port = _free_tcp_port()  # nobody listens there
    t0 = time.monotonic()
    r = run_cli("campaign", str(spec), "--out", str(tmp_path / "out"), "--scheduler",
                f"tcp://127.0.0.1:{port}", timeout=30)
    assert time.monotonic() - t0 < 10.0
    assert r.returncode == 2
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "--scheduler" in err and str(port) in err, err
    assert not (tmp_path / "out").exists()
