"""The physics tick on Python floats (sim/vec.py) is the numpy code it replaced: norms decide
exactly as numpy's, the blocked normal draws are the one-by-one sequence, and a flight
through every mode law lands where the numpy code put it (golden numbers below, from the
numpy version of sim/ before the change: bit for bit on the machine that made them)."""

import math

import numpy as np
import pytest

from sim import SitlConfig, SitlServer
from sim.disturbances import DisturbanceConfig, Disturbances
from sim.testing import physics_tick
from sim.tracking import Setpoint
from sim.vec import norm, norm2_le, norm_le, norm_limited, norm_lt

DT = 1.0 / 250.0


def _np_limited(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit or n == 0.0 else v * (limit / n)


def test_norms_decide_as_numpy_also_at_the_limit():
    rng = np.random.default_rng(5)
    for _ in range(3000):
        v = rng.standard_normal(3) * rng.uniform(0.0, 20.0)
        x, y, z = v.tolist()
        for limit in (float(np.linalg.norm(v)), float(np.linalg.norm(v[:2])),
                      float(rng.uniform(0.0, 20.0)), 0.0):
            for lim in (limit, math.nextafter(limit, 0.0), math.nextafter(limit, math.inf)):
                assert norm_le(lim, x, y, z) == (float(np.linalg.norm(v)) <= lim)
                assert norm_lt(lim, x, y, z) == (float(np.linalg.norm(v)) < lim)
                assert norm2_le(lim, x, y) == (float(np.linalg.norm(v[:2])) <= lim)
                assert norm_limited(x, y, lim) == tuple(_np_limited(v[:2], lim).tolist())
        assert norm(x, y) == float(np.linalg.norm(v[:2]))
    assert norm_limited(0.0, 0.0, 0.0) == (0.0, 0.0)


def test_blocked_draws_are_the_one_by_one_sequence():
    """Gusts and noise as the numpy code drew them: standard_normal(2) per step from the
    gust stream, standard_normal(3) per measurement from the noise stream."""
    cfg = DisturbanceConfig(wind_ne_mps2=(0.2, -0.1), gust_sigma_mps2=0.3, noise_pos_m=0.05,
                            noise_vel_mps=0.01, seed=11)
    d = Disturbances(cfg)
    gust_seq, noise_seq = np.random.SeedSequence(cfg.seed).spawn(2)
    g_rng, n_rng = np.random.default_rng(gust_seq), np.random.default_rng(noise_seq)
    gust = np.zeros(2)
    phi = math.exp(-DT / cfg.gust_tau_s)
    p, v = np.array([1.0, 2.0, -3.0]), np.array([0.1, 0.0, -0.2])
    for _ in range(700):  # past the block size
        gust = phi * gust + cfg.gust_sigma_mps2 * math.sqrt(1.0 - phi * phi) * \
            g_rng.standard_normal(2)
        assert d.accel_mps2(DT).tolist() == [0.2 + gust[0], -0.1 + gust[1], 0.0]
        mp, mv = d.measure(p, v)
        assert mp.tolist() == (p + cfg.noise_pos_m * n_rng.standard_normal(3)).tolist()
        assert mv.tolist() == (v + cfg.noise_vel_mps * n_rng.standard_normal(3)).tolist()


def _flight(dist: DisturbanceConfig) -> list[tuple[list[float], list[float], str]]:
    """Takeoff, hold, an offboard circle (pos+vel+acc), an acceleration beyond the tilt limit,
    a velocity beyond the speed limit until the offboard-loss failsafe returns, hold
    (brake), altitude, return, land: the state after each phase."""
    srv = SitlServer(SitlConfig(vehicle="px4", lockstep=True, listen_port=0,
                                targets=[("127.0.0.1", 9)], disturbances=dist))
    fc = srv.fc
    on, off = np.ones(3, bool), np.zeros(3, bool)
    out = []

    def ticks(n: int) -> None:
        for _ in range(n):
            physics_tick(srv)
        out.append((srv.vehicle.pos_ned_m.tolist(), srv.vehicle.vel_ned_mps.tolist(),
                    fc.mode.name))

    try:
        fc.arm(srv.time_s)
        fc.takeoff(srv.time_s, 2.0)
        ticks(1500)
        w = 0.8
        for k in range(400):
            c, s = math.cos(w * k * 0.02), math.sin(w * k * 0.02)
            fc.on_setpoint(Setpoint(np.array([c, s, -2.0]), np.array([-w * s, w * c, 0.0]),
                                    np.array([-w * w * c, -w * w * s, 0.0]), on, on, on),
                           srv.time_s)
            if k == 0:
                fc.set_mode(srv.persona.mode("OFFBOARD"), srv.time_s)
            for _ in range(5):
                physics_tick(srv)
        ticks(0)
        fc.on_setpoint(Setpoint(np.zeros(3), np.zeros(3), np.array([30.0, 20.0, -1.0]),
                                off, off, on), srv.time_s)
        ticks(50)
        fc.on_setpoint(Setpoint(np.zeros(3), np.array([20.0, -15.0, 0.0]), np.zeros(3),
                                off, on, off), srv.time_s)
        ticks(300)
        for mode, n in (("LOITER", 1500), ("ALTCTL", 100), ("RTL", 500), ("LAND", 4000)):
            fc.set_mode(srv.persona.mode(mode), srv.time_s)
            ticks(n)
    finally:
        srv.stop()
    return out


# (north, east, down) m and (vn, ve, vd) m/s after each phase, and the mode then
GOLDEN = {
    "wind+lag": [
        ([0.15318066622320453, 0.07659033311160227, -1.809879210651295],
         [0.03725302600421024, 0.01862651300210512, 0.019265909430237847], 'LOITER'),
        ([1.098370955091731, 0.16049720137138054, -1.9988708319041424],
         [-0.10998819618202274, 0.8723175918823992, -0.0005164879269866834], 'OFFBOARD'),
        ([1.0997987745086897, 0.3563191580338026, -2.011725691061706],
         [0.3453345238839227, 1.2239985480782272, -0.15335831174267225], 'OFFBOARD'),
        ([6.013269538729969, -0.8969953463362509, -2.0929053282206636],
         [7.356600076612143, -4.535787669281201, -0.5764637205699962], 'RTL'),
        ([20.01599879581912, -9.699475229715285, -2.062933151751631],
         [0.2028234903421569, -0.14738090991213829, 0.005371277872176926], 'LOITER'),
        ([20.100420683132736, -9.753345974120254, -2.0611427111338236],
         [0.235692519940618, -0.11821845141921619, 0.0033288239532084235], 'ALTCTL'),
        ([20.266946675973813, -9.866936133360213, -6.803089949521139],
         [-0.07800292639830267, 0.018076340299870073, -3.064152452194628], 'RTL'),
        ([20.170146892166233, -9.920067502593138, 0.0],
         [0.0, 0.0, 0.0], 'LAND'),
    ],
    "wind+gust+lag": [
        ([0.08756481943862528, 0.04379940656184205, -1.809879210651295],
         [0.040252689291187, -0.046622028399899464, 0.019265909430237847], 'LOITER'),
        ([1.1106276085924613, 0.23973836186645486, -1.9988708319041424],
         [-0.10234035973338872, 0.9204521474975634, -0.0005164879269866834], 'OFFBOARD'),
        ([1.114351504866841, 0.4458158120339762, -2.011725691061706],
         [0.3600653828547241, 1.2867737865704916, -0.15335831174267225], 'OFFBOARD'),
        ([6.069556811523755, -0.6315819790046007, -2.0929053282206636],
         [7.359932406396709, -4.380502288844865, -0.5764637205699962], 'RTL'),
        ([18.920097523988428, -9.009195168283876, -2.062933151751631],
         [0.1918276246878578, -0.05465176418545466, 0.005371277872176926], 'LOITER'),
        ([18.992700566667647, -9.026707101396884, -2.0611427111338236],
         [0.18601459320677072, -0.01606395999836724, 0.0033288239532084235], 'ALTCTL'),
        ([19.098730048959816, -9.051695672639253, -6.803089949521139],
         [-0.05149554255071251, -0.0012915218028445932, -3.064152452194628], 'RTL'),
        ([18.94522890371831, -9.10113241997659, 0.0],
         [0.03646486290807136, 0.007747192956965478, 0.0], 'LAND'),
    ],
}


@pytest.mark.parametrize("name, dist", [
    ("wind+lag", DisturbanceConfig(wind_ne_mps2=(0.2, 0.1), lag_s=0.05)),
    ("wind+gust+lag", DisturbanceConfig(wind_ne_mps2=(0.2, 0.1), gust_sigma_mps2=0.2,
                                        lag_s=0.05, seed=3)),
])
def test_flight_through_every_mode_law_matches_the_numpy_code(name, dist):
    got = _flight(dist)
    want = GOLDEN[name]
    assert [m for _, _, m in got] == [m for _, _, m in want]
    for (p, v, _), (pw, vw, _) in zip(got, want, strict=True):
        assert p == pytest.approx(pw, rel=0.0, abs=1e-9)
        assert v == pytest.approx(vw, rel=0.0, abs=1e-9)
