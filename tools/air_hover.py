"""How well a hover measures the air (flight/air_estimate.py), on `sim/`'s own models.

Seeded hovers of HOVER_S on the SITL's PX4 cascade and airframe (sim/px4_control.py) with
sim/disturbances.py's wind (turned by 36°·k for seed k, as the air campaign does), gust,
position noise and lag, holding a point with robust flight's acceleration correction (from
the noisy 30 Hz positions, as the executive sends it); after PRE_S of the same hover (the
takeoff and the mode switch), the reported samples go to `estimate_air` against the
declared moderate air. Prints, per level, the spread of the estimates and how many hovers
count as stronger than declared:

    python tools/air_hover.py --seeds 100
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ras_mav.flight.air_estimate import HOVER_S, AirEstimate, estimate_air
from ras_mav.flight.follower import FollowerGains, accel_correction
from ras_mav.mission import load_mission
from ras_mav.planning.robust import budget_for
from ras_mav.robust import AIR_LEVELS, Air
from sim.disturbances import DisturbanceConfig, Disturbances
from sim.params import Params
from sim.px4_control import Px4PositionController, Px4Vehicle
from sim.tracking import Setpoint

DT_S, SAMPLE_EVERY, PRE_S = 0.004, 8, 3.0  # physics step; samples every 32 ms (~30 Hz)
MISSION = Path(__file__).resolve().parents[1] / "missions" / "paper-framed.toml"


def turned(air: Air, seed: int, seeds: int = 10) -> tuple[float, float]:
    a = 2.0 * math.pi * (seed % seeds) / seeds
    n, e = air.wind_ne_mps2
    return (math.cos(a) * n - math.sin(a) * e, math.sin(a) * n + math.cos(a) * e)


def hover(air: Air, seed: int) -> AirEstimate | None:
    """One seeded hover at (0, 0, -2) in `air`, judged against the mission's declared air."""
    budget = budget_for(load_mission(MISSION))
    assert budget.loop is not None
    dist = Disturbances(DisturbanceConfig(wind_ne_mps2=turned(air, seed),
                                          gust_sigma_mps2=air.gust_mps2,
                                          noise_pos_m=air.noise_pos_m, lag_s=air.lag_s,
                                          seed=seed))
    params = Params(px4_vehicle=True)
    veh, ctl = Px4Vehicle((0.0, 0.0, -2.0), params), Px4PositionController(params)
    hold, on = np.array([0.0, 0.0, -2.0]), np.ones(3, bool)
    meas_p, meas_v = veh.pos_ned_m.copy(), veh.vel_ned_mps.copy()
    t_s, pos, vel = [], [], []
    for k in range(int((PRE_S + HOVER_S) / DT_S)):
        if k % SAMPLE_EVERY == 0:
            meas_p, meas_v = dist.measure(veh.pos_ned_m, veh.vel_ned_mps)
            if k * DT_S >= PRE_S:
                t_s.append(k * DT_S)
                pos.append(meas_p)
                vel.append(meas_v)
        acc = accel_correction(FollowerGains(), hold, np.zeros(3), meas_p, meas_v)
        cmd = veh.clip_command(ctl.track(Setpoint(hold, np.zeros(3), acc, on, on, on), veh,
                                         DT_S))
        applied = dist.lagged(cmd, DT_S)
        d = dist.accel_mps2(DT_S)
        veh.step(applied if d is None else applied + d, DT_S, armed=True)
    return estimate_air(np.array(t_s), np.array(pos), np.array(vel), hold, budget.air,
                        budget.loop)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    args = ap.parse_args()
    print(f"{HOVER_S:g} s hovers ({PRE_S:g} s before), declared air moderate, "
          f"{args.seeds} seeds per level\n")
    print("| air | gust m/s²: true | estimate median | 5-95 % | noise m: true | estimate "
          "median, max | stronger than declared |")
    print("|---|---|---|---|---|---|---|")
    for level in ("calm", "light", "moderate", "strong"):
        air = AIR_LEVELS[level]
        est = [e for e in (hover(air, s) for s in range(args.seeds)) if e is not None]
        g = np.array([e.gust_mps2 for e in est])
        n = np.array([e.noise_pos_m for e in est])
        p5, p95 = np.percentile(g, [5, 95])
        print(f"| {level} | {air.gust_mps2:g} | {np.median(g):.2f} | {p5:.2f}-{p95:.2f} | "
              f"{air.noise_pos_m:g} | {np.median(n):.3f}, {n.max():.3f} | "
              f"{sum(e.stronger for e in est)} of {len(est)} |")


if __name__ == "__main__":
    main()
