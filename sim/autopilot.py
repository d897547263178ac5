"""Flight controller: arming, modes, offboard rules, failsafes, takeoff, land, auto-disarm.

It turns the current mode and setpoint into a commanded acceleration for the vehicle and
announces events (as short sentences) through a callback. No I/O here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import persona as P
from .params import Params
from .tracking import Setpoint, brake, track
from .vehicle import VehicleModel

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3

LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

REST_SPEED_MPS = 0.02
LANDED_SPEED_MPS = 0.1
TAKEOFF_TOL_M = 0.1


class FlightController:
    """Mode state machine on top of the vehicle model."""

    def __init__(
        self,
        persona: P.Persona,
        params: Params,
        vehicle: VehicleModel,
        on_event: Callable[[str, int], None],
    ) -> None:
        self.persona = persona
        self.params = params
        self.vehicle = vehicle
        self._emit = on_event
        self.armed = False
        self.mode = persona.mode(persona.initial_mode)
        self.setpoint: Setpoint | None = None
        self.setpoint_t_s = -1.0e9
        self._hold: Setpoint | None = None
        self._braking = False
        self._takeoff_d_m = 0.0
        self._airborne_since_arm = not vehicle.on_ground
        self._landed_t_s: float | None = None
        self._sp_timed_out = False
        self.landed = vehicle.on_ground
        self.failsafes = 0

    # ----- queries
    @property
    def landed_state(self) -> int:
        if self.landed:
            return LANDED_ON_GROUND
        if self.mode.behaviour == P.TAKEOFF:
            return LANDED_TAKEOFF
        if self.mode.behaviour == P.LAND:
            return LANDED_LANDING
        return LANDED_IN_AIR

    def setpoint_live(self, t_s: float) -> bool:
        return t_s - self.setpoint_t_s <= self.params["COM_OF_LOSS_T"]

    # ----- commands (return MAV_RESULT)
    def arm(self, t_s: float, force: bool = False) -> int:
        if self.armed:
            return MAV_RESULT_ACCEPTED
        if self.mode.behaviour in (P.LAND, P.RTL) and not force:
            self._emit(f"arming denied in {self.mode.name}", 4)
            return MAV_RESULT_DENIED
        self.armed = True
        self._airborne_since_arm = not self.vehicle.on_ground
        self._landed_t_s = None
        self._emit("armed", 6)
        if self.mode.behaviour == P.HOLD:
            self._enter_hold()
        return MAV_RESULT_ACCEPTED

    def disarm(self, t_s: float, force: bool = False, reason: str = "") -> int:
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not self.landed and not force:
            self._emit("disarm denied: not landed", 4)
            return MAV_RESULT_DENIED
        self.armed = False
        self._emit("disarmed" + (f" ({reason})" if reason else ""), 6)
        return MAV_RESULT_ACCEPTED

    def set_mode(self, mode: P.Mode, t_s: float) -> int:
        if mode.behaviour == P.OFFBOARD and self.persona.offboard_needs_stream:
            if not self.armed or not self.setpoint_live(t_s):
                why = "not armed" if not self.armed else "no setpoint stream"
                self._emit(f"offboard rejected: {why}", 4)
                return MAV_RESULT_TEMPORARILY_REJECTED
        if mode.behaviour == P.TAKEOFF:
            return self.takeoff(t_s, self.params["MIS_TAKEOFF_ALT"])
        if mode.behaviour == P.LAND and self.landed and not self.armed:
            self._switch(mode)
            return MAV_RESULT_ACCEPTED
        self._switch(mode)
        if mode.behaviour == P.OFFBOARD:
            self._sp_timed_out = False
            if not self.persona.offboard_needs_stream and self.setpoint is None:
                self._enter_hold()
        return MAV_RESULT_ACCEPTED

    def takeoff(self, t_s: float, height_m: float) -> int:
        if not self.armed:
            self._emit("takeoff denied: not armed", 4)
            return MAV_RESULT_TEMPORARILY_REJECTED
        need = self.persona.takeoff_needs_mode
        if need is not None and self.mode.name != need:
            self._emit(f"takeoff denied: not in {need}", 4)
            return MAV_RESULT_DENIED
        self._takeoff_d_m = -abs(height_m)
        self._hold = Setpoint.hold(np.array([*self.vehicle.pos_ned_m[:2], self._takeoff_d_m]))
        self._braking = False
        if self.persona.takeoff_mode == self.persona.offboard_mode:
            self.setpoint = self._hold  # ArduPilot: a position target in GUIDED
            self.setpoint_t_s = t_s
        self._switch(self.persona.mode(self.persona.takeoff_mode))
        return MAV_RESULT_ACCEPTED

    def land(self, t_s: float) -> int:
        self._switch(self.persona.mode(self.persona.land_mode))
        return MAV_RESULT_ACCEPTED

    def on_setpoint(self, sp: Setpoint, t_s: float) -> bool:
        """Store a setpoint; PX4 takes it in any mode, ArduPilot only in GUIDED."""
        if self.persona.name == "ardupilot" and self.mode.behaviour != P.OFFBOARD:
            return False
        self.setpoint = sp
        self.setpoint_t_s = t_s
        self._sp_timed_out = False
        return True

    # ----- internals
    def _switch(self, mode: P.Mode) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        if mode.behaviour == P.HOLD:
            self._enter_hold()
        elif mode.behaviour == P.LAND:
            self._hold = Setpoint.hold(np.array([*self.vehicle.pos_ned_m[:2], 0.0]))
        self._emit(f"mode {mode.name}", 6)

    def _enter_hold(self) -> None:
        self._braking = True
        self._hold = None

    def _hold_accel(self, dt_s: float) -> np.ndarray:
        veh = self.vehicle
        if self._braking:
            if float(np.max(np.abs(veh.vel_ned_mps))) > REST_SPEED_MPS:
                return brake(veh.vel_ned_mps, veh.limits, dt_s)
            self._braking = False
            self._hold = Setpoint.hold(veh.pos_ned_m.copy())
        if self._hold is None:
            self._hold = Setpoint.hold(veh.pos_ned_m.copy())
        return track(self._hold, veh.pos_ned_m, veh.vel_ned_mps, veh.limits)

    def update(self, t_s: float, dt_s: float) -> np.ndarray:
        """Commanded acceleration for the next physics step; runs timers and failsafes."""
        veh = self.vehicle
        self._update_landed(t_s)
        if not self.armed:
            return np.zeros(3)
        b = self.mode.behaviour
        if b == P.OFFBOARD:
            return self._offboard_accel(t_s, dt_s)
        if b == P.TAKEOFF:
            if (
                abs(veh.pos_ned_m[2] - self._takeoff_d_m) < TAKEOFF_TOL_M
                and abs(veh.vel_ned_mps[2]) < 0.1
            ):
                self._emit("takeoff complete", 6)
                self._switch(self.persona.mode(self.persona.hold_mode))
                return self._hold_accel(dt_s)
            return track(self._hold, veh.pos_ned_m, veh.vel_ned_mps, veh.limits)
        if b == P.LAND:
            return self._land_accel()
        if b == P.RTL:
            home = np.array([0.0, 0.0, veh.pos_ned_m[2]])
            if (
                float(np.linalg.norm(veh.pos_ned_m[:2])) < 0.2
                and float(np.linalg.norm(veh.vel_ned_mps)) < 0.1
            ):
                self._switch(self.persona.mode(self.persona.land_mode))
                return self._land_accel()
            return track(Setpoint.hold(home), veh.pos_ned_m, veh.vel_ned_mps, veh.limits)
        return self._hold_accel(dt_s)

    def _offboard_accel(self, t_s: float, dt_s: float) -> np.ndarray:
        veh = self.vehicle
        age_s = t_s - self.setpoint_t_s
        if self.persona.setpoint_loss_failsafe and age_s > self.params["COM_OF_LOSS_T"]:
            self.failsafes += 1
            self._emit(f"failsafe: offboard setpoints lost for {age_s:.2f} s, braking to hold", 3)
            self._switch(self.persona.mode(self.persona.hold_mode))
            return self._hold_accel(dt_s)
        sp = self.setpoint
        if sp is None:
            return self._hold_accel(dt_s)
        if self.persona.velocity_target_timeout and not sp.has_position:
            if age_s > self.params["GUID_TIMEOUT"]:
                if not self._sp_timed_out:
                    self._sp_timed_out = True
                    self._emit("guided: velocity target timed out, stopping", 4)
                    self._enter_hold()
                return self._hold_accel(dt_s)
        return track(sp, veh.pos_ned_m, veh.vel_ned_mps, veh.limits)

    def _land_accel(self) -> np.ndarray:
        veh = self.vehicle
        if self._hold is None:
            self._hold = Setpoint.hold(np.array([*veh.pos_ned_m[:2], 0.0]))
        sp = Setpoint(
            self._hold.pos_ned_m,
            np.array([0.0, 0.0, self.params["MPC_LAND_SPEED"]]),
            np.zeros(3),
            np.array([True, True, False]),
            np.array([False, False, True]),
            np.zeros(3, bool),
        )
        return track(sp, veh.pos_ned_m, veh.vel_ned_mps, veh.limits)

    def _update_landed(self, t_s: float) -> None:
        veh = self.vehicle
        speed = float(np.linalg.norm(veh.vel_ned_mps))
        landed = veh.on_ground and speed < LANDED_SPEED_MPS
        if landed and not self.landed:
            self._landed_t_s = t_s
            if self._airborne_since_arm or self.mode.behaviour == P.LAND:
                self._emit("landed", 6)
        elif not landed and self.landed:
            self._landed_t_s = None
        if not veh.on_ground:
            self._airborne_since_arm = True
        self.landed = landed
        if self.armed and landed and self._landed_t_s is not None:
            if (self._airborne_since_arm or self.mode.behaviour == P.LAND) and (
                t_s - self._landed_t_s >= self.params["COM_DISARM_LAND"]
            ):
                self.disarm(t_s, reason="auto-disarm after landing")
                self._airborne_since_arm = False
