"""Issue 13 on the PX4 cascade: the shaped acceleration feed-forward and the acceleration
correction, checked on the SITL's own PX4 controller and vehicle (sim/px4_control.py, the
same code `python -m sim --vehicle px4` flies) and against the linear model they are
budgeted with (ras_mav/robust)."""

from __future__ import annotations

import numpy as np
import pytest

from ras_mav.flight.feedforward import shaped
from ras_mav.flight.follower import FollowerGains, accel_correction
from ras_mav.planning.robust import PX4_CASCADE, ground_correction
from ras_mav.robust import AIR_LEVELS, Loop, loop_for
from ras_mav.robust.closed_loop import GroundCorrection
from ras_mav.robust.tube import _analysed, _gust_std, plan_l1
from ras_mav.setpoints import SetpointStream
from sim.params import Params
from sim.px4_control import Px4PositionController, Px4Vehicle
from sim.tracking import Setpoint

RATE_HZ, PHYSICS_DT_S = 50, 0.004


def _bang_bang_stream() -> SetpointStream:
    """One axis (north) of a time-optimal-like plan: 1 s at rest (as the transit ends),
    then +0.8, -0.8, +0.8, -0.8 m/s² for 1.5 s each (ZOH, 50 Hz), then at rest."""
    t = np.arange(0, 9.0, 1.0 / RATE_HZ)
    a = np.where((t >= 1.0) & (t < 7.0),
                 0.8 * np.where(((t - 1.0) // 1.5) % 2 == 0, 1.0, -1.0), 0.0)
    dt = 1.0 / RATE_HZ
    v = np.concatenate([[0.0], np.cumsum(a[:-1]) * dt])
    p = np.concatenate([[0.0], np.cumsum(v[:-1] * dt + 0.5 * a[:-1] * dt * dt)])
    z = np.zeros_like(t)
    return SetpointStream(t, np.column_stack([p, z, z - 2.0]), np.column_stack([v, z, z]),
                          np.column_stack([a, z, z]), rate_hz=RATE_HZ)


def _fly_px4(stream: SetpointStream, lag_s: float = 0.0) -> float:
    """Largest north tracking error (m) of the SITL's PX4 cascade flying `stream`
    (setpoints held between samples, an actuator lag like sim/disturbances.py's)."""
    params = Params(px4_vehicle=True)
    veh = Px4Vehicle((0.0, 0.0, -2.0), params)
    ctl = Px4PositionController(params)
    on = np.ones(3, bool)
    applied, worst = np.zeros(3), 0.0
    for k in range(int(stream.t_s[-1] / PHYSICS_DT_S)):
        t = k * PHYSICS_DT_S
        i = min(int(t * RATE_HZ), len(stream) - 1)
        sp = Setpoint(stream.pos_ned_m[i], stream.vel_ned_mps[i], stream.acc_ned_mps2[i],
                      on, on, on)
        cmd = veh.clip_command(ctl.track(sp, veh, PHYSICS_DT_S))
        if lag_s > 0:
            applied = applied + (1.0 - np.exp(-PHYSICS_DT_S / lag_s)) * (cmd - applied)
        else:
            applied = cmd
        veh.step(applied, PHYSICS_DT_S, armed=True)
        ref = np.interp(t + PHYSICS_DT_S, stream.t_s, stream.pos_ned_m[:, 0])
        worst = max(worst, abs(float(veh.pos_ned_m[0]) - ref))
    return worst


@pytest.mark.parametrize("lag_s", [0.0, 0.05])
def test_shaped_feed_forward_tracks_on_the_sitls_px4_cascade(lag_s):
    """The plain feed-forward lags the plan by the attitude response and the actuator lag
    and loses vel_d of itself to the D term; the shaped one (feedforward.py) cuts the
    tracking error of a bang-bang profile by more than 4x (measured: 0.13 -> 0.025 m
    without lag, 0.16 -> 0.028 m with 0.05 s)."""
    stream = _bang_bang_stream()
    loop = Loop(PX4_CASCADE, ground_correction(), lag_s, shaped=True)
    plain, fixed = _fly_px4(stream, lag_s), _fly_px4(shaped(stream, loop), lag_s)
    assert plain > 0.1 and fixed < plain / 4, (plain, fixed)
    assert shaped(stream, Loop(PX4_CASCADE, lag_s=lag_s)) is stream  # not shaped: as is


def test_shaping_is_the_d_term_plus_the_advanced_plan():
    stream = _bang_bang_stream()
    loop = Loop(PX4_CASCADE, lag_s=0.05, shaped=True)
    out = shaped(stream, loop)
    k = int(round(loop.lead_s * RATE_HZ))
    a = stream.acc_ned_mps2[:, 0]
    assert np.allclose(out.acc_ned_mps2[: -k, 0], PX4_CASCADE.vel_d * a[: -k] + a[k:],
                       atol=1e-12)
    assert np.array_equal(out.pos_ned_m, stream.pos_ned_m)
    assert np.array_equal(out.vel_ned_mps, stream.vel_ned_mps)


def test_model_agrees_shaping_and_correction_shrink_the_tube():
    """The linear model the budget uses says the same: the plan's L1 term falls 8x with
    the shaping, and the acceleration correction halves the gust's tracking-error std."""
    air = AIR_LEVELS["moderate"]
    pi = GroundCorrection(0.3, 0.2, 0.5)
    plain = loop_for(air, PX4_CASCADE, pi)
    shaped_loop = loop_for(air, PX4_CASCADE, pi, shaped=True)
    assert plan_l1(shaped_loop, "e_m") < plan_l1(plain, "e_m") / 8
    robust = loop_for(air, PX4_CASCADE, ground_correction(), shaped=True)

    def gust_std(loop: Loop) -> float:
        return _gust_std(_analysed(loop, air.gust_tau_s)[0], "e_m", air)

    assert gust_std(robust) < 0.55 * gust_std(shaped_loop)


def test_accel_correction_is_a_clipped_horizontal_pd():
    g = FollowerGains()
    a = accel_correction(g, np.array([1.0, 0.0, -2.0]), np.zeros(3),
                         np.array([0.9, 0.0, -1.0]), np.array([0.0, 0.05, 0.3]))
    assert a == pytest.approx([g.acc_p_per_s2 * 0.1, -g.acc_d_per_s * 0.05, 0.0])
    big = accel_correction(g, np.array([5.0, -5.0, 0.0]), np.zeros(3), np.zeros(3),
                           np.zeros(3))
    assert big == pytest.approx([g.acc_max_mps2, -g.acc_max_mps2, 0.0])
