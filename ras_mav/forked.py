"""ForkedChild: a child process forked (not exec'd) from this one, running a Python function.

Why: starting `python -m sim` costs about 0.3 CPU s and 0.35 s of wall time (the
interpreter and its imports) per flight, the largest single cost of a lockstep flight in a
campaign. A campaign worker that has already imported the SITL can fork it instead, in a
few milliseconds. The child is what `subprocess.Popen(..., start_new_session=True)` would
give for the purposes of SitlProcess: its own session and process group (so `os.killpg`
ends it), stdin from /dev/null, stdout and stderr as text pipes, an exit code from the
function's return value (negative: the signal that ended it).

Forking is only safe from a process that runs one thread (another thread may hold a lock the
child would then never see released), so `can_fork()` says whether this process may.
"""

from __future__ import annotations

import io
import os
import select
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence


def can_fork() -> bool:
    """True where fork exists and this process runs one Python thread (the main one)."""
    return (hasattr(os, "fork") and threading.active_count() == 1
            and threading.current_thread() is threading.main_thread())


class ForkedChild:
    """`main(argv)` in a forked child; the subset of Popen that SitlProcess uses."""

    def __init__(self, main: Callable[[list[str]], int | None], argv: Sequence[str]) -> None:
        if not can_fork():
            raise RuntimeError("cannot fork: this process runs more than one thread")
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        sync_r, sync_w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            _child(main, list(argv), out_w, err_w, sync_w, (out_r, err_r, sync_r))
        for fd in (out_w, err_w, sync_w):
            os.close(fd)
        try:
            os.read(sync_r, 1)  # the child has its own session (or has ended): killpg works
        finally:
            os.close(sync_r)
        self.pid = pid
        self.args = list(argv)
        self.returncode: int | None = None
        self.stdout: io.TextIOWrapper | None = open(out_r, encoding="utf-8")  # noqa: SIM115
        self.stderr: io.TextIOWrapper | None = open(err_r, encoding="utf-8")  # noqa: SIM115
        try:
            self._pidfd: int | None = os.pidfd_open(pid)
        except (AttributeError, OSError):
            self._pidfd = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere
                pid, status = self.pid, 0
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
                self._close_pidfd()
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """The exit code; subprocess.TimeoutExpired if the child still runs after timeout."""
        import subprocess

        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
            if self._pidfd is not None:
                select.select([self._pidfd], [], [], left)
            else:
                time.sleep(0.005 if left is None else min(0.005, left))
        assert self.returncode is not None
        return self.returncode

    def _close_pidfd(self) -> None:
        if self._pidfd is not None:
            os.close(self._pidfd)
            self._pidfd = None


def _max_fd() -> int:
    try:
        return int(os.sysconf("SC_OPEN_MAX"))
    except (OSError, ValueError):
        return 65536


def _child(main: Callable[[list[str]], int | None], argv: list[str], out_w: int, err_w: int,
           sync_w: int, parent_ends: tuple[int, ...]) -> None:
    """In the forked child: a session of its own, the pipes as stdio, main(argv), exit."""
    code = 1
    try:
        os.setsid()
        os.close(sync_w)  # tells the parent
        for fd in parent_ends:
            os.close(fd)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out_w, 1)
        os.dup2(err_w, 2)
        for fd in (null, out_w, err_w):
            os.close(fd)
        # nothing else of the parent's: its bound link socket, its pipes to a pool, files
        os.closerange(3, _max_fd())
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # main() sets its own
        # fresh streams on the new fds (the parent's buffers are never flushed here)
        sys.stdin = open(0, closefd=False)  # noqa: SIM115
        sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115
        sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
        result = main(argv)
        code = int(result or 0)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 - reported on the child's stderr, exit 1
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)
