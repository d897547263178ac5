"""The local pool: N worker processes of our own, each sent its cases in chunks.

Why not concurrent.futures: a SIGKILLed worker there breaks the whole executor and loses
which case it held. Here the parent sends each chunk of cases to one worker over its own
pipe and watches the worker's process sentinel, so a death is tied to its case: before each
case the worker writes that case's sequence number into a shared slot (a word of shared
memory, no message), and answers a whole chunk with its rows at once. When a worker dies,
the slot names the case it died in; that case goes back to the front of the queue for a
fresh worker, the others of its unanswered chunks go back unharmed (done or not: their rows
never arrived), and a case that has killed two workers is recorded as status "worker_died".

Chunks size themselves, as joblib's automatic batching does: one case at first, then as many
as take about CHUNK_S by the cases' measured wall time (a plan case is a few milliseconds, so
about ten; a flight is seconds, so one), never more than a fair share of what is left. Two
chunks wait in a plan worker's pipe, so that it never waits for the parent; a fly worker
holds one (the last flights balance best). So the parent wakes a few times per 0.1 s, not per
case, and leaves the cores to the workers.
For lockstep flights each worker is pinned to a core of its own (when there are as many cores
as workers; `pin=False` or `ras-mav campaign --no-pin` turns it off): a lockstep flight is
its ground threads and its SITL handing the turn back and forth ~10 times per 20 ms frame,
and a hand-off to a thread asleep on another core costs an inter-processor wake-up, very
dear on a virtual machine. On one core the same flight took 40 % less CPU and wall time
(README, *Campaigns*); its SITL, forked from the worker, inherits the core.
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
# chunks sent to a worker ahead of its rows: a plan case takes milliseconds (the worker should
# not wait for the parent), a flight seconds (one at a time balances the last ones best)
IN_FLIGHT = {"plan": 2, "fly": 1}
CHUNK_S = 0.05  # a chunk's target wall time
CHUNK_MAX = 64
IDLE = -1  # the slot's value between cases
# what a fly case imports on its first flight: the SITL it forks (ras_mav/forked.py), the
# flight stack, the recorder and the analysis (about 0.2 CPU s per worker)
FLY_PRELOAD = ("sim.cli", "ras_mav.campaign.flycase", "ras_mav.executive", "ras_mav.relay",
               "ras_mav.link.transport", "ras_mav.record", "ras_mav.record.reader",
               "ras_mav.analyze.report")
Row = dict[str, Any]
Chunk = list[tuple[int, Case]]  # (sequence number, case), in the order the worker runs them


class Terminated(BaseException):
    """Raised in a worker by SIGTERM, so that its `finally` blocks run."""


def _on_term(signum: int, frame: object) -> None:
    raise Terminated()


def cores_for(workers: int, cases: list[Case], pin: bool = True) -> list[int | None]:
    """The core each worker slot is pinned to (None: not pinned): one core each for
    lockstep flights, if there are as many usable cores as workers."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    lockstep = any(c.mode == "fly" and c.lockstep for c in cases)
    if not pin or not lockstep or not cpus or workers > len(cpus):
        return [None] * workers
    return [cpus[i] for i in range(workers)]


def pin_to(core: int | None) -> None:
    """Run this process (and what it forks or starts) on `core` alone; None: as it is."""
    if core is not None and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {core})
        except OSError:  # the core went away (cgroup change): run unpinned
            pass


def _worker_main(conn: Connection, slot: Any, out_dir: str, core: int | None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    pin_to(core)
    from ras_mav.campaign.execute import run_case

    try:
        while True:
            chunk: Chunk | None = conn.recv()
            if chunk is None:
                return
            rows = []
            for seq, case in chunk:
                slot.value = seq
                rows.append(run_case(case, out_dir))
            slot.value = IDLE  # a death from here on is no case's fault
            conn.send(rows)
    except (Terminated, EOFError, BrokenPipeError):
        return


@dataclass
class _Worker:
    proc: Any  # multiprocessing Process
    conn: Connection
    slot: Any  # shared c_longlong: the sequence number of the case it runs, or IDLE
    chunks: deque[Chunk] = field(default_factory=deque)  # sent, no rows yet (oldest first)

    def running(self) -> Case | None:
        """The case it is in (read after its death, or while it is stopped)."""
        seq = self.slot.value
        return next((c for chunk in self.chunks for s, c in chunk if s == seq), None)


class ChunkSize:
    """How many cases to send at once, from the mean wall time of the rows so far."""

    def __init__(self, workers: int) -> None:
        self.workers, self.rows, self.wall_s = workers, 0, 0.0

    def add(self, row: Row) -> None:
        self.rows += 1
        self.wall_s += float(row.get("wall_s") or 0.0)

    def __call__(self, left: int) -> int:
        if not self.rows:
            return 1
        mean_s = max(self.wall_s / self.rows, 1e-4)
        fair = max(1, left // (4 * self.workers))  # the last chunks stay small
        return max(1, min(CHUNK_MAX, round(CHUNK_S / mean_s), fair))


class LocalPool:
    def __init__(self, workers: int, out_dir: str,
                 on_death: Callable[[Case], None] | None = None, pin: bool = True) -> None:
        self.n = max(1, workers)
        self.out_dir = out_dir
        self.pin = pin
        self.cores: list[int | None] = [None] * self.n  # per worker slot, set by run()
        self.on_death = on_death or (lambda case: None)
        self.ctx = mp.get_context("forkserver")
        self.deaths = 0  # workers lost, over the whole run
        self._seq = 0

    def _spawn(self, index: int) -> _Worker:
        parent, child = self.ctx.Pipe()
        slot = self.ctx.RawValue("q", IDLE)
        proc = self.ctx.Process(target=_worker_main,
                                args=(child, slot, self.out_dir, self.cores[index]),
                                daemon=True)
        proc.start()
        child.close()
        return _Worker(proc, parent, slot)

    def run(self, cases: list[Case], on_row: Callable[[Row], None],
            tick: Callable[[], None] = lambda: None) -> None:
        """Run every case; on_row gets each row once (in completion order)."""
        queue: deque[Case] = deque(cases)
        died: dict[str, int] = {}
        fly = any(c.mode == "fly" for c in cases)
        # imported once, in the forkserver (it starts with the first worker), not per worker
        self.ctx.set_forkserver_preload(["ras_mav.campaign.execute",
                                         *(FLY_PRELOAD if fly else ())])
        n = min(self.n, len(cases))
        self.cores = cores_for(n, cases, self.pin)
        workers = [self._spawn(i) for i in range(n)]
        depth = IN_FLIGHT["fly" if fly else "plan"]
        size = ChunkSize(len(workers))

        def take(row: Row) -> None:
            size.add(row)
            on_row(row)

        try:
            while queue or any(w.chunks for w in workers):
                for i, w in enumerate(workers):
                    while len(w.chunks) < depth and queue:
                        chunk = self._chunk(queue, size(len(queue)))
                        if not self._send(w, chunk):
                            queue.extendleft(reversed([c for _, c in chunk]))
                            if not w.chunks:  # gone between cases: nothing lost, replace it
                                w.proc.join(5.0)
                                w.conn.close()
                                self.deaths += 1
                                workers[i] = self._spawn(i)
                            break
                        w.chunks.append(chunk)
                busy = [w for w in workers if w.chunks]
                ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], 0.5)
                for w in busy:
                    if w.conn in ready or w.proc.sentinel in ready:
                        if not self._collect(w, take, died, queue):
                            i = workers.index(w)
                            workers[i] = self._spawn(i)
                tick()
        finally:
            self._stop(workers)

    def _chunk(self, queue: deque[Case], n: int) -> Chunk:
        chunk = []
        for _ in range(min(n, len(queue))):
            chunk.append((self._seq, queue.popleft()))
            self._seq += 1
        return chunk

    @staticmethod
    def _send(w: _Worker, chunk: Chunk) -> bool:
        """Send a chunk; False if the worker is gone (its sentinel then tells the pool)."""
        try:
            w.conn.send(chunk)
            return True
        except OSError:
            return False

    def _collect(self, w: _Worker, on_row: Callable[[Row], None], died: dict[str, int],
                 queue: deque[Case]) -> bool:
        """Take w's rows (True), or handle its death (False: replace it)."""
        try:
            while w.chunks and w.conn.poll():
                rows = w.conn.recv()
                for (_, case), row in zip(w.chunks.popleft(), rows, strict=True):
                    row["attempts"] = died.get(case.case_id, 0) + 1
                    on_row(row)
            if w.proc.is_alive():
                return True  # a sentinel race: nothing yet
        except (EOFError, OSError):
            pass
        w.proc.join()
        w.conn.close()
        self.deaths += 1
        blamed = w.running()
        unanswered = [c for chunk in w.chunks for _, c in chunk if c is not blamed]
        w.chunks.clear()
        queue.extendleft(reversed(unanswered))  # their rows never came: back as they were
        if blamed is None:
            return False  # it died between cases: nothing to blame
        self.on_death(blamed)
        n = died[blamed.case_id] = died.get(blamed.case_id, 0) + 1
        if n >= MAX_DEATHS:
            on_row(worker_died_row(blamed, n, w.proc.exitcode))
        else:
            queue.appendleft(blamed)
        return False

    def _stop(self, workers: list[_Worker]) -> None:
        for w in workers:
            try:
                if not w.chunks:
                    w.conn.send(None)
            except OSError:
                pass
        for w in workers:
            if w.chunks and w.proc.is_alive():
                os.kill(w.proc.pid, signal.SIGTERM)
        for w in workers:
            w.proc.join(10.0)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(5.0)
            case = w.running() if w.chunks else None
            if case is not None:
                self.on_death(case)  # whatever it started (a SITL) ends with it
            w.conn.close()


def worker_died_row(case: Case, deaths: int, exitcode: int | None) -> Row:
    from ras_mav.campaign.execute import base_row

    row = base_row(case)
    how = f"signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit {exitcode}"
    row.update(status="worker_died", passed=False, attempts=deaths,
               message=f"the case killed {deaths} worker processes (last by {how})")
    return row
