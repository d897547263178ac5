"""The same cases on an existing Dask `distributed` cluster (`pip install 'ras-mav[cluster]'`).

ras-mav only needs the scheduler's address: `dask scheduler` / `dask worker`, dask-jobqueue,
dask-kubernetes or Dask Gateway all give one. Each case is one task keyed by its case_id,
running the very function the local pool runs (`execute.run_case`), so the same spec gives
the same rows. A worker that dies mid-task is the scheduler's to handle: it reruns the task
on another worker, and after `distributed.scheduler.allowed-failures` deaths (the
scheduler's setting; Dask's default is 3) it gives up with KilledWorker, which is recorded as
status "worker_died". Plan cases need nothing but the case (it carries its mission's text);
fly cases write their logs under DIR, so DIR must be on a filesystem the workers share.
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Callable
from typing import Any

from ras_mav.campaign.cases import Case
from ras_mav.errors import UsageError

CONNECT_TIMEOUT_S = 4.0
_WINDOW = 2000  # tasks in flight at once: the scheduler never holds a 100,000-case graph


def probe(address: str, timeout_s: float = 3.0) -> None:
    """Fail fast (one line, before anything heavy is imported) when a tcp:// scheduler does
    not even accept a TCP connection."""
    if not address.startswith(("tcp://", "tls://", "ws://", "wss://", "inproc://")):
        raise UsageError("--scheduler", "a scheduler address such as tcp://HOST:PORT", address)
    if not address.startswith("tcp://"):
        return
    host, _, port = address[len("tcp://"):].rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError("--scheduler", "tcp://HOST:PORT", address)
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise UsageError("--scheduler", "a reachable Dask scheduler",
                         f"{address}: {exc.strerror or type(exc).__name__}") from None


class DaskBackend:
    def __init__(self, address: str, out_dir: str, connect_timeout_s: float = CONNECT_TIMEOUT_S
                 ) -> None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise UsageError("--scheduler", "Dask distributed installed (pip install "
                             "'ras-mav[cluster]')", "no module 'distributed'") from None
        probe(address)
        self.address, self.out_dir, self.timeout_s = address, out_dir, connect_timeout_s
        self.client = self._connect()

    def _connect(self) -> Any:
        """A Dask handshake first (bounded, nothing left behind on failure), then the Client."""
        from distributed import Client
        from distributed.comm import connect

        async def handshake() -> None:
            comm = await connect(self.address, timeout=self.timeout_s)
            await comm.close()

        t0 = time.monotonic()
        try:
            asyncio.run(asyncio.wait_for(handshake(), self.timeout_s))
            return Client(self.address, timeout=f"{self.timeout_s}s", set_as_default=False)
        except Exception as exc:  # refused, timed out, or something that is not Dask
            waited = time.monotonic() - t0
            raise UsageError("--scheduler", "a reachable Dask scheduler",
                             f"{self.address}: no Dask handshake in {waited:.1f} s "
                             f"({type(exc).__name__})") from None

    def run(self, cases: list[Case], on_row: Callable[[dict[str, Any]], None],
            tick: Callable[[], None] = lambda: None) -> None:
        """Cases go in chunks (one task each, to keep the scheduler's per-task cost small
        next to a few-millisecond plan); a chunk lost to dead workers is split into one task
        per case, so that only a case that itself kills workers is recorded as worker_died."""
        from distributed import KilledWorker, as_completed

        from ras_mav.campaign.execute import run_cases

        threads = max(1, sum(self.client.nthreads().values()))
        size = max(1, min(25, len(cases) // (threads * 20)))
        chunks = [cases[i:i + size] for i in range(0, len(cases), size)]
        queue = list(reversed(chunks))
        pending = as_completed([], with_results=False, loop=self.client.loop)
        futures: dict[Any, list[Case]] = {}

        def submit(n: int) -> None:
            for _ in range(min(n, len(queue))):
                chunk = queue.pop()
                key = f"ras-mav-{'case' if len(chunk) == 1 else 'chunk'}-{chunk[0].case_id}-" \
                    f"{len(chunk)}"
                f = self.client.submit(run_cases, chunk, self.out_dir, key=key, pure=False)
                futures[f] = chunk
                pending.add(f)

        submit(_WINDOW)
        try:
            for f in pending:
                chunk = futures.pop(f)
                try:
                    rows = list(f.result())
                except KilledWorker as exc:
                    if len(chunk) > 1:
                        queue.extend([c] for c in chunk)
                        rows = []
                    else:
                        rows = [self._died(chunk[0], exc)]
                except Exception as exc:  # lost for another reason: rows, not lost cases
                    rows = [self._error(c, exc) for c in chunk]
                for row in rows:
                    on_row(row)
                f.release()
                submit(1 if queue else 0)
                tick()
        except BaseException:
            self.client.cancel(list(futures))
            raise
        finally:
            self.client.close()

    @staticmethod
    def _died(case: Case, exc: BaseException) -> dict[str, Any]:
        from ras_mav.campaign.pool import worker_died_row

        row = worker_died_row(case, 0, None)
        row["message"] = f"the case killed the cluster's workers too often ({exc})"[:500]
        return row

    @staticmethod
    def _error(case: Case, exc: BaseException) -> dict[str, Any]:
        from ras_mav.campaign.execute import base_row

        row = base_row(case)
        row.update(status="error", message=f"dask: {type(exc).__name__}: {exc}"[:500])
        return row
