"""The double integrator against the paper's A and B."""

import numpy as np

from ras_mav.model import DoubleIntegrator


def test_matrices_are_the_papers():
    tau = 0.1
    d = DoubleIntegrator(tau_s=tau)
    a = np.array([[1, tau, 0, 0], [0, 1, 0, 0], [0, 0, 1, tau], [0, 0, 0, 1]])
    b = np.array([[0.5 * tau**2, 0], [tau, 0], [0, 0.5 * tau**2], [0, tau]])
    assert np.array_equal(d.A, a)
    assert np.array_equal(d.B, b)


def test_zoh_is_exact_for_constant_input():
    """Ten steps of tau under constant u equal the continuous-time solution at 10 tau."""
    d = DoubleIntegrator(tau_s=0.05)
    x0 = np.array([0.3, -0.2, 1.0, 0.4])
    u = np.array([0.7, -0.9])
    states = d.rollout(x0, np.tile(u, (10, 1)))
    t = 0.5
    expect = [x0[0] + x0[1] * t + 0.5 * u[0] * t**2, x0[1] + u[0] * t,
              x0[2] + x0[3] * t + 0.5 * u[1] * t**2, x0[3] + u[1] * t]
    assert np.allclose(states[-1], expect, atol=1e-12)
    assert np.allclose(states[1], d.step(x0, u))


def test_brake_inputs_reach_rest_within_bounds():
    d = DoubleIntegrator()
    for v in ([0.1, -0.05], [1.0, -0.3], [0.0, 0.0], [-0.97, 0.97]):
        u = d.brake_inputs(np.array(v))
        s = d.rollout(np.array([2.0, v[0], 2.0, v[1]]), u)
        assert np.max(np.abs(s[-1, [1, 3]])) <= 1e-12
        assert np.all(np.abs(u) <= d.u_max + 1e-12)
        assert len(u) == int(np.ceil(max(abs(v[0]), abs(v[1])) / 0.1 - 1e-9))
