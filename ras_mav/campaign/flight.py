"""The campaign's one door to the flight stack: fly(request) -> FlightOutcome.

Everything a fly case needs from the flight stack goes through this module, so that the
lockstep SITL (issue 12, item 5) plugs in here alone: `FlightRequest.lockstep` is carried
from the spec through the case, and `_clock()` is where a lockstep clock would be chosen for
both the SITL (its argv) and the executive (its injected clock). Until that exists, every
flight runs on the wall clock at `speed` (10 in the suite): the SITL and the executive are
both told the speed factor, as `ras-mav fly --sitl --speed S` does.

Per flight: a fresh `python -m sim` (SitlProcess) at the plan's start on the ground, with the
case's air and its truth CSV, sending to a free UDP port (or to a relay's port, which forwards
to the ground's free port with the case's faults, scaled from vehicle to wall seconds); a
Recorder on the case's log; `executive.fly`. The SITL's pid goes to `pidfile` first, so that a
parent whose worker was SIGKILLed can end the orphaned SITL (`reap_pids`), and the SITL is
also given a wall-clock `--duration` cap, so that nothing outlives a flight by long.
"""

from __future__ import annotations

import os
import signal
from dataclasses import asdict, dataclass
from pathlib import Path

from ras_mav.errors import LinkError
from ras_mav.mission import Mission
from ras_mav.plan import Plan

_TAKEOFF_ALLOWANCE_S = 40.0  # vehicle seconds for takeoff, going to the start, landing


@dataclass(frozen=True)
class AirSample:
    """One air level at one seed, in vehicle units."""

    wind_ne_mps2: tuple[float, float] = (0.0, 0.0)
    gust_mps2: float = 0.0
    noise_pos_m: float = 0.0
    noise_vel_mps: float = 0.0
    lag_s: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class FlightRequest:
    mission: Mission
    plan: Plan
    air: AirSample
    relay_faults: tuple[str, ...]  # `ras-mav relay --fault` items, vehicle seconds
    speed: float  # wall-clock speed factor
    lockstep: bool  # not yet available: must be False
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


def _clock(req: FlightRequest) -> tuple[float, tuple[str, ...]]:
    """(the executive's speed factor, extra SITL argv). The lockstep plug point."""
    if req.lockstep:
        raise NotImplementedError("lockstep SITL is not yet available")
    return req.speed, ()


def fly(req: FlightRequest) -> FlightOutcome:
    from ras_mav.executive import fly as fly_plan
    from ras_mav.link.transport import open_link
    from ras_mav.record import Recorder
    from ras_mav.relay import Relay
    from ras_mav.sitl_process import SitlOptions, SitlProcess, free_udp_port

    speed, clock_args = _clock(req)
    m = req.mission
    n, e, _ = m.frame.to_ned(req.plan.x0[[0, 2]])
    a = req.air
    options = SitlOptions(speed=speed, start_ned_m=(float(n), float(e), 0.0), seed=a.seed,
                          wind_ne_mps2=a.wind_ne_mps2, gust_mps2=a.gust_mps2,
                          noise_pos_m=a.noise_pos_m, noise_vel_mps=a.noise_vel_mps,
                          lag_s=a.lag_s)
    cap_s = 30.0 + 3.0 * (req.plan.duration_s + m.flight.stay_s + _TAKEOFF_ALLOWANCE_S) / speed
    gcs = free_udp_port()
    relay = None
    if req.relay_faults:
        up, down = _faults(req.relay_faults, speed)
        relay = Relay(("127.0.0.1", gcs), up, down, seed=a.seed).start()
    sitl = SitlProcess(options, relay.vehicle_port if relay else gcs, req.truth_csv,
                       extra_args=("--duration", f"{cap_s:.0f}", *clock_args, *req.sitl_args))
    link_error = ""
    try:
        sitl.start()
        assert sitl.proc is not None
        req.pidfile.write_text(f"{sitl.proc.pid}\n")
        rec = Recorder(req.log).start()
        try:
            rec.metadata("sitl", options.to_metadata())
            link = open_link(f"udpin:127.0.0.1:{gcs}", tap=rec.frame)
            try:
                result = fly_plan(m, req.plan, link, rec, speed=speed)
            finally:
                link.close()
        finally:
            rec.close()
    except LinkError as exc:
        link_error = str(exc)
    finally:
        sitl_exit = sitl.stop()
        if relay is not None:
            relay.stop()
    if link_error:
        return FlightOutcome(2, False, False, link_error, 0.0, 0.0, sitl_exit)
    code = 130 if result.interrupted else 0 if result.ok else 1
    return FlightOutcome(code, bool(result.ok), bool(result.completed), result.reason,
                         float(result.max_track_error_m), float(result.flight_time_s), sitl_exit)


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
