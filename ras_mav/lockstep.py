"""LockstepClock: ground time that advances only as fast as both sides have processed it.

For the lockstep SITL (`ras-mav sitl --lockstep`; the protocol is in sim/README.md,
*Lockstep*). Ground time is vehicle time: nanoseconds since the vehicle's boot, rate 1, so a
flight behaves in vehicle time as a wall-clock flight at speed 1 does, at whatever pace the
CPU allows. The link's reader thread drives the clock (ras_mav/link/lockstep.py): it delivers
one frame's telemetry at the frame's end time, then `settle()` lets the flight's threads run
until each of them waits on this clock again, and only then grants the vehicle the next
frame (FRAME_MS of vehicle time).

The flight's threads are the clock's participants: the thread that made the clock and every
thread started by `start_thread`. A participant runs only when the driver hands it the turn,
one at a time, in a fixed order (earliest deadline first, then the order in which the threads
joined), so the interleaving of the ground's threads, and so every message the ground sends
and the frame it is sent in, is the same on every run. A wait ends at the first frame at or
after its deadline, or once its event is set or the thread it joins has ended; a condition
wait (telemetry) is re-checked at every frame, since frames only arrive at frame ends.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

FRAME_MS = 20  # vehicle ms per grant: the 50 Hz setpoint period, 5 physics ticks at 250 Hz
_SETTLE_POLL_S = 0.05  # how often the driver looks for participants that ended


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


class _Gate:
    """A turn signal: `set` lets the next `wait` through. A bare Lock used as a binary
    semaphore: a turn passes between threads several times per frame, and a handoff through
    a Lock costs about two thirds of one through an Event (whose Condition allocates a lock
    per wait). `set` and `clear` are called with the clock's lock held; `wait` without it."""

    __slots__ = ("_lock", "_set")

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._lock.acquire()
        self._set = False

    def set(self) -> None:
        if not self._set:
            self._set = True
            self._lock.release()

    def clear(self) -> None:
        if self._set:
            self._lock.acquire(blocking=False)  # taken back, unless a wait took it already
            self._set = False

    def wait(self, timeout_s: float = -1.0) -> bool:
        """Until set (True), or timeout_s passed (False); the gate is closed after."""
        return self._lock.acquire(timeout=timeout_s)


@dataclass(eq=False)
class _Waiter:
    """One participant blocked on the clock, and what ends its wait."""

    index: int  # the order its thread joined the clock in
    since_ns: int
    deadline_ns: int
    event: threading.Event | None = None
    thread: threading.Thread | None = None  # a join
    any_frame: bool = False  # a condition wait: re-check at the next frame
    go: _Gate | None = None  # set: its turn (given when it joins the waiters)

    def ready(self, now_ns: int, ended: set[threading.Thread]) -> bool:
        if self.deadline_ns <= now_ns:
            return True
        if self.event is not None and self.event.is_set():
            return True
        if self.thread is not None and (self.thread in ended or not self.thread.is_alive()):
            return True
        return self.any_frame and self.since_ns < now_ns


class _Participants:
    """The clock's participants, which of them run or wait, and whose turn is next.

    Every call is made with the clock's lock held."""

    def __init__(self, first: threading.Thread) -> None:
        self.order: dict[threading.Thread, int] = {first: 0}
        self.running: set[threading.Thread] = {first}
        self.waiting: dict[threading.Thread, _Waiter] = {}
        self.ended: set[threading.Thread] = set()
        self._go: dict[threading.Thread, _Gate] = {}

    def turn_gate(self, thread: threading.Thread) -> _Gate:
        """The thread's turn gate, closed (one per thread, not one per wait)."""
        go = self._go.get(thread)
        if go is None:
            go = self._go[thread] = _Gate()
        go.clear()
        return go

    def index(self, thread: threading.Thread) -> int:
        """The order the thread joined the clock in (joining it now if new)."""
        return self.order.setdefault(thread, len(self.order))

    def block(self, me: threading.Thread, w: _Waiter, now_ns: int) -> None:
        w.index = self.index(me)
        w.since_ns = now_ns
        self.running.discard(me)
        self.waiting[me] = w

    def unblock(self, me: threading.Thread, w: _Waiter) -> None:
        """The thread runs again outside its turn (interrupted)."""
        if self.waiting.get(me) is w:
            del self.waiting[me]
        self.running.add(me)

    def end(self, me: threading.Thread) -> None:
        self.running.discard(me)
        self.ended.add(me)
        self._go.pop(me, None)

    def prune(self) -> None:
        """Forget running threads that ended without telling the clock."""
        self.running = {t for t in self.running if t.is_alive()}

    def next_turn(self, now_ns: int) -> bool:
        """Hand the turn to the waiter whose wait is over, earliest deadline first, then the
        earliest joined; False if no wait is over."""
        best = None
        for thread, w in self.waiting.items():
            if w.ready(now_ns, self.ended):
                key = (min(w.deadline_ns, now_ns), w.index)
                if best is None or key < best[0]:
                    best = (key, thread, w)
        if best is None:
            return False
        _, thread, w = best
        del self.waiting[thread]
        self.running.add(thread)
        assert w.go is not None
        w.go.set()
        return True

    def release_all(self) -> None:
        for w in self.waiting.values():
            assert w.go is not None
            w.go.set()
        self.waiting.clear()


class _LockStatus:
    """Whether lockstep started, failed, or went free-running (for the link and the log)."""

    def __init__(self) -> None:
        self._locked = threading.Event()
        self.driven = True  # False: free-running on the wall clock (the vehicle went silent)
        self.state = "waiting for the vehicle's first step marker"
        self.failure: str | None = None  # why lockstep could not start

    def fail(self, reason: str) -> None:
        """Lockstep cannot start (the vehicle refused it)."""
        self.failure = reason
        self.state = f"failed: {reason}"
        self._locked.set()

    def wait_locked(self, timeout_s: float) -> bool:
        """Wait (wall time; before the flight starts) for the first marker; True if locked."""
        return self._locked.wait(timeout_s) and self.failure is None

    def free_run(self, reason: str) -> None:
        """The vehicle stopped answering: from now on frames advance on the wall clock, so
        that the flight's timeouts (link loss) still fire."""
        self.driven = False
        self.state = f"free-running on the wall clock: {reason}"


def _wait_released(lock: threading.Lock, gate: _Gate, timeout_s: float) -> bool:
    """(lock held, released while waiting.) Until the gate opens (True: for the driver,
    a participant blocked or ended, or the clock closed) or timeout_s passed (False)."""
    gate.clear()
    lock.release()
    try:
        return gate.wait(timeout_s)
    finally:
        lock.acquire()


def _member(lock: threading.Lock, members: _Participants, target: Callable[[], None],
            w: _Waiter, wake_driver: Callable[[], None]) -> None:
    """A participant thread's body: wait for the first turn, run, then tell the clock."""
    assert w.go is not None
    w.go.wait()
    me = threading.current_thread()
    try:
        target()
    finally:
        with lock:
            members.end(me)
            wake_driver()


class LockstepClock(_LockStatus):
    """A Clock (ras_mav/clock.py) driven by the lockstep SITL's step markers."""

    def __init__(self, frame_ms: int = FRAME_MS) -> None:
        if not 1 <= frame_ms <= 1000:
            raise ValueError(f"lockstep frame must be 1-1000 ms, found {frame_ms}")
        super().__init__()
        self.frame_ms = int(frame_ms)
        self._turns = threading.Lock()  # guards the participants (waits go through _Gate)
        self._driver = _Gate()  # set: a participant blocked or ended (the driver looks)
        self._t_ns = 0
        self._unix0_s = time.time()
        self._members = _Participants(threading.current_thread())
        self.closed = False
        self._settling = False  # the driver is in settle() (turns may pass thread to thread)
        self.frames = 0
        self.resends = 0  # grants sent again (no marker within the resend time)
        self.wall_ground_s = 0.0  # wall time the ground's threads took (settling)
        self.wall_vehicle_s = 0.0  # wall time from a grant to its marker

    # -- time ----------------------------------------------------------------------------
    def monotonic_ns(self) -> int:
        return self._t_ns

    def monotonic_s(self) -> float:
        return self._t_ns / 1e9

    def unix_s(self) -> float:
        """The start's calendar time plus ground time (a log of a speed-1 flight)."""
        return self._unix0_s + self._t_ns / 1e9

    @property
    def now_ms(self) -> int:
        return self._t_ns // 1_000_000

    # -- the Clock's waits (participants) ------------------------------------------------
    def sleep(self, dt_s: float) -> None:
        if self.closed:
            time.sleep(max(0.0, min(dt_s, 0.05)))
        elif dt_s > 0:
            self._block(_Waiter(0, 0, self._t_ns + _ns(dt_s)))

    def sleep_until(self, t_s: float) -> None:
        deadline = _ns(t_s)
        if not self.closed and deadline > self._t_ns:
            self._block(_Waiter(0, 0, deadline))

    def wait(self, event: threading.Event, timeout_s: float) -> bool:
        if self.closed:
            return event.wait(max(0.0, timeout_s))
        if not event.is_set() and timeout_s > 0:
            self._block(_Waiter(0, 0, self._t_ns + _ns(timeout_s), event=event))
        return event.is_set()

    def wait_cond(self, cond: threading.Condition, timeout_s: float) -> None:
        if self.closed:
            cond.wait(max(0.0, timeout_s))
            return
        if timeout_s <= 0:
            return
        cond.release()  # the driver delivers frames (and notifies) while this thread waits
        try:
            self._block(_Waiter(0, 0, self._t_ns + _ns(timeout_s), any_frame=True))
        finally:
            cond.acquire()

    def join(self, thread: threading.Thread, timeout_s: float) -> None:
        if self.closed or thread not in self._members.order:
            thread.join(max(0.0, timeout_s))
        elif thread.is_alive() and thread not in self._members.ended and timeout_s > 0:
            self._block(_Waiter(0, 0, self._t_ns + _ns(timeout_s), thread=thread))

    def start_thread(self, target: Callable[[], None], name: str) -> threading.Thread:
        """A participant: it first runs when the driver gives it the turn (at once if the
        clock is closed)."""
        w = _Waiter(0, self._t_ns, self._t_ns)
        thread = threading.Thread(target=_member,
                                  args=(self._turns, self._members, target, w, self._driver.set),
                                  name=name, daemon=True)
        with self._turns:
            w.index = self._members.index(thread)
            go = w.go = self._members.turn_gate(thread)
            if self.closed:
                go.set()
            else:
                self._members.waiting[thread] = w
        thread.start()
        return thread

    def _block(self, w: _Waiter) -> None:
        """Wait (this thread, a participant) until the driver hands it the turn again."""
        me = threading.current_thread()
        with self._turns:
            if self.closed:
                return
            w.go = self._members.turn_gate(me)
            self._members.block(me, w, self._t_ns)
            # while the driver settles a frame: the next turn, as the driver would give it
            # (one thread switch instead of two); the driver wakes when no wait is over
            members = self._members
            if not (self._settling and not members.running and members.next_turn(self._t_ns)):
                self._driver.set()
        try:
            w.go.wait()
        except BaseException:  # Ctrl-C in the main thread: it runs again, outside the clock
            with self._turns:
                self._members.unblock(me, w)
            raise

    # -- the driver (the link's reader thread) -------------------------------------------
    def lock(self, t_ms: int) -> None:
        """The vehicle's first step marker: ground time becomes its time."""
        with self._turns:
            self._t_ns = max(self._t_ns, t_ms * 1_000_000)
            self.state = "lockstep"
        self._locked.set()

    def advance_to(self, t_ms: int) -> None:
        with self._turns:
            self._t_ns = max(self._t_ns, t_ms * 1_000_000)
            self.frames += 1

    def settle(self, stop: threading.Event) -> bool:
        """Hand the turn to every participant whose wait is over, one at a time, until all
        of them wait on the clock for a later frame; False if stopped first."""
        with self._turns:
            self._settling = True
            try:
                while True:
                    while self._members.running:
                        if stop.is_set() or self.closed:
                            return False
                        if not _wait_released(self._turns, self._driver, _SETTLE_POLL_S):
                            self._members.prune()
                    if stop.is_set() or self.closed:
                        return False
                    if not self._members.next_turn(self._t_ns):
                        return True
            finally:
                self._settling = False

    def close(self) -> None:
        """End lockstep: every waiting participant returns, later waits use the wall."""
        with self._turns:
            self.closed = True
            self._members.release_all()
            self._driver.set()
        self._locked.set()
