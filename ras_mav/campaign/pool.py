"""The local pool: N worker processes of our own, up to IN_FLIGHT cases sent to each.

Why not concurrent.futures: a SIGKILLed worker there breaks the whole executor and loses
which case it held. Here the parent sends each case to one worker over its own pipe and
watches the worker's process sentinel, so a death is tied to its case: a worker runs its
cases in the order sent and answers each with its row, so the oldest unanswered one is the
case it died in. That case goes back to the front of the queue for a fresh worker (the
others it held go back unharmed), and a case that has killed two workers is recorded as
status "worker_died". In plan mode a second case waits in the worker's pipe, so that the
worker never waits for the parent between cases (a plan case is a few milliseconds).
Workers come from a forkserver (cheap, and never forked from a parent that holds the Parquet
writer's threads) and ignore SIGINT: Ctrl-C is the parent's to handle, which stops them with
SIGTERM (their `finally` blocks stop any SITL).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from ras_mav.campaign.cases import Case

MAX_DEATHS = 2  # a case that kills this many workers is recorded as worker_died
# cases sent to a worker ahead of its rows: a plan case takes milliseconds (the worker should
# not wait for the parent), a flight seconds (one at a time balances the last ones best)
IN_FLIGHT = {"plan": 2, "fly": 1}
# what a fly case imports on its first flight: the SITL it forks (ras_mav/forked.py), the
# flight stack, the recorder and the analysis (about 0.2 CPU s per worker)
FLY_PRELOAD = ("sim.cli", "ras_mav.campaign.flycase", "ras_mav.executive", "ras_mav.relay",
               "ras_mav.link.transport", "ras_mav.record", "ras_mav.record.reader",
               "ras_mav.analyze.report")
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
    cases: deque[Case] = field(default_factory=deque)  # sent, no row yet (oldest first)


class LocalPool:
    def __init__(self, workers: int, out_dir: str,
                 on_death: Callable[[Case], None] | None = None) -> None:
        self.n = max(1, workers)
        self.out_dir = out_dir
        self.on_death = on_death or (lambda case: None)
        self.ctx = mp.get_context("forkserver")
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
        fly = any(c.mode == "fly" for c in cases)
        # imported once, in the forkserver (it starts with the first worker), not per worker
        self.ctx.set_forkserver_preload(["ras_mav.campaign.execute",
                                         *(FLY_PRELOAD if fly else ())])
        workers = [self._spawn() for _ in range(min(self.n, len(cases)))]
        depth = IN_FLIGHT["fly" if fly else "plan"]
        try:
            while queue or any(w.cases for w in workers):
                for i, w in enumerate(workers):
                    while len(w.cases) < depth and queue:
                        if not self._send(w, queue[0]):
                            if not w.cases:  # gone between cases: nothing lost, replace it
                                w.proc.join(5.0)
                                w.conn.close()
                                self.deaths += 1
                                workers[i] = self._spawn()
                            break
                        w.cases.append(queue.popleft())
                busy = [w for w in workers if w.cases]
                ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], 0.5)
                for w in busy:
                    if w.conn in ready or w.proc.sentinel in ready:
                        if not self._collect(w, on_row, died, queue):
                            workers[workers.index(w)] = self._spawn()
                tick()
        finally:
            self._stop(workers)

    @staticmethod
    def _send(w: _Worker, case: Case) -> bool:
        """Send a case; False if the worker is gone (its sentinel then tells the pool)."""
        try:
            w.conn.send(case)
            return True
        except OSError:
            return False

    def _collect(self, w: _Worker, on_row: Callable[[Row], None], died: dict[str, int],
                 queue: deque[Case]) -> bool:
        """Take w's rows (True), or handle its death (False: replace it)."""
        try:
            while w.cases and w.conn.poll():
                row = w.conn.recv()
                row["attempts"] = died.get(w.cases.popleft().case_id, 0) + 1
                on_row(row)
            if w.proc.is_alive():
                return True  # a sentinel race: nothing yet
        except (EOFError, OSError):
            pass
        w.proc.join()
        w.conn.close()
        self.deaths += 1
        if not w.cases:
            return False  # it died between cases: nothing to retry
        case = w.cases.popleft()  # the one it was running
        queue.extendleft(reversed(w.cases))  # not started: back as they were
        w.cases.clear()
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
                if not w.cases:
                    w.conn.send(None)
            except OSError:
                pass
        for w in workers:
            if w.cases and w.proc.is_alive():
                os.kill(w.proc.pid, signal.SIGTERM)
        for w in workers:
            w.proc.join(10.0)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(5.0)
            if w.cases:
                self.on_death(w.cases[0])  # whatever it started (a SITL) ends with it
            w.conn.close()


def worker_died_row(case: Case, deaths: int, exitcode: int | None) -> Row:
    from ras_mav.campaign.execute import base_row

    row = base_row(case)
    how = f"signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit {exitcode}"
    row.update(status="worker_died", passed=False, attempts=deaths,
               message=f"the case killed {deaths} worker processes (last by {how})")
    return row
