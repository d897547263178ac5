"""Table: clearance margin, acceleration headroom and certified stay per air level.

    python tools/air_table.py [--mission missions/paper.toml] [--k-sigma 3] [--k-headroom 2]

For each loop (the built-in SITL's ideal tracker; PX4's default gains) and each of issue
13's air levels: the headroom (u_plan = u_max - wind - k sigma_gust - feedback), the margin
(the tracking-error tube for plans within u_plan), the exact plan term for the mission's
own plan time-stretched to u_plan, and the stay certificate at the default settle margin.
Markdown on stdout; deterministic (no randomness).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from ras_mav.mission import Mission, load_mission
from ras_mav.planning import solve_mission
from ras_mav.robust import (
    AIR_LEVELS,
    GROUND_CORRECTION,
    PX4_DEFAULT,
    SITL_IDEAL,
    AutopilotGains,
    GroundCorrection,
    certify_stay,
    headroom_for,
    loop_for,
    margin_for,
    settle_margin_default,
)
from ras_mav.robust.stay_certificate import room_in_box
from ras_mav.robust.tube import plan_error_m

LOOPS: list[tuple[str, AutopilotGains, GroundCorrection]] = [
    ("built-in SITL (sim/tracking.py) + ground PI 0.3/0.8", SITL_IDEAL, GROUND_CORRECTION),
    ("PX4 defaults + ground PI 0.3/0.8", PX4_DEFAULT, GROUND_CORRECTION),
    ("PX4 defaults + ground PI 0.3/0.2", PX4_DEFAULT, GroundCorrection(0.3, 0.2, 0.5)),
]


def _plan_term(mission: Mission, inputs: np.ndarray, loop_args: tuple, u_plan_mps2: float,
               ) -> tuple[float, float]:
    """(largest exact plan-term error m, flight time s) of the plan stretched in time so
    that its acceleration stays within u_plan."""
    m = mission.frame.m_per_unit
    a_m = inputs * m
    s = math.sqrt(max(1.0, float(np.abs(a_m).max()) / u_plan_mps2))
    dt = mission.problem.dynamics.tau_s * s
    loop = loop_for(*loop_args)
    err = max(plan_error_m(loop, a_m[:, k] / s**2, dt) for k in range(2))
    return err, len(inputs) * dt


def table(mission: Mission, k_sigma: float, k_headroom: float) -> str:
    frame, target = mission.frame, mission.problem.target
    u_max = mission.problem.dynamics.u_max * frame.m_per_unit
    settle = settle_margin_default(target)
    box = target.box
    room = room_in_box(box, (box.x_lo + settle, box.y_lo + settle), frame)
    result = solve_mission(mission)
    assert result.plan is not None, "the mission's planner found no plan"
    inputs = np.asarray(result.plan.inputs, float)
    out = [f"mission `{mission.name}`: u_max {u_max:g} m/s², {frame.m_per_unit:g} m per field "
           f"unit, settle margin {settle:g} (room {min(room):.3f} m), plan "
           f"{len(inputs)} steps of {mission.problem.dynamics.tau_s:g} s "
           f"({result.plan.planner}); tube k = {k_sigma:g}, headroom k = {k_headroom:g}", ""]
    for title, autopilot, ground in LOOPS:
        out += [f"**{title}**", "",
                "| air | u_plan m/s² (of u_max) | wind + gust + feedback m/s² | margin field "
                "units (m) = wind + plan + kσ | worst case m | paper plan: plan term m, "
                "flight s | stay: certified abs(e) m, abs(v) m/s | fits | holds to |",
                "|---|---|---|---|---|---|---|---|---|"]
        for name, air in AIR_LEVELS.items():
            loop = loop_for(air, autopilot, ground)
            head = headroom_for(air, loop, u_max, k_headroom)
            marg = margin_for(air, loop, frame, u_max, k_sigma, k_headroom)
            cert = certify_stay(air, loop, room, k_sigma, u_max, target.v_tol * frame.m_per_unit)
            t = marg.tube
            ks = k_sigma * math.hypot(t.gust_sigma_m, t.noise_sigma_m)
            if head.feasible:
                err, t_s = _plan_term(mission, inputs, (air, autopilot, ground), head.u_plan_mps2)
                plan = f"{err:.3f}, {t_s:.1f}"
                u = f"{head.u_plan_mps2:.2f} ({100 * head.fraction:.0f} %)"
            else:
                plan, u = "no plan", "none"
            fits = "yes" if cert.fits else (
                "no: saturates" if not cert.linear_valid else "no")
            out.append(
                f"| {name} | {u} | {head.wind_mps2:.2f} + {head.gust_mps2:.2f} + "
                f"{head.feedback_mps2:.2f} | {marg.margin_field:.3f} = {t.wind_m:.3f} + "
                f"{t.plan_m:.3f} + {ks:.3f} | {t.worst_m:.3f} | {plan} | "
                f"{cert.pos_halfwidth_m:.3f}, {cert.vel_halfwidth_mps:.3f} | {fits} | "
                f"{cert.scale_max:.2f}x |")
        out.append("")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default="missions/paper.toml")
    ap.add_argument("--k-sigma", type=float, default=3.0, help="sigmas in the tube and stay")
    ap.add_argument("--k-headroom", type=float, default=2.0, help="sigmas of gust in headroom")
    args = ap.parse_args()
    print(table(load_mission(args.mission), args.k_sigma, args.k_headroom))


if __name__ == "__main__":
    main()
