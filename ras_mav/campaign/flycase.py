"""A fly case: the planned case flown on its own SITL, judged by the SITL's truth, analysed.

The row gets the executive's outcome (flown_ok, fly_exit, its reason, tracking error), the
truth's verdict (truth_min_clearance_m, truth_reached, truth_stayed, settle_depth_m) and the
log analysis' headline numbers. Files go to DIR/logs/<case_id>/ (flight.mcap, truth.csv);
the campaign keeps or drops that folder per --keep-logs once the row is in.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

from ras_mav.campaign.cases import Case
from ras_mav.campaign.flight import AirSample, FlightRequest, fly, reap_pids
from ras_mav.campaign.truth import judge_truth
from ras_mav.mission import Mission
from ras_mav.plan import Plan


def case_dir(out_dir: Path, case: Case) -> Path:
    return out_dir / "logs" / case.case_id


def request(case: Case, mission: Mission, plan: Plan, work: Path) -> FlightRequest:
    air = case.air
    sample = AirSample(wind_ne_mps2=case.wind_ne_mps2, seed=case.seed) if air is None else \
        AirSample(wind_ne_mps2=case.wind_ne_mps2, gust_mps2=air.gust_mps2,
                  noise_pos_m=air.noise_pos_m, noise_vel_mps=air.noise_vel_mps,
                  lag_s=air.lag_s, seed=case.seed)
    return FlightRequest(mission=mission, plan=plan, air=sample, relay_faults=case.fault.relay,
                         speed=case.speed, lockstep=case.lockstep, log=work / "flight.mcap",
                         truth_csv=work / "truth.csv", pidfile=work / "pids")


def fly_row(case: Case, mission: Mission, plan: Plan, out_dir: Path,
            row: dict[str, Any]) -> None:
    work = case_dir(out_dir, case)
    if work.exists():  # a retry after a worker death starts clean
        shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    req = request(case, mission, plan, work)
    out = fly(req)
    truth = judge_truth(req.truth_csv, mission, out.mission_t0_vehicle_s)
    row.update(flown_ok=out.ok, fly_exit=out.fly_exit, fly_reason=out.reason,
               max_tracking_error_m=out.max_tracking_error_m, flight_time_s=out.flight_time_s,
               truth_min_clearance_m=_finite(truth.min_clearance_m),
               truth_reached=truth.reached, truth_stayed=truth.stayed,
               settle_depth_m=_finite(truth.settle_depth_m),
               log_path=str(req.log.relative_to(out_dir)) if req.log.exists() else None)
    _analysis(req.log, row)
    safe = truth.rows > 0 and truth.min_clearance_m > 0.0
    row["passed"] = bool(out.ok and safe and truth.reached and truth.stayed)
    if not row["passed"]:
        why = [] if out.ok else [out.reason]
        if not safe:
            why.append("truth touched a box" if truth.rows else "no truth recorded")
        if not (truth.reached and truth.stayed):
            why.append("truth " + ("left the target" if truth.reached else "never reached "
                                   "the target"))
        row["message"] = "; ".join(why)
    else:
        row["message"] = out.reason


def _analysis(log: Path, row: dict[str, Any]) -> None:
    """The log's analysis summary (what `ras-mav analyze` says), or a note why not."""
    from ras_mav.analyze.report import analyze
    from ras_mav.errors import RasMavError
    from ras_mav.record.reader import open_flight

    if not log.exists():
        return
    try:
        rep = analyze(open_flight(log))
    except (RasMavError, ValueError, IndexError) as exc:
        row["fly_reason"] = f"{row.get('fly_reason') or ''} (analysis: {exc})"[:500]
        return
    s = rep.summary()
    row.update(analysis_ok=bool(rep.ok), tracking_rms_m=_finite(s["tracking_rms_m"]),
               stream_rate_hz=_finite(s["stream_rate_hz"]), stream_gaps=int(s["stream_gaps"]),
               link_lost=int(s["link_lost"]))


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def reap(out_dir: Path, case: Case) -> None:
    """After a worker died with this case: end the SITL it had started."""
    reap_pids(case_dir(out_dir, case) / "pids")
