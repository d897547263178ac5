"""Issue 13 wiring, without flights: [flight.air] and [target] settle_margin in missions, the
settle point as a Problem transformation, the budget `ras-mav plan` prints, the replanner's
decisions and splices, and the flown verdict's tolerances."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ras_mav.errors import MissionError
from ras_mav.flight.follower import PathFollower
from ras_mav.flight.replan import (
    NoPlan,
    ReplanConfig,
    Splice,
    decide,
    hermite_offset,
    reference_at,
    splice,
)
from ras_mav.flight.verdict import FlownWindow, flown_verdict
from ras_mav.mission import load_mission, parse_mission
from ras_mav.planning import solve_mission
from ras_mav.planning.robust import budget_for
from ras_mav.planning.settle import first_in_target, settle_depth
from ras_mav.setpoints import VehicleLimits
from ras_mav.trajectory import compile_with_headroom
from ras_mav.verify import verify
from tests.conftest import MISSIONS, run_cli

BASE = {"field": {"x": [0.0, 5.0], "y": [0.0, 5.0]}, "start": {"x": 0.5, "y": 0.5},
        "planner": {"name": "route-lp"}}


def _mission(**tables):
    return parse_mission({**BASE, **tables}, "m.toml")


@pytest.mark.parametrize("air, expected", [
    ({"noise_pos_m": -0.1}, "m.toml: flight.air.noise_pos_m: expected a number >= 0"),
    ({"gusty": 1}, "m.toml: flight.air.gusty: expected one of the keys"),
    ({"level": "hurricane"}, "m.toml: flight.air.level: expected one of"),
])
def test_flight_air_errors_are_one_line(tmp_path, air, expected):
    with pytest.raises(MissionError) as e:
        _mission(flight={"air": air})
    assert str(e.value).startswith(expected) and "\n" not in str(e.value)
    key, value = next(iter(air.items()))
    text = (MISSIONS / "paper.toml").read_text() + f"\n[flight.air]\n{key} = {value!r}\n"
    (tmp_path / "m.toml").write_text(text.replace("'", '"'))
    r = run_cli("plan", str(tmp_path / "m.toml"), "--no-figures", "--out", str(tmp_path))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "flight.air." in r.stderr and "Traceback" not in r.stderr


def test_default_air_is_moderate_and_sets_margin_and_headroom():
    m = _mission()
    assert m.flight.air.level == "moderate" and m.flight.robust
    b = budget_for(m)
    # the PX4 cascade with the shaped feed-forward and the acceleration correction
    # (docs/robust-flight.md §9): 30 % of u_max, a 0.175 m tube
    assert b.feasible and 0.29 < b.headroom < 0.31
    assert abs(b.margin_field - 0.175) < 0.002
    assert "feed-forward shaped" in b.lines()[0] and "acceleration PD 2/2" in b.lines()[0]
    ideal = budget_for(_mission(flight={"autopilot": "ideal"}))
    assert ideal.head is not None and ideal.head.feasible and ideal.margin_field > 0.0
    off = budget_for(_mission(flight={"robust": False}))
    assert off.headroom == 0.8 and off.margin_field == 0.0 and "off" in off.lines()[0]
    strong = budget_for(_mission(flight={"air": {"level": "strong"}}))
    assert not strong.feasible and "leaves no acceleration" in strong.why


def test_settle_margin_on_a_small_target():
    """A 0.4 x 0.4 target: default settle margin 0.1; the plan rests that deep inside, and
    reach_index stays the first sample in the real target."""
    m = _mission(target={"x": [4.3, 4.7], "y": [4.3, 4.7]})
    assert m.settle_margin == pytest.approx(0.1)
    plan = solve_mission(m).plan
    assert plan is not None and verify(m.problem, plan).ok
    assert settle_depth(m.problem, plan) >= 0.1 - 1e-6
    assert plan.reach_index == first_in_target(m.problem.target, plan.states)
    edge = solve_mission(m, settle=False).plan
    assert edge is not None and settle_depth(m.problem, edge) < 0.05
    m2 = _mission(target={"x": [4.3, 4.7], "y": [4.3, 4.7], "settle_margin": 0.15})
    assert settle_depth(m2.problem, solve_mission(m2).plan) >= 0.15 - 1e-6
    with pytest.raises(MissionError, match="target.settle_margin: expected a margin below"):
        _mission(target={"x": [4.3, 4.7], "y": [4.3, 4.7], "settle_margin": 0.25})
    off = _mission(target={"x": [4.3, 4.7], "y": [4.3, 4.7]}, flight={"robust": False})
    assert off.settle_margin == 0.0


@pytest.mark.parametrize("x", [3.99998671998778, 3.999851755698166])
def test_a_start_just_outside_the_target_does_not_pass_through_it_and_leave(x):
    """Two starts of the 10,000-case campaign, at rest a hair outside the target's edge: the
    plan to the settle point was in Xt after one step (slower than v_tol) and then left it by
    speed, which the verifier's stay refuses. The target's edge is used, and said."""
    m = load_mission(MISSIONS / "paper.toml")
    x0 = np.array([x, 0.0, 4.87, 0.0])
    r = solve_mission(m, x0=x0)
    assert r.plan is not None and verify(m.problem.with_start(x0), r.plan).ok
    assert "settle point skipped (its path is in the target set at step 1" in r.message
    deep = solve_mission(m, x0=np.array([3.98, 0.0, 4.5, 0.0]))  # entering fast: settles deep
    assert "settle_skipped" not in deep.stats and settle_depth(m.problem, deep.plan) > 0.2


def test_plan_prints_what_it_used(tmp_path):
    r = run_cli("plan", str(MISSIONS / "paper.toml"), "--planner", "route-lp", "--no-figures",
                "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "margin: 0.175 field units" in r.stdout and "headroom: plan with u <= 0.30" in r.stdout
    assert "settle: at rest 0.25" in r.stdout and "over the plan to the target's edge" in r.stdout


CFG = ReplanConfig(drift_m=0.15, clearance_m=0.07, abort_drift_m=0.3, blend_accel_mps2=0.05)


def test_decide_triggers_rate_limit_and_abort():
    assert decide(CFG, 1.0, 0.1, 1.0, []).action == "go"
    d = decide(CFG, 1.0, 0.2, 1.0, [])
    assert d.action == "replan" and "drift 0.200" in d.reason
    assert decide(CFG, 1.0, 0.1, 0.05, []).action == "replan"
    assert decide(CFG, 1.5, 0.2, 1.0, [1.0]).action == "go"  # at most one per second
    d = decide(CFG, 9.0, 0.2, 1.0, [3.0, 5.0, 7.0, 8.0])
    assert d.action == "abort" and "cannot follow" in d.reason
    assert decide(CFG, 1.0, 0.31, 1.0, []).action == "abort"


def test_hermite_offset_starts_at_the_jump_and_fades():
    d0, dv0 = np.array([0.1, -0.05, 0.0]), np.array([0.02, 0.03, 0.0])
    t = np.linspace(0.0, 3.0, 301)
    p, v, a = hermite_offset(d0, dv0, 2.0, t)
    assert np.allclose(p[0], d0) and np.allclose(v[0], dv0)
    assert np.allclose(p[t >= 2.0], 0.0) and np.allclose(v[t >= 2.0], 0.0)
    assert np.allclose(np.gradient(p[:, 0], t)[5:195], v[5:195, 0], atol=1e-3)


def test_splice_is_continuous_in_position_velocity_and_correction():
    m = load_mission(MISSIONS / "paper-framed.toml")
    m = dataclasses.replace(m, planner=dataclasses.replace(m.planner, name="route-lp"))
    plan = solve_mission(m).plan
    b = budget_for(m)
    limits = VehicleLimits(1.0, 1.0)
    stream = compile_with_headroom(plan, m.frame, limits, b.headroom)
    t = 4.0
    ref_p, ref_v = reference_at(stream, t)
    meas_p, meas_v = ref_p + np.array([0.12, -0.08, 0.0]), ref_v + np.array([0.05, 0.0, 0.0])
    old = PathFollower(stream)
    old.correction(t - 0.1, meas_p)
    old.correction(t, meas_p)
    s = splice(m, b, limits, stream, t, meas_p, meas_v, t + 0.3, 0.05)
    assert isinstance(s, Splice), s
    k = s.start_index
    assert s.splice_t_s >= t + 0.3 and np.isclose(s.stream.t_s[k], s.splice_t_s)
    assert np.allclose(s.stream.pos_ned_m[: k + 1], stream.pos_ned_m[: k + 1])
    assert np.allclose(s.stream.vel_ned_mps[: k + 1], stream.vel_ned_mps[: k + 1])
    step = np.abs(np.diff(s.stream.pos_ned_m[k - 3: k + 4], axis=0)).max()
    assert step < 1.1 * np.abs(np.diff(stream.pos_ned_m, axis=0)).max() + 1e-6
    new = old.carried_to(s.stream)
    assert np.allclose(new.correction(t, meas_p), old.correction(t, meas_p))
    assert verify(m.problem, s.plan).checks["avoid_between"].ok
    assert settle_depth(m.problem, s.plan) >= m.settle_margin - 1e-6
    late = splice(m, b, limits, stream, t, meas_p, meas_v, stream.duration_s, 0.05)
    assert isinstance(late, NoPlan) and not late.retry


def _track_ending_at(m, end_xy):
    """A synthetic flown track: a straight line from the start to end_xy, then at rest."""
    t = np.linspace(0.0, 20.0, 601)
    s = np.clip(t / 15.0, 0.0, 1.0)
    start = m.problem.x0[[0, 2]]
    xy = start + np.outer(3 * s**2 - 2 * s**3, np.asarray(end_xy) - start)
    pos = m.frame.to_ned(xy)
    vel = np.gradient(pos, t, axis=0)
    return t, pos, vel


def test_flown_verdict_position_tolerance_follows_the_declared_noise():
    """Ending 0.03 inside the target's edge is "held" with today's slack, not with moderate
    air's 3 sigma = 0.06 tolerance."""
    m, m_off = _mission(), _mission(flight={"robust": False})  # no boxes in the way
    t, pos, vel = _track_ending_at(m, (4.03, 4.5))
    window = FlownWindow(0.0, 20.0, 0.1)
    assert flown_verdict(m_off, t, pos, vel, window).verdict.ok
    v = flown_verdict(m, t, pos, vel, window).verdict
    assert not v.ok and not v.checks["reach"].ok and v.extra["pos_tol"] == pytest.approx(0.06)
    deep = _track_ending_at(m, (4.5, 4.5))
    assert flown_verdict(m, *deep, window).verdict.ok


def test_replan_margin_grows_with_the_drift_seen():
    """Air stronger than declared: a replan keeps 1.5 times the largest drift seen as its
    margin (at most 0.45 m), never less than the budget's."""
    from ras_mav.flight.replan import replan_margin

    b = budget_for(_mission())
    assert replan_margin(b, 0.0, 1.0) == b.margin_field
    assert replan_margin(b, 0.2, 1.0) == pytest.approx(0.3)
    assert replan_margin(b, 1.0, 1.0) == pytest.approx(0.45)
    assert replan_margin(b, 0.2, 2.0) == pytest.approx(max(b.margin_field, 0.15))


def test_truth_is_judged_to_the_touchdown(tmp_path):
    """The truth's reach and stay end at the touchdown: the SITL's armed vehicle then slides
    on the ground (PX4's integrator holds the wind that the ground took away)."""
    from ras_mav.campaign.truth import judge_truth

    m = load_mission(MISSIONS / "paper-framed.toml")
    rows = ["t_s,n,e,d,vn,ve,vd,armed,mode"]
    for k in range(100):  # hover at (4.25, 4.25), descend, touch down, slide out south
        t = 0.02 * k
        d = -2.0 if k < 50 else min(0.0, -2.0 + 0.1 * (k - 50))
        n = 4.25 if k < 80 else 4.25 - 0.02 * (k - 79)
        rows.append(f"{t:.2f},{n:.3f},4.25,{d:.3f},0,0,0,1,OFFBOARD")
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    s = judge_truth(tmp_path / "t.csv", m)
    assert s.reached and s.stayed and s.settle_depth_m == pytest.approx(0.25)
    early = [r if i < 60 or i > 70 else r.replace(",4.25,", ",3.9,", 1)
             for i, r in enumerate(rows)]  # out of the target in the air: not stayed
    (tmp_path / "e.csv").write_text("\n".join(early) + "\n")
    assert not judge_truth(tmp_path / "e.csv", m).stayed


def test_a_replan_near_one_box_keeps_the_whole_margin_from_the_others():
    """A replan from 0.1 beside box 0 shrinks the margin for box 0 only (to 0.9 of the
    start's distance), every other box keeps the replan margin; the fallback shrinks it for
    all. Measured: a plan that kept the shrunk margin from every box flew into the next."""
    from ras_mav.flight.replan import START_SHARE, replan_margin, replan_problems

    m = load_mission(MISSIONS / "paper-framed.toml")
    b = budget_for(m)
    x0 = np.array([2.1, 0.0, 1.5, 0.0])  # 0.1 east of box 0 = [1, 2] x [1, 2]
    per_box, uniform = replan_problems(m, b, x0)
    margin = replan_margin(b, 0.0, m.frame.m_per_unit)
    grown = [q.x_hi - u.x_hi for q, u in zip(per_box.unsafe, m.problem.unsafe)]
    assert per_box.margin == 0.0 and grown[0] == pytest.approx(START_SHARE * 0.1)
    assert grown[1:] == pytest.approx([margin] * (len(grown) - 1))
    assert uniform.margin == pytest.approx(START_SHARE * 0.1)
    assert per_box.state_valid(x0) and uniform.state_valid(x0)
