"""The stay certificate: an invariant ellipsoid checked by seeded simulation with bounded
disturbances from its boundary, and a case that must fail (too much wind, small target)."""

from dataclasses import replace

import numpy as np
import pytest

from ras_mav.frames import FieldFrame
from ras_mav.model import Box, Target
from ras_mav.robust import (
    AIR_LEVELS,
    NO_GROUND_CORRECTION,
    SITL_IDEAL,
    Air,
    certify_stay,
    loop_for,
    settle_margin_default,
)
from ras_mav.robust.closed_loop import simulate, zoh
from ras_mav.robust.stay_certificate import room_in_box, station_keeping

PAPER_TARGET = Box(4.0, 5.0, 4.0, 5.0)


def test_settle_margin_default():
    assert settle_margin_default(PAPER_TARGET) == 0.25
    assert settle_margin_default(Target(Box(0.0, 0.4, 0.0, 1.0))) == pytest.approx(0.1)
    settle = (4.25, 4.25)  # the margin in from the corner the paper's plans reach
    assert room_in_box(PAPER_TARGET, settle, FieldFrame()) == (0.25, 0.25)
    assert room_in_box(PAPER_TARGET, settle, FieldFrame(m_per_unit=2.0)) == (0.5, 0.5)


def _bounded_runs(cert, air, loop, runs: int, seed: int, t_s: float = 15.0):
    """V along closed-loop runs from random boundary points under random bounded inputs:
    a constant wind component in [-|wind|, |wind|], noise in +-k sigma_n per sample,
    a bang-bang gust drive +-k sigma_g held for random 0.03-1.5 s."""
    ss = station_keeping(loop, air)
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(cert.X)
    dt, n = 1.0 / loop.noise_rate_hz, int(t_s * loop.noise_rate_hz)
    worst_v, worst_e = 0.0, 0.0
    for _ in range(runs):
        wind = rng.uniform(-1.0, 1.0) * cert.wind_mps2
        u = rng.standard_normal(len(ss.states))
        x0 = wind * cert.x_eq_per_wind + L @ (u / np.linalg.norm(u))
        holds = np.repeat(rng.choice([-1.0, 1.0], n), rng.integers(1, 45, n))[:n]
        w = np.column_stack([np.full(n, wind), cert.n_bound_m * rng.choice([-1.0, 1.0], n),
                             cert.gust_bound_mps2 * holds])
        xs = simulate(ss, x0, w, dt)
        worst_v = max(worst_v, float(cert.V(xs, wind).max()))
        worst_e = max(worst_e, float(np.abs(xs[:, ss.states.index("e")]).max()))
    return worst_v, worst_e


def _greedy_runs(cert, air, loop, runs: int, seed: int, t_s: float = 12.0) -> float:
    """The largest V when every input pushes V up as hard as its bound allows at each
    10 ms step (w_i = bound_i sign((E'P (x - x_eq))_i)), from random boundary points."""
    ss = station_keeping(loop, air)
    Ad, Bd = zoh(ss, 0.01)
    rng = np.random.default_rng(seed)
    L, P = np.linalg.cholesky(cert.X), np.linalg.inv(cert.X)
    bounds = np.array([cert.n_bound_m, cert.gust_bound_mps2])
    worst = 0.0
    for _ in range(runs):
        wind = rng.choice([-1.0, 1.0]) * cert.wind_mps2
        u = rng.standard_normal(len(ss.states))
        x = wind * cert.x_eq_per_wind + L @ (u / np.linalg.norm(u))
        for _k in range(int(t_s / 0.01)):
            push = np.sign(ss.B[:, 1:].T @ P @ (x - wind * cert.x_eq_per_wind))
            x = Ad @ x + Bd @ np.r_[wind, bounds * np.where(push == 0, 1.0, push)]
            worst = max(worst, float(cert.V(x, wind)))
    return worst


@pytest.mark.parametrize("level", ["light", "moderate"])
def test_certified_set_is_invariant_under_bounded_air(level):
    air = AIR_LEVELS[level]
    loop = loop_for(air)
    cert = certify_stay(air, loop, (0.25, 0.25))
    v0 = cert.V(cert.x_eq_per_wind * 0.0)
    assert v0 < 1.0  # the settle point at rest is inside
    worst_v, worst_e = _bounded_runs(cert, air, loop, runs=20, seed=11)
    assert worst_v <= 1.0 + 1e-9
    assert worst_e <= cert.pos_halfwidth_m + 1e-9
    assert _greedy_runs(cert, air, loop, runs=2, seed=1) <= 1.0 + 1e-9
    # the check has teeth: the set for 71 % of the bounds (X halved) is left under them
    assert _greedy_runs(replace(cert, X=0.5 * cert.X), air, loop, runs=2, seed=1) > 1.0


def test_light_air_stay_fits_the_paper_target():
    air = AIR_LEVELS["light"]
    cert = certify_stay(air, loop_for(air), room_in_box(PAPER_TARGET, (4.25, 4.25), FieldFrame()))
    assert cert.fits and cert.linear_valid
    assert 0.0 < cert.pos_halfwidth_m < 0.25 and cert.scale_max > 1.0
    assert cert.u_peak_mps2 <= 1.0 and cert.fb_peak_m <= 0.5
    assert "fits in" in cert.describe() and "\n" not in cert.describe()


def test_saturation_or_speed_voids_the_fit():
    air = AIR_LEVELS["moderate"]  # inside the room in position, but the command saturates
    cert = certify_stay(air, loop_for(air), (0.25, 0.25))
    assert cert.pos_halfwidth_m < 0.25 and not cert.linear_valid and not cert.fits
    light = certify_stay(AIR_LEVELS["light"], loop_for(AIR_LEVELS["light"]), (0.25, 0.25),
                         v_tol_mps=0.05)
    assert light.vel_halfwidth_mps > 0.05 and not light.fits


def test_too_much_wind_for_a_small_target_fails_and_really_leaves():
    """Without ras-mav's ground correction the ideal SITL sits wind / (Kp Kv) off its
    setpoint: 0.125 m in 0.5 m/s² of wind, more than a 0.1 m room. The certificate says so,
    and the simulated vehicle does leave; with the ground PI the same wind is certified."""
    air = Air(wind_ne_mps2=(0.4, -0.3))
    open_loop = loop_for(air, SITL_IDEAL, NO_GROUND_CORRECTION)
    cert = certify_stay(air, open_loop, (0.1, 0.1))
    assert not cert.fits and cert.pos_halfwidth_m == pytest.approx(0.125)
    assert cert.scale_max == pytest.approx(0.1 / 0.125)
    ss = station_keeping(open_loop, air)
    xs = simulate(ss, np.zeros(len(ss.states)), np.tile([0.5, 0.0, 0.0], (600, 1)), 0.02)
    assert abs(xs[-1, ss.states.index("e")]) > 0.1
    assert certify_stay(air, loop_for(air), (0.1, 0.1)).fits


def test_calm_air_certifies_the_point():
    cert = certify_stay(AIR_LEVELS["calm"], loop_for(AIR_LEVELS["calm"]), (0.25, 0.25))
    assert cert.fits and cert.pos_halfwidth_m == 0.0 and cert.scale_max == float("inf")
