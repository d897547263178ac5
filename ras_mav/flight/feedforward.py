"""The acceleration feed-forward shaped for the autopilot's cascade, so that the vehicle
flies the plan's acceleration on time rather than one lag late.

PX4's velocity loop subtracts vel_d times the measured acceleration (MPC_XY_VEL_D_ACC on
the derivative of the velocity) and the airframe answers the commanded acceleration through
its attitude response (tau = 1 / MC_ROLL_P) and the actuator lag: a plain feed-forward
a_ref arrives scaled by 1 / (1 + vel_d) and late by about att_tau_s + lag_s, which on the
PX4-like SITL costs 0.2 m of tracking error on the paper's plans (docs/robust-flight.md
§3). The stream therefore sends a_ff(t) = vel_d a_ref(t) + a_ref(t + lead_s), lead_s =
att_tau_s + lag_s (the delay of two first-order lags in series): the D term gets back the
acceleration it takes, and the advanced part arrives at t. Positions and velocities are
untouched (they are the reference the autopilot and the verdict track). Pure.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ras_mav.robust import Loop
from ras_mav.setpoints import SetpointStream


def shaped(stream: SetpointStream, loop: Loop | None) -> SetpointStream:
    """`stream` with its horizontal acceleration feed-forward shaped for `loop` (as it is
    when the loop is not shaped or None). Setpoints hold their acceleration until the next
    one (ZOH); beyond the last, the last holds."""
    if loop is None or not loop.shaped or not len(stream):
        return stream
    t, a = stream.t_s, stream.acc_ned_mps2
    k = np.clip(np.searchsorted(t, t + loop.lead_s, side="right") - 1, 0, len(t) - 1)
    out = a.copy()
    out[:, :2] = loop.autopilot.vel_d * a[:, :2] + a[k, :2]
    return replace(stream, acc_ned_mps2=out)
