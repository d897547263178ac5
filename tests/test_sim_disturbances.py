"""Seeded disturbances: reproducible, off by default, and they act where they should."""

import numpy as np

from sim.disturbances import DisturbanceConfig, Disturbances
from sim.testing import command, recv, sitl_with_gcs

DT = 1.0 / 250.0


def _series(cfg, n=500):
    d = Disturbances(cfg)
    acc = [d.accel_mps2(DT) for _ in range(n)]
    meas = [d.measure(np.zeros(3), np.zeros(3))[0] for _ in range(n)]
    return np.array(acc), np.array(meas)


def test_off_by_default():
    d = Disturbances(DisturbanceConfig())
    assert d.accel_mps2(DT) is None
    p, v = d.measure(np.ones(3), np.ones(3))
    assert np.all(p == 1.0) and np.all(v == 1.0)
    cmd = np.array([1.0, 0.0, 0.0])
    assert np.all(d.lagged(cmd, DT) == cmd)


def test_same_seed_same_disturbance_other_seed_differs():
    cfg = DisturbanceConfig(wind_ne_mps2=(0.2, -0.1), gust_sigma_mps2=0.3, noise_pos_m=0.05, seed=7)
    a1, m1 = _series(cfg)
    a2, m2 = _series(cfg)
    a3, _ = _series(DisturbanceConfig(wind_ne_mps2=(0.2, -0.1), gust_sigma_mps2=0.3, seed=8))
    assert np.array_equal(a1, a2) and np.array_equal(m1, m2)
    assert not np.array_equal(a1, a3)


def test_gust_statistics_match_config():
    cfg = DisturbanceConfig(gust_sigma_mps2=0.5, gust_tau_s=0.5, seed=3)
    acc, _ = _series(cfg, n=250 * 200)
    assert np.all(acc[:, 2] == 0.0)
    assert 0.4 < float(np.std(acc[:, 0])) < 0.6


def test_actuator_lag_is_first_order():
    d = Disturbances(DisturbanceConfig(lag_s=0.1))
    cmd = np.array([1.0, 0.0, 0.0])
    out = [d.lagged(cmd, DT)[0] for _ in range(25)]  # 0.1 s = one time constant
    assert abs(out[-1] - (1.0 - np.exp(-1.0))) < 1e-9


def test_wind_pushes_and_hold_fights_back_noise_only_in_telemetry():
    cfg = {"disturbances": DisturbanceConfig(wind_ne_mps2=(0.3, 0.0), noise_pos_m=0.2, seed=1)}
    with sitl_with_gcs(speed=4.0, start_ned_m=(0.0, 0.0, -5.0), **cfg) as (srv, link):
        assert command(link, 400, 1).result == 0
        assert srv.wait_for(lambda s: s.t_s > 6.0, 5.0)
        truth = srv.truth()
        # P-P hold under a constant push settles at a small offset downwind
        assert 0.01 < truth.pos_ned_m[0] < 0.3 and abs(truth.pos_ned_m[1]) < 1e-9
        xs = [recv(link, "LOCAL_POSITION_NED", 2).x for _ in range(30)]
        assert float(np.std(xs)) > 0.1  # reported position is noisy, truth is not
