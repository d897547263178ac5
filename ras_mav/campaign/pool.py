"""The local pool: N worker processes of our own, one case in flight per worker.

Why not concurrent.futures: a SIGKILLed worker there breaks the whole executor and loses
which case it held. Here the parent sends each case to one worker over its own pipe and
watches the worker's process sentinel, so a death is tied to its case: that case goes back
to the front of the queue for a fresh worker, and a case that has killed two workers is
recorded as status "worker_died". Workers come from a forkserver (cheap, and never forked
from a parent that holds the Parquet writer's threads) and ignore SIGINT: Ctrl-C is the
parent's to handle, which stops them with SIGTERM (their `finally` blocks stop any SITL).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from ras_mav.campaign.cases import Case

MAX_DEATHS = 2  # a case that kills this many workers is recorded as worker_died
Row = dict[str, Any]


class Terminated(BaseException):
    """Raised in a worker by SIGTERM, so that its `finally` blocks run."""


def _on_term(signum: int, frame: object) -> None:
    raise Terminated()


def _worker_main(conn: Connection, out_dir: str) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    from ras_mav.campaign.execute import run_case

    try:
        while True:
            case = conn.recv()
            if case is None:
                return
            conn.send(run_case(case, out_dir))
    except (Terminated, EOFError, BrokenPipeError):
        return


@dataclass
class _Worker:
    proc: Any  # multiprocessing Process
    conn: Connection
    case: Case | None = None


class LocalPool:
    def __init__(self, workers: int, out_dir: str,
                 on_death: Callable[[Case], None] | None = None) -> None:
        self.n = max(1, workers)
        self.out_dir = out_dir
        self.on_death = on_death or (lambda case: None)
        self.ctx = mp.get_context("forkserver")
        self.ctx.set_forkserver_preload(["ras_mav.campaign.execute"])
        self.deaths = 0  # workers lost, over the whole run

    def _spawn(self) -> _Worker:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker_main, args=(child, self.out_dir), daemon=True)
        proc.start()
        child.close()
        return _Worker(proc, parent)

    def run(self, cases: list[Case], on_row: Callable[[Row], None],
            tick: Callable[[], None] = lambda: None) -> None:
        """Run every case; on_row gets each row once (in completion order)."""
        queue: deque[Case] = deque(cases)
        died: dict[str, int] = {}
        workers = [self._spawn() for _ in range(min(self.n, len(cases)))]
        try:
            while queue or any(w.case is not None for w in workers):
                for w in workers:
                    if w.case is None and queue:
                        w.case = queue.popleft()
                        w.conn.send(w.case)
                busy = [w for w in workers if w.case is not None]
                ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], 0.5)
                for w in busy:
                    if w.conn in ready or w.proc.sentinel in ready:
                        if not self._collect(w, on_row, died, queue):
                            workers[workers.index(w)] = self._spawn()
                tick()
        finally:
            self._stop(workers)

    def _collect(self, w: _Worker, on_row: Callable[[Row], None], died: dict[str, int],
                 queue: deque[Case]) -> bool:
        """Take a row from w (True), or handle its death (False: replace it)."""
        case = w.case
        assert case is not None
        try:
            if w.conn.poll():
                row = w.conn.recv()
                row["attempts"] = died.get(case.case_id, 0) + 1
                w.case = None
                on_row(row)
                return True
        except (EOFError, OSError):
            pass
        if w.proc.is_alive():
            return True  # a sentinel race: nothing yet
        w.proc.join()
        w.conn.close()
        self.deaths += 1
        self.on_death(case)
        n = died[case.case_id] = died.get(case.case_id, 0) + 1
        if n >= MAX_DEATHS:
            on_row(worker_died_row(case, n, w.proc.exitcode))
        else:
            queue.appendleft(case)
        return False

    def _stop(self, workers: list[_Worker]) -> None:
        for w in workers:
            try:
                if w.case is None:
                    w.conn.send(None)
            except OSError:
                pass
        for w in workers:
            if w.case is not None and w.proc.is_alive():
                os.kill(w.proc.pid, signal.SIGTERM)
        for w in workers:
            w.proc.join(10.0)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(5.0)
            if w.case is not None:
                self.on_death(w.case)  # whatever it started (a SITL) ends with it
            w.conn.close()


def worker_died_row(case: Case, deaths: int, exitcode: int | None) -> Row:
    from ras_mav.campaign.execute import base_row

    row = base_row(case)
    how = f"signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit {exitcode}"
    row.update(status="worker_died", passed=False, attempts=deaths,
               message=f"the case killed {deaths} worker processes (last by {how})")
    return row
