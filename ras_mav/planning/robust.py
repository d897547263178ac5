"""What the declared air asks of planning and flight: clearance margin, acceleration
headroom, the closed loop they were derived for (docs/robust-flight.md §4).

`budget_for(mission)` is the one place that turns `[flight.air]` into numbers; with
`[flight] robust = false` it returns today's open-loop budget (the mission's own avoid
margin and the fixed `[flight] headroom`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from ras_mav.flight.follower import FollowerGains
from ras_mav.robust import (
    PX4_DEFAULT,
    SITL_IDEAL,
    Air,
    AutopilotGains,
    GroundCorrection,
    Headroom,
    Loop,
    Margin,
    headroom_for,
    loop_for,
    margin_for,
)

if TYPE_CHECKING:
    from ras_mav.mission import Mission

# The PX4 cascade's authority is its tilt limit, far above u_max: u_max binds what ras-mav
# commands (docs/robust-flight.md §4). Its attitude response: 1 / MC_ROLL_P with PX4's
# default 6.5 (v1.14-v1.16, the SITL's); a PX4 vehicle's own parameters replace both
# (flight/setup.py autopilot_gains).
PX4_CASCADE = replace(PX4_DEFAULT, att_tau_s=1.0 / 6.5, limits_command=False)
AUTOPILOT_GAINS: dict[str, AutopilotGains] = {"ideal": SITL_IDEAL, "px4": PX4_CASCADE}


def ground_correction() -> GroundCorrection:
    """The executive's path-following PI (flight/follower.py FollowerGains) as the model's."""
    g = FollowerGains()
    return GroundCorrection(g.kp, g.ki_per_s, g.max_m, g.acc_p_per_s2, g.acc_d_per_s)


@dataclass(frozen=True)
class Budget:
    """margin_field: clearance the planner keeps (field units); headroom: the share of the
    vehicle's acceleration limit the compiled stream may use; feasible: False when the air
    leaves no acceleration to plan with (then `why` says so)."""

    robust: bool
    margin_field: float
    margin_m: float
    headroom: float
    air: Air
    loop: Loop | None = None
    margin: Margin | None = None
    head: Headroom | None = None

    @property
    def feasible(self) -> bool:
        return self.head is None or self.head.feasible

    @property
    def why(self) -> str:
        return "" if self.head is None or self.head.feasible else (
            f"the declared {self.air.describe()} leaves no acceleration to plan with "
            f"({self.head.describe()})")

    def lines(self) -> list[str]:
        """What `ras-mav plan` prints about the budget it used."""
        if not self.robust:
            return [f"robust flight off: margin {self.margin_field:g} field units, headroom "
                    f"{self.headroom:.0%} of the vehicle's acceleration"]
        assert self.loop is not None and self.margin is not None and self.head is not None
        return [f"{self.air.describe()}, {self.loop.describe()}", self.margin.describe(),
                self.head.describe()]


def budget_for(mission: Mission, u_max_mps2: float | None = None,
               gains: AutopilotGains | None = None) -> Budget:
    """The budget for `mission` on a vehicle whose acceleration limit is u_max_mps2 (default:
    the mission's u_max in metres) and whose position loop has these gains (default: the
    mission's `[flight] autopilot`); robust flight shapes the feed-forward for that loop."""
    f, problem = mission.flight, mission.problem
    if not f.robust:
        return Budget(False, problem.margin, problem.margin * mission.frame.m_per_unit,
                      f.headroom, f.air)
    u_max = u_max_mps2 or problem.dynamics.u_max * mission.frame.m_per_unit
    loop = loop_for(f.air, gains or AUTOPILOT_GAINS[f.autopilot], ground_correction(),
                    shaped=True)
    head = headroom_for(f.air, loop, u_max)
    margin = margin_for(f.air, loop, mission.frame, u_max)
    field = max(problem.margin, margin.margin_field)
    return Budget(True, field, field * mission.frame.m_per_unit, head.fraction, f.air, loop,
                  margin, head)
