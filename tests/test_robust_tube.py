"""The tube's norms on systems with known answers, checked against seeded simulation, and
the margin/headroom rules built on them."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from ras_mav.frames import FieldFrame
from ras_mav.mission import load_mission
from ras_mav.planning import solve_mission
from ras_mav.robust import (
    AIR_LEVELS,
    PX4_DEFAULT,
    SITL_IDEAL,
    Air,
    Loop,
    StateSpace,
    closed_loop,
    headroom_for,
    loop_for,
    margin_for,
    tube_for,
)
from ras_mav.robust._norms import l1_and_step_peak, stationary_std
from ras_mav.robust.closed_loop import simulate
from ras_mav.robust.tube import plan_error_m
from sim.disturbances import DisturbanceConfig, Disturbances


def _siso(A, B, C) -> StateSpace:
    A, B, C = (np.atleast_2d(np.array(m, float)) for m in (A, B, C))
    return StateSpace(A, B, C, np.zeros((1, 1)), tuple(f"x{i}" for i in range(len(A))),
                      ("u",), ("y",))


def test_norms_of_known_systems():
    l1, peak = l1_and_step_peak(_siso([[-2.0]], [[2.0]], [[1.0]]))  # 1 / (0.5 s + 1)
    assert l1[0, 0] == pytest.approx(1.0, rel=2e-3) and peak[0, 0] == pytest.approx(1.0, rel=1e-3)
    w, z = 2.0, 0.2  # w² / (s² + 2 z w s + w²): overshoot exp(-pi z / sqrt(1 - z²))
    l1, peak = l1_and_step_peak(_siso([[0, 1], [-w * w, -2 * z * w]], [[0], [w * w]], [[1, 0]]))
    assert peak[0, 0] == pytest.approx(1 + math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-3)
    assert l1[0, 0] > peak[0, 0]
    lag = _siso([[-1.0]], [[1.0]], [[1.0]])
    # x' = -x + g, g Gauss-Markov (sigma 1, tau 2): var x = tau / (1 + tau); white q: q / 2
    assert stationary_std(lag, "y", "u", 1.0, shaping_tau_s=2.0) == pytest.approx(math.sqrt(2 / 3))
    assert stationary_std(lag, "y", "u", 0.5) == pytest.approx(0.5)


def test_l1_is_attained_by_a_bang_bang_wind():
    """The worst case is real: d(t) = sign h(T - t) drives e(T) to the L1 norm."""
    ss = closed_loop(Loop(SITL_IDEAL, lag_s=0.05)).sub("d_mps2", "e_m")
    dt, n = 0.005, 6000
    xs = simulate(ss, np.zeros(len(ss.states)), np.r_[1.0, np.zeros(n - 1)][:, None] / dt, dt)
    h = xs[1:] @ ss.C[0]  # impulse response samples (a unit-area pulse over dt)
    d = np.sign(h[::-1])
    e = simulate(ss, np.zeros(len(ss.states)), d[:, None], dt) @ ss.C[0]
    l1, _ = l1_and_step_peak(ss)
    assert abs(e[-1]) == pytest.approx(l1[0, 0], rel=0.02)


def test_gust_and_noise_std_match_seeded_simulation():
    air = AIR_LEVELS["moderate"]
    loop = loop_for(air)
    tube = tube_for(air, loop, 0.0)
    ss = closed_loop(loop)
    out = ss.C[ss.outputs.index("e_m")]
    dt, n = 0.05, 24000  # 1200 s
    gusts = Disturbances(DisturbanceConfig(gust_sigma_mps2=air.gust_mps2, gust_tau_s=2.0, seed=3))
    g = np.array([gusts.accel_mps2(dt)[0] for _ in range(n)])
    e = simulate(ss, np.zeros(len(ss.states)), np.column_stack([g, 0 * g, 0 * g]), dt) @ out
    assert np.std(e[200:]) == pytest.approx(tube.gust_sigma_m, rel=0.15)
    dt_n = 1.0 / loop.noise_rate_hz
    noise = np.random.default_rng(4).normal(0.0, air.noise_pos_m, 9000)
    e = simulate(ss, np.zeros(len(ss.states)),
                 np.column_stack([0 * noise, noise, 0 * noise]), dt_n) @ out
    assert np.std(e[300:]) == pytest.approx(tube.noise_sigma_m, rel=0.2)


def test_headroom_rule():
    calm = AIR_LEVELS["calm"]
    full = headroom_for(calm, loop_for(calm))
    assert full.u_plan_mps2 == pytest.approx(1.0) and full.fraction == pytest.approx(1.0)
    plans = [headroom_for(AIR_LEVELS[k], loop_for(AIR_LEVELS[k])) for k in ("light", "moderate")]
    assert 1.0 > plans[0].u_plan_mps2 > plans[1].u_plan_mps2 > 0.0
    for h in plans:  # u_plan = u_max - wind - k sigma_gust - feedback, exactly
        assert h.u_plan_mps2 == pytest.approx(h.u_max_mps2 - h.wind_mps2 - h.gust_mps2
                                              - h.feedback_mps2)
        assert h.feedback_mps2 > 0 and "\n" not in h.describe()
    strong = headroom_for(AIR_LEVELS["strong"], loop_for(AIR_LEVELS["strong"]))
    assert not strong.feasible and strong.fraction == 0.0
    assert strong.describe().startswith("headroom: none")
    assert headroom_for(AIR_LEVELS["light"], loop_for(AIR_LEVELS["light"]),
                        u_max_mps2=2.0).u_plan_mps2 > plans[0].u_plan_mps2


def test_margin_grows_with_air_and_follows_the_frame():
    margins = [margin_for(AIR_LEVELS[k], loop_for(AIR_LEVELS[k]), FieldFrame()).margin_m
               for k in ("calm", "light", "moderate", "strong")]
    assert margins[0] == 0.0 and margins == sorted(margins) and margins[-1] > margins[1]
    air = AIR_LEVELS["moderate"]
    m1 = margin_for(air, loop_for(air), FieldFrame())
    m2 = margin_for(air, loop_for(air), FieldFrame(m_per_unit=2.0))
    assert m2.margin_m == pytest.approx(m1.margin_m)
    assert m2.margin_field == pytest.approx(m1.margin_field / 2)
    t = m1.tube
    assert t.stat_m == pytest.approx(t.wind_m + t.plan_m + 3 * math.hypot(t.gust_sigma_m,
                                                                         t.noise_sigma_m))
    assert t.worst_m > t.stat_m and "\n" not in m1.describe()


@pytest.mark.parametrize("autopilot", [SITL_IDEAL, PX4_DEFAULT])
def test_a_plan_stays_inside_its_l1_bound(autopilot):
    air = Air(lag_s=0.05)
    loop = loop_for(air, autopilot)
    u = 0.4
    a = np.repeat([u, -u, 0.0, -u, u, 0.0], 20)  # 0.1 s steps
    err = plan_error_m(loop, a, 0.1)
    assert 0.0 < err <= tube_for(air, loop, u).plan_m
    assert plan_error_m(Loop(SITL_IDEAL), a, 0.1) == pytest.approx(0.0, abs=1e-12)


ROOT = Path(__file__).resolve().parents[1]


def _air_sim():
    """tools/air_sim.py: the SITL's own (nonlinear, clipped) models flying a plan."""
    path = ROOT / "tools" / "air_sim.py"
    spec = importlib.util.spec_from_file_location("air_sim", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_headroom_keeps_the_sitl_inside_the_margin():
    """Seeded flight of the paper plan in moderate air on sim/'s models: at the headroom
    budget the error stays inside the margin; at today's 0.8 of u_max the command
    saturates and the error is far larger (seed 0: 0.073 m vs 0.147 m)."""
    air_sim = _air_sim()
    mission = load_mission(ROOT / "missions" / "paper.toml")
    inputs = np.asarray(solve_mission(mission).plan.inputs, float)
    air = AIR_LEVELS["moderate"]
    loop = loop_for(air)
    head = headroom_for(air, loop)
    err, _ = air_sim.fly(mission, inputs, air, head.u_plan_mps2, seed=0)
    assert err <= margin_for(air, loop, FieldFrame()).margin_m
    err_today, _ = air_sim.fly(mission, inputs, air, 0.8, seed=0)
    assert err_today > 1.5 * err
