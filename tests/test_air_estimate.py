"""The in-flight air estimate (flight/air_estimate.py, docs/robust-flight.md §11): the
position noise from second differences, the gust from the hover's scatter through the loop
model, and when the air counts as stronger than declared. Seeded synthetic hovers; the
flights in tests/test_air_flights.py use it on the SITL."""

from __future__ import annotations

import numpy as np
import pytest

from ras_mav.flight.air_estimate import SETTLE_S, estimate_air, noise_std_m
from ras_mav.mission import load_mission
from ras_mav.planning.robust import budget_for
from ras_mav.robust import AIR_LEVELS
from ras_mav.robust.tube import gust_response
from tests.conftest import MISSIONS

RATE_HZ = 30.0


def _loop():
    return budget_for(load_mission(MISSIONS / "paper-framed.toml")).loop


def _hover(noise_m: float, gust_mps2: float, seed: int, hover_s: float = 6.0):
    """(t, pos, vel, loop) of a synthetic hover at the origin: a slow error (two sines per
    axis) whose rms, and whose speed's rms, are the loop's answer to `gust_mps2`, plus
    white noise on each position sample."""
    loop = _loop()
    k_pos, k_vel, _ = gust_response(loop, AIR_LEVELS["moderate"].gust_tau_s)
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, hover_s, 1.0 / RATE_HZ)
    ph = rng.uniform(0, 6.28, 2)
    slow = np.column_stack([np.sin(0.9 * t + p) + np.sin(2.3 * t + 2 * p) for p in ph])
    speed = np.column_stack([0.9 * np.cos(0.9 * t + p) + 2.3 * np.cos(2.3 * t + 2 * p)
                             for p in ph])
    judged = t >= SETTLE_S
    slow *= gust_mps2 * k_pos / np.sqrt(np.mean(slow[judged] ** 2, axis=0))
    speed *= gust_mps2 * k_vel / np.sqrt(np.mean(speed[judged] ** 2, axis=0))
    zero = np.zeros((len(t), 1))
    pos = np.hstack([slow, zero]) + noise_m * rng.standard_normal((len(t), 3))
    return t, pos, np.hstack([speed, zero]), loop


@pytest.mark.parametrize("sigma", [0.0, 0.02, 0.05])
def test_noise_from_second_differences(sigma):
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    motion = np.column_stack([0.3 * np.sin(t), 0.2 * t])  # smooth: a mm over three samples
    est = noise_std_m(t, motion + sigma * rng.standard_normal((len(t), 2)))
    assert est == pytest.approx(sigma, rel=0.1, abs=1e-3)


def test_uneven_samples_are_left_out():
    """A lost sample (a gap of two periods) would count the motion over it as noise."""
    t = np.arange(0.0, 5.0, 1.0 / RATE_HZ)
    keep = np.ones(len(t), bool)
    keep[::7] = False
    pos = np.column_stack([t**2, t])  # 2 m/s²: 2.2 mm second differences, 0 noise
    assert noise_std_m(t[keep], pos[keep]) < 1.5e-3


def test_moderate_hover_is_within_the_declared_moderate_air():
    t, pos, vel, loop = _hover(0.02, 0.2, seed=1)
    est = estimate_air(t, pos, vel, np.zeros(3), AIR_LEVELS["moderate"], loop)
    assert est is not None and not est.stronger and est.air == AIR_LEVELS["moderate"]
    assert est.noise_pos_m == pytest.approx(0.02, rel=0.15)
    assert est.gust_mps2 == pytest.approx(0.2, rel=0.15)
    assert "within the declared moderate air" in est.describe()


def test_strong_hover_is_stronger_than_declared_and_raises_noise_and_gust():
    t, pos, vel, loop = _hover(0.05, 0.4, seed=2)
    declared = AIR_LEVELS["moderate"]
    est = estimate_air(t, pos, vel, np.zeros(3), declared, loop)
    assert est is not None and est.stronger, est
    assert est.noise_pos_m == pytest.approx(0.05, rel=0.15)
    assert est.gust_mps2 == pytest.approx(0.4, rel=0.15)
    a = est.air  # the unobserved parts stay as declared
    assert a.noise_pos_m == pytest.approx(est.noise_pos_m, abs=1e-4)
    assert a.gust_mps2 == pytest.approx(est.gust_mps2, abs=1e-3)
    assert (a.wind_ne_mps2, a.lag_s, a.gust_tau_s) == (declared.wind_ne_mps2, declared.lag_s,
                                                      declared.gust_tau_s)
    assert "stronger than the declared moderate air" in est.describe()


def test_noise_alone_beyond_the_tolerance_is_stronger():
    t, pos, vel, loop = _hover(0.05, 0.0, seed=4)
    est = estimate_air(t, pos, vel, np.zeros(3), AIR_LEVELS["moderate"], loop)
    assert est is not None and est.stronger and est.air.gust_mps2 == 0.2


def test_too_short_a_hover_gives_no_estimate():
    t, pos, vel, loop = _hover(0.02, 0.2, seed=5, hover_s=SETTLE_S + 0.5)
    assert estimate_air(t, pos, vel, np.zeros(3), AIR_LEVELS["moderate"], loop) is None
