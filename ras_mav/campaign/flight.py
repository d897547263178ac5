"""The campaign's one door to the flight stack: fly(request) -> FlightOutcome.

Everything a fly case needs from the flight stack goes through this module. `_clock()`
chooses the pace for both sides: with `FlightRequest.lockstep` (the campaign's default) the
SITL runs `--lockstep` and the executive, its recorder and its link run on a LockstepClock
(ground time = vehicle time, speed factor 1), so the flight runs as fast as the CPU allows
and the same case and seed give the same truth, bit for bit; otherwise both run on the wall
clock at `speed`, as `ras-mav fly --sitl --speed S` does. A relay between them passes the
lockstep's grants and markers untouched; faults with times (delay, jitter, bursts, outages)
need the wall clock (`timeless`), and the campaign flies such cases so.

Per flight: a fresh SITL process (SitlProcess; forked from the worker, which has imported
`sim` already, when the worker runs one thread, else `python -m sim`) at the plan's start on
the ground, with the case's air and its truth CSV, sending to a free UDP port (or to a
relay's port, which forwards to the ground's free port with the case's faults, scaled from
vehicle to wall seconds); a Recorder on the case's log; `executive.fly`. The SITL's pid goes
to `pidfile` first, so that a parent whose worker was SIGKILLed can end the orphaned SITL
(`reap_pids`), and the SITL is also given a wall-clock `--duration` cap, so that nothing
outlives a flight by long.
"""

from __future__ import annotations

import os
import signal
from dataclasses import asdict, dataclass
from pathlib import Path

from ras_mav.clock import WALL, Clock
from ras_mav.errors import LinkError
from ras_mav.lockstep import LockstepClock
from ras_mav.mission import Disturbances, Mission
from ras_mav.plan import Plan

_TAKEOFF_ALLOWANCE_S = 40.0  # vehicle seconds for takeoff, going to the start, landing
LOCK_TIMEOUT_S = 10.0  # wall seconds for the lockstep SITL's first step marker


# One air level at one seed, in vehicle units: the mission's own disturbance record.
AirSample = Disturbances


@dataclass(frozen=True)
class FlightRequest:
    mission: Mission
    plan: Plan
    air: AirSample
    relay_faults: tuple[str, ...]  # `ras-mav relay --fault` items, vehicle seconds
    speed: float  # wall-clock speed factor (unused in lockstep)
    lockstep: bool  # on the lockstep SITL (needs timeless relay faults)
    log: Path
    truth_csv: Path
    pidfile: Path
    sitl_args: tuple[str, ...] = ()  # more `python -m sim` options (e.g. --gust-pulse)


@dataclass(frozen=True)
class FlightOutcome:
    fly_exit: int  # as `ras-mav fly` would exit: 0 ok, 1 aborted or spec failed, 2 link error
    ok: bool
    completed: bool
    reason: str
    max_tracking_error_m: float
    flight_time_s: float
    sitl_exit: int | None
    sitl_forked: bool = False  # the SITL was forked from this process (not exec'd)
    mission_t0_vehicle_s: float | None = None  # vehicle time of the plan's start (stream t 0)


def timeless(relay: tuple[str, ...] | list[str]) -> bool:
    """Relay faults that hold in lockstep: loss, duplication, reordering (no times)."""
    if not relay:
        return True
    from ras_mav.relay import parse_faults

    return not any(f.delay_s or f.jitter_s or f.burst_rate_hz or f.outages
                   for f in parse_faults(list(relay)))


def _clock(req: FlightRequest) -> tuple[float, Clock]:
    """(the executive's speed factor, the ground's clock) for the request's pace."""
    if req.lockstep:
        if not timeless(req.relay_faults):
            raise ValueError("lockstep flights take relay faults without times only")
        return 1.0, LockstepClock()
    return req.speed, WALL


def fly(req: FlightRequest) -> FlightOutcome:
    from ras_mav.executive import fly as fly_plan
    from ras_mav.link.lockstep import lockstep_metadata, wait_for_lock
    from ras_mav.link.transport import bind_udp, link_on
    from ras_mav.record import Recorder
    from ras_mav.relay import Relay
    from ras_mav.sitl_process import SitlOptions, SitlProcess

    speed, clock = _clock(req)
    m = req.mission
    n, e, _ = m.frame.to_ned(req.plan.x0[[0, 2]])
    a = req.air
    options = SitlOptions(speed=speed, start_ned_m=(float(n), float(e), 0.0), seed=a.seed,
                          wind_ne_mps2=a.wind_ne_mps2, gust_mps2=a.gust_mps2,
                          noise_pos_m=a.noise_pos_m, noise_vel_mps=a.noise_vel_mps,
                          lag_s=a.lag_s, lockstep=req.lockstep)
    cap_s = 30.0 + 3.0 * (req.plan.duration_s + m.flight.stay_s + _TAKEOFF_ALLOWANCE_S) / speed
    bound = bind_udp()  # the ground's port, held before the relay and the SITL are told it
    gcs = bound.port
    relay = None
    if req.relay_faults:
        up, down = _faults(req.relay_faults, speed)
        relay = Relay(("127.0.0.1", gcs), up, down, seed=a.seed).start()
    sitl = SitlProcess(options, relay.vehicle_port if relay else gcs, req.truth_csv,
                       extra_args=("--duration", f"{cap_s:.0f}", *req.sitl_args), fork=True)
    link_error = ""
    try:
        sitl.start()
        assert sitl.proc is not None
        req.pidfile.write_text(f"{sitl.proc.pid}\n")
        rec = Recorder(req.log, clock=clock).start()
        try:
            rec.metadata("sitl", options.to_metadata())
            link = link_on(bound, tap=rec.frame, clock=clock)
            try:
                wait_for_lock(link, LOCK_TIMEOUT_S)
                result = fly_plan(m, req.plan, link, rec, speed=speed)
                if isinstance(clock, LockstepClock):
                    rec.metadata("lockstep", lockstep_metadata(clock))
            finally:
                link.close()
        finally:
            rec.close()
    except LinkError as exc:
        link_error = str(exc)
    finally:
        bound.close()  # if the link never took it
        sitl_exit = sitl.stop()
        if relay is not None:
            relay.stop()
    if link_error:
        return FlightOutcome(2, False, False, link_error, 0.0, 0.0, sitl_exit, sitl.forked)
    code = 130 if result.interrupted else 0 if result.ok else 1
    t0 = result.verdict.extra.get("t0_vehicle_s") if result.verdict is not None else None
    return FlightOutcome(code, bool(result.ok), bool(result.completed), result.reason,
                         float(result.max_track_error_m), float(result.flight_time_s), sitl_exit,
                         sitl.forked, None if t0 is None else float(t0))


def _faults(items: tuple[str, ...], speed: float):
    """The relay's faults, from vehicle seconds to wall seconds."""
    from ras_mav.relay import Faults, parse_faults  # the relay's own grammar

    def scaled(f: Faults) -> Faults:
        return Faults(**{**asdict(f), "delay_s": f.delay_s / speed, "jitter_s": f.jitter_s / speed,
                         "burst_rate_hz": f.burst_rate_hz * speed,
                         "burst_mean_s": f.burst_mean_s / speed,
                         "outages": tuple((s / speed, d / speed) for s, d in f.outages)})

    up, down = parse_faults(list(items))
    return scaled(up), scaled(down)


def reap_pids(pidfile: Path) -> None:
    """End the process groups listed in pidfile (a SITL whose worker died)."""
    try:
        pids = [int(p) for p in pidfile.read_text().split()]
    except (OSError, ValueError):
        return
    for pid in pids:
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    pidfile.unlink(missing_ok=True)
