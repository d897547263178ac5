"""Preflight's vehicle setup: the home height, and the limits (and on PX4 the parameters)
the flight is compiled and flown with."""

from __future__ import annotations

from dataclasses import replace

from ras_mav.flight import preflight
from ras_mav.flight.topics import FlightTopics
from ras_mav.flight.vehicle import Vehicle
from ras_mav.flight.watchdog import Abort
from ras_mav.link import _protocol as protocol
from ras_mav.link.params import Params
from ras_mav.link.transport import Link
from ras_mav.mission import Mission
from ras_mav.planning.robust import PX4_CASCADE, Budget, budget_for, ground_correction
from ras_mav.record import schemas
from ras_mav.robust import AutopilotGains, closed_loop, loop_for
from ras_mav.setpoints import VehicleLimits

DEFAULT_LIMITS = VehicleLimits(1.0, 1.0)  # when the vehicle does not report its own
# HOME_POSITION requests before heights fall back to local z = 0 (measured: under 20 % loss
# a lost HOME_POSITION left PX4's takeoff height NaN, so the vehicle climbed to its own
# MIS_TAKEOFF_ALT and the ground waited for another height until its 40 s watch ran out)
HOME_TRIES = 3


def use_home(v: Vehicle, topics: FlightTopics) -> None:
    """HOME_POSITION is the reference for heights (PX4's home z is the ground under the
    take-off spot; it is not always 0); the horizontal frame stays the vehicle's local
    NED, as the mission's [frame] origin_ned_m says."""
    tel = v.tel
    for _ in range(HOME_TRIES):  # the answer is a message like any other: it can be lost
        v.action.request_home_position()
        if tel.wait(lambda t: t.home_ned_m is not None, tel.clock.wall_s(2.0)):
            break
    else:
        topics.say("preflight: no HOME_POSITION: heights are taken from local z = 0",
                   schemas.WARNING)
        return
    d = tel.use_home_height()
    home = tel.home_ned_m
    assert home is not None
    topics.say(f"home at local NED ({home[0]:.2f}, {home[1]:.2f}, {d:.2f}) m: "
               "heights are from home; Return flies there")


def limits_and_params(link: Link, v: Vehicle, m: Mission, guard: preflight.ParamGuard,
                      failsafe_hold: bool, topics: FlightTopics) -> tuple[VehicleLimits, float]:
    """The per-axis limits to compile for and the takeoff height; on PX4 also the takeoff
    floor and the stream-loss failsafe (flight/preflight.py)."""
    ident = v.tel.identity
    if ident is None or ident.autopilot != protocol.MAV_AUTOPILOT_PX4:
        return v.limits() or DEFAULT_LIMITS, m.frame.alt_m
    params = Params(link, ident.sysid, ident.compid)
    guard.params = params
    dyn, unit = m.problem.dynamics, m.frame.m_per_unit
    envelope = VehicleLimits(dyn.u_max * unit, dyn.v_max * unit)
    limits = preflight.offboard_limits(params, envelope, topics) or DEFAULT_LIMITS
    takeoff_alt_m = preflight.takeoff_height(params, m.frame.alt_m, guard, topics)
    preflight.stream_loss_failsafe(params, failsafe_hold, guard, topics)
    return limits, takeoff_alt_m


def autopilot_gains(link: Link, v: Vehicle, m: Mission,
                    topics: FlightTopics) -> AutopilotGains | None:
    """A PX4 vehicle's own position-loop gains (its parameters; PX4's defaults for any it
    does not answer), which the robust budget and the feed-forward shaping are derived
    for; None for another autopilot or a non-robust flight (the mission's `[flight]
    autopilot` model then)."""
    ident = v.tel.identity
    if not m.flight.robust or ident is None or ident.autopilot != protocol.MAV_AUTOPILOT_PX4:
        return None
    params = Params(link, ident.sysid, ident.compid, timeout_s=0.5, tries=1)
    d = PX4_CASCADE
    answered = [True]

    def read(name: str, default: float) -> float:
        """The parameter, or the default (and no more asking) when the vehicle is silent."""
        got = params.read(name) if answered[0] else None
        answered[0] = got is not None
        return float(got.value) if got is not None and got.value > 0.0 else default

    gains = replace(d, pos_p_per_s=read("MPC_XY_P", d.pos_p_per_s),
                    vel_p_per_s=read("MPC_XY_VEL_P_ACC", d.vel_p_per_s),
                    vel_i_per_s2=read("MPC_XY_VEL_I_ACC", d.vel_i_per_s2),
                    vel_d=read("MPC_XY_VEL_D_ACC", d.vel_d),
                    att_tau_s=1.0 / read("MC_ROLL_P", 1.0 / d.att_tau_s))
    line = (f"autopilot loop: MPC_XY_P {gains.pos_p_per_s:g}, MPC_XY_VEL_P/I/D_ACC "
            f"{gains.vel_p_per_s:g}/{gains.vel_i_per_s2:g}/{gains.vel_d:g}, attitude tau "
            f"{gains.att_tau_s:.3f} s")
    if not closed_loop(loop_for(m.flight.air, gains, ground_correction(), shaped=True)).stable:
        topics.say(f"{line}: unstable in ras-mav's model of the loop; planning with PX4's "
                   "defaults instead", schemas.WARNING)
        return d
    topics.say(line)
    return gains


def flight_budget(link: Link, v: Vehicle, m: Mission, limits: VehicleLimits,
                  topics: FlightTopics) -> tuple[Budget, Mission]:
    """The declared air's budget for this vehicle's limits and loop (said on /log), and the
    mission with the budget's headroom; Abort when the air leaves nothing to plan with."""
    budget = budget_for(m, limits.accel_max_mps2, autopilot_gains(link, v, m, topics))
    if not budget.feasible:
        raise Abort(f"preflight: cannot hold the spec: {budget.why}")
    for line in budget.lines():
        topics.say(line)
    return budget, replace(m, flight=replace(m.flight, headroom=budget.headroom))
