"""Seeded flights of the built-in SITL's own models (no MAVLink): the check of the tube.

    python tools/air_sim.py [--mission missions/paper.toml] [--seeds 20]

The vehicle is sim/vehicle.py's double integrator under sim/tracking.py's inner loop (with
its acceleration clip), sim/disturbances.py's wind, gust, noise and lag, and ras-mav's
ground PI (executive.py's gains, time-tracking here: the executive's path-following
differs only along the track), after holding the start for 6 s without it (the goto).
The mission's plan is time-stretched so that its acceleration stays within a budget: the
headroom_for() budget, and today's 0.8 of u_max. The wind's direction is drawn per seed.
Prints, per air level and budget, the largest per-axis tracking error (median and max over
seeds) beside the tube for that budget, and the largest drift from the end point during a
5 s stay beside the certified half-width.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from ras_mav.mission import Mission, load_mission
from ras_mav.planning import solve_mission
from ras_mav.robust import AIR_LEVELS, Air, certify_stay, headroom_for, loop_for, tube_for
from sim.disturbances import DisturbanceConfig, Disturbances
from sim.tracking import Setpoint, track
from sim.vehicle import Limits, VehicleModel

DT_S = 0.004
SETTLE_S = 6.0  # holding the start before the stream, without the ground correction (goto)
STAY_S = 5.0
TODAY_FRACTION = 0.8


def _reference(mission: Mission, inputs: np.ndarray, u_budget: float) -> tuple[np.ndarray, ...]:
    """(p, v, a) (K, 2) in NED metres sampled at DT_S: the plan stretched to u_budget, then
    a stay at rest at its end."""
    fr, tau = mission.frame, mission.problem.dynamics.tau_s
    a_ne = fr.vec_to_ned(inputs)[:, :2]
    s = math.sqrt(max(1.0, float(np.abs(a_ne).max()) / u_budget))
    per = max(1, int(round(tau * s / DT_S)))
    a = np.vstack([np.repeat(a_ne / s**2, per, axis=0), np.zeros((int(STAY_S / DT_S), 2))])
    x0 = mission.problem.x0
    p0 = fr.to_ned(np.array([x0[0], x0[2]]))[:2]
    v0 = fr.vec_to_ned(np.array([x0[1], x0[3]]))[:2] / s
    v = v0 + np.vstack([np.zeros((1, 2)), np.cumsum(a, axis=0) * DT_S])
    p = p0 + np.vstack([np.zeros((1, 2)), np.cumsum(v[:-1] * DT_S + 0.5 * a * DT_S**2, axis=0)])
    return p[:-1], v[:-1], a, len(inputs) * per


def fly(mission: Mission, inputs: np.ndarray, air: Air, u_budget: float, seed: int,
        ) -> tuple[float, float]:
    """(largest per-axis tracking error m, largest per-axis drift from the end in the stay m)."""
    p_ref, v_ref, a_ref, k_end = _reference(mission, inputs, u_budget)
    angle = np.random.default_rng(seed).uniform(0.0, 2 * math.pi)
    c, s = math.cos(angle), math.sin(angle)
    wn, we = air.wind_ne_mps2
    dist = Disturbances(DisturbanceConfig((c * wn - s * we, s * wn + c * we), air.gust_mps2,
                                          air.gust_tau_s, air.noise_pos_m, 0.0, air.lag_s, seed))
    veh = VehicleModel((p_ref[0, 0], p_ref[0, 1], -2.0), Limits())
    veh.vel_ned_mps = np.r_[v_ref[0], 0.0]  # the reference's start velocity
    loop = loop_for(air)
    g, meas_every = loop.ground, max(1, int(round(1.0 / (loop.noise_rate_hz * DT_S))))
    on = np.ones(3, bool)
    hold = Setpoint(np.r_[p_ref[0], -2.0], np.r_[v_ref[0], 0.0], np.zeros(3), on, on, on)
    for _ in range(int(SETTLE_S / DT_S) if not np.any(v_ref[0]) else 0):
        _step(veh, dist, hold)
    z, meas = np.zeros(2), dist.measure(veh.pos_ned_m, veh.vel_ned_mps)[0][:2]
    errs = np.empty((len(a_ref), 2))
    for k in range(len(a_ref)):
        if k % meas_every == 0:
            meas = dist.measure(veh.pos_ned_m, veh.vel_ned_mps)[0][:2]
        err = p_ref[k] - meas
        z = np.clip(z + err * DT_S, -g.max_m / g.ki_per_s, g.max_m / g.ki_per_s)
        fb = np.clip(g.kp * err + g.ki_per_s * z, -g.max_m, g.max_m)
        sp = Setpoint(np.r_[p_ref[k] + fb, -2.0], np.r_[v_ref[k], 0.0], np.r_[a_ref[k], 0.0],
                      on, on, on)
        _step(veh, dist, sp)
        errs[k] = veh.pos_ned_m[:2] - p_ref[min(k + 1, len(p_ref) - 1)]
    stay = np.abs(errs[k_end + int(1.0 / DT_S):]).max()  # from 1 s after the plan's end
    return float(np.abs(errs[:k_end]).max()), float(stay)


def _step(veh: VehicleModel, dist: Disturbances, sp: Setpoint) -> None:
    """One physics step as sim/server.py takes it: clipped command, lag, then wind/gust."""
    acc = dist.lagged(veh.clip_command(track(sp, veh.pos_ned_m, veh.vel_ned_mps, veh.limits)),
                      DT_S)
    gust = dist.accel_mps2(DT_S)
    veh.step(acc + (gust if gust is not None else 0.0), DT_S, armed=True)


def report(mission: Mission, seeds: int) -> str:
    inputs = np.asarray(solve_mission(mission).plan.inputs, float)  # type: ignore[union-attr]
    u_max = mission.problem.dynamics.u_max * mission.frame.m_per_unit
    rows = ["| air | budget m/s² | tracking error m: median, max | margin m | stay drift m: "
            "median, max | certified m |", "|---|---|---|---|---|---|"]
    for name in ("light", "moderate", "strong"):
        air = AIR_LEVELS[name]
        loop = loop_for(air)
        head = headroom_for(air, loop, u_max)
        cert = certify_stay(air, loop, (0.25, 0.25), u_max_mps2=u_max)
        budgets = [("headroom", head.u_plan_mps2)] if head.feasible else []
        budgets.append(("today 0.8", TODAY_FRACTION * u_max))
        for label, u in budgets:
            runs = np.array([fly(mission, inputs, air, u, seed) for seed in range(seeds)])
            margin = tube_for(air, loop, u).stat_m
            rows.append(f"| {name} | {label} {u:.2f} | {np.median(runs[:, 0]):.3f}, "
                        f"{runs[:, 0].max():.3f} | {margin:.3f} | "
                        f"{np.median(runs[:, 1]):.3f}, {runs[:, 1].max():.3f} | "
                        f"{cert.pos_halfwidth_m:.3f} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default="missions/paper.toml")
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    print(report(load_mission(args.mission), args.seeds))


if __name__ == "__main__":
    main()
