"""The closed-loop model against the controllers it models, stepped in time.

The SITL's own inner loop (sim/tracking.py + the lag of sim/disturbances.py) and a plain
time-stepped transcription of PX4's PositionControl equations must follow the same error
trajectory as the state-space model, with ras-mav's ground PI on top.
"""

import numpy as np
import pytest

from ras_mav.robust import (
    AIR_LEVELS,
    GROUND_CORRECTION,
    NO_GROUND_CORRECTION,
    PX4_DEFAULT,
    SITL_IDEAL,
    Loop,
    closed_loop,
    loop_for,
)
from ras_mav.robust.closed_loop import simulate
from sim.disturbances import DisturbanceConfig, Disturbances
from sim.tracking import Setpoint, track
from sim.vehicle import Limits

DT = 0.002
WIND = 0.2


def _reference(t_end_s: float = 8.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bang-bang reference (a_ref held over DT): +0.3 for 1 s, coast, -0.3 for 1 s."""
    k = int(round(t_end_s / DT))
    t = np.arange(k) * DT
    a = np.where(t < 1.0, 0.3, 0.0) - np.where((t >= 2.0) & (t < 3.0), 0.3, 0.0)
    v = np.concatenate([[0.0], np.cumsum(a) * DT])
    p = np.concatenate([[0.0], np.cumsum(v[:-1] * DT + 0.5 * a * DT * DT)])
    return a, v, p


def _ground_pi(loop: Loop):
    """The executive's `_feedback` law, per axis: PI on (p_ref - p_meas)."""
    state = {"z": 0.0}

    def fb(err_m: float) -> float:
        out = loop.ground.kp * err_m + loop.ground.ki_per_s * state["z"]
        state["z"] += err_m * DT
        return out
    return fb


def _model_error(loop: Loop, a: np.ndarray) -> np.ndarray:
    ss = closed_loop(loop)
    w = np.column_stack([np.full(len(a), WIND), np.zeros(len(a)), a])
    xs = simulate(ss, np.zeros(len(ss.states)), w, DT)
    return xs @ ss.C[ss.outputs.index("e_m")]


@pytest.mark.parametrize("ground", [GROUND_CORRECTION, NO_GROUND_CORRECTION])
def test_sitl_ideal_model_matches_sim_tracking(ground):
    loop = Loop(SITL_IDEAL, ground, lag_s=0.05)
    a, v, p = _reference()
    dist = Disturbances(DisturbanceConfig(lag_s=loop.lag_s))
    limits, fb = Limits(), _ground_pi(loop)
    pos, vel = np.zeros(3), np.zeros(3)
    err = [0.0]
    on = np.array([True, False, False])
    for k in range(len(a)):
        off = fb(p[k] - pos[0])
        sp = Setpoint(np.array([p[k] + off, 0, 0]), np.array([v[k], 0, 0]),
                      np.array([a[k], 0, 0]), on, on, on)
        acc = dist.lagged(track(sp, pos, vel, limits), DT) + np.array([WIND, 0, 0])
        pos, vel = pos + vel * DT + 0.5 * acc * DT * DT, vel + acc * DT
        err.append(pos[0] - p[k + 1])
    err_sim = np.array(err)
    err_model = _model_error(loop, a)
    assert np.abs(err_sim).max() > 0.02  # the wind and the lag do move it
    assert np.abs(err_sim - err_model).max() < 2e-3


def test_px4_model_matches_position_control_equations():
    """PX4 PositionControl: v_sp = v_ref + Kp (p_sp - p); a_sp = a_ref + Kv (v_sp - v) + I
    - Kd v_dot (the measured acceleration); I' = Ki (v_sp - v); then the attitude and the
    actuator lags, stepped explicitly."""
    loop = Loop(PX4_DEFAULT, GROUND_CORRECTION, lag_s=0.05)
    g = PX4_DEFAULT
    a, v, p = _reference(12.0)
    fb = _ground_pi(loop)
    pos = vel = integ = a_att = a_act = vdot = 0.0
    err = [0.0]
    for k in range(len(a)):
        v_sp = v[k] + g.pos_p_per_s * (p[k] + fb(p[k] - pos) - pos)
        a_sp = a[k] + g.vel_p_per_s * (v_sp - vel) + integ - g.vel_d * vdot
        integ += g.vel_i_per_s2 * (v_sp - vel) * DT
        a_att += (a_sp - a_att) * DT / g.att_tau_s
        a_act += (a_att - a_act) * DT / loop.lag_s
        vdot = a_act + WIND
        pos, vel = pos + vel * DT + 0.5 * vdot * DT * DT, vel + vdot * DT
        err.append(pos - p[k + 1])
    err_sim = np.array(err)
    err_model = _model_error(loop, a)
    assert np.abs(err_sim).max() > 0.05
    # explicit Euler at 2 ms with a one-step-old v_dot (as PX4 differentiates) vs exact ZOH
    assert np.abs(err_sim - err_model).max() < 0.03 * np.abs(err_sim).max()


def test_feed_forward_is_exact_for_the_ideal_sitl_without_lag():
    ss = closed_loop(Loop(SITL_IDEAL, GROUND_CORRECTION, lag_s=0.0)).sub("a_ref_mps2", "e_m")
    assert np.allclose(ss.B, 0.0) and np.allclose(ss.D, 0.0)


def test_steady_state_gains():
    ideal_open = closed_loop(Loop(SITL_IDEAL, NO_GROUND_CORRECTION)).dc_gain()
    assert ideal_open[0, 0] == pytest.approx(1.0 / (1.0 * 4.0))  # wind offset d / (Kp Kv)
    for loop in (Loop(SITL_IDEAL), Loop(PX4_DEFAULT, lag_s=0.05)):
        dc = closed_loop(loop).dc_gain()
        assert dc[0, 0] == pytest.approx(0.0, abs=1e-12)  # an integrator takes the wind
        assert dc[0, 1] == pytest.approx(-1.0)  # a position bias is believed
        assert dc[2, 0] == pytest.approx(-1.0)  # the command holds the wind exactly


@pytest.mark.parametrize("level", list(AIR_LEVELS))
@pytest.mark.parametrize("autopilot", [SITL_IDEAL, PX4_DEFAULT])
def test_every_loop_is_stable(level, autopilot):
    ss = closed_loop(loop_for(AIR_LEVELS[level], autopilot))
    assert ss.stable
    assert ss.states[:2] == ("e", "ev")
