"""Flight controller: arming, modes, offboard rules, failsafes, takeoff, land, auto-disarm.

It turns the current mode and setpoint into a commanded acceleration for the vehicle and
announces events (as short sentences) through a callback. No I/O here. The tracking law is
the vehicle's controller (``--vehicle ideal``: tracking.IdealController; ``--vehicle px4``:
px4_control.Px4PositionController).

PX4 answers (commander): a refused arm or mode switch is ``MAV_RESULT_TEMPORARILY_REJECTED``
with a STATUSTEXT naming the reason; arming is refused in modes with
``mode_req_prevent_arming`` (RTL, LAND: ModeUtil/mode_requirements.cpp) and in OFFBOARD
without a live stream; OFFBOARD may be entered disarmed when the stream is live
(HealthAndArmingChecks offboardCheck.cpp: a setpoint within COM_OF_LOSS_T).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from . import persona as P
from .failsafe import offboard_loss_action
from .params import Params
from .tracking import Setpoint
from .vehicle import VehicleModel

MAV_RESULT_ACCEPTED = mav2.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = mav2.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = mav2.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = mav2.MAV_RESULT_UNSUPPORTED

LANDED_ON_GROUND = mav2.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR = mav2.MAV_LANDED_STATE_IN_AIR
LANDED_TAKEOFF = mav2.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING = mav2.MAV_LANDED_STATE_LANDING

GRAVITY_MPS2 = 9.80665
REST_SPEED_MPS = 0.02
LANDED_SPEED_MPS = 0.1
TAKEOFF_TOL_M = 0.1
RTL_TOL_M = 0.2
NO_ARMING = (P.LAND, P.RTL)  # PX4 mode_req_prevent_arming


class Controller(Protocol):
    def reset(self) -> None: ...

    def track(
        self, sp: Setpoint, veh: VehicleModel, dt_s: float, auto: bool = False
    ) -> np.ndarray: ...

    def brake(self, veh: VehicleModel, dt_s: float) -> np.ndarray: ...


class FlightController:
    """Mode state machine on top of the vehicle model."""

    def __init__(
        self,
        persona: P.Persona,
        params: Params,
        vehicle: VehicleModel,
        on_event: Callable[[str, int], None],
        controller: Controller,
        rc_present: bool = False,
    ) -> None:
        self.persona = persona
        self.params = params
        self.vehicle = vehicle
        self.ctl = controller
        self.rc_present = rc_present
        self._emit = on_event
        self.armed = False
        self.mode = persona.mode(persona.initial_mode)
        self.setpoint: Setpoint | None = None
        self.setpoint_t_s = -1.0e9
        self._hold: Setpoint | None = None
        self._braking = False
        self._takeoff_d_m = 0.0
        self._rtl_d_m = 0.0
        self._airborne_since_arm = not vehicle.on_ground
        self._landed_t_s: float | None = None
        self._sp_timed_out = False
        self.landed = vehicle.on_ground
        self.failsafes = 0
        self.falling = False  # motors stopped in the air (Terminate / Disarm failsafe)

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

    def announce(self, text: str, severity: int) -> None:
        """An event for the log and a STATUSTEXT (used by the commander too)."""
        self._emit(text, severity)

    def _refuse(self, text: str) -> int:
        self._emit(text, mav2.MAV_SEVERITY_WARNING)
        return MAV_RESULT_TEMPORARILY_REJECTED

    # ----- commands (return MAV_RESULT)
    def arm(self, t_s: float, force: bool = False) -> int:
        if self.armed:
            return MAV_RESULT_ACCEPTED
        if not force:
            if self.mode.behaviour in NO_ARMING:
                return self._refuse(f"Arming denied: {self.mode.name} not suitable, use Hold")
            if (
                self.mode.behaviour == P.OFFBOARD
                and self.persona.offboard_needs_stream
                and not self.setpoint_live(t_s)
            ):
                return self._refuse("Arming denied: no offboard setpoint stream")
        self.armed = True
        self._airborne_since_arm = not self.vehicle.on_ground
        self._landed_t_s = None
        self.ctl.reset()
        self._emit("armed", mav2.MAV_SEVERITY_INFO)
        if self.mode.behaviour == P.HOLD:
            self._enter_hold()
        return MAV_RESULT_ACCEPTED

    def disarm(self, t_s: float, force: bool = False, reason: str = "") -> int:
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not self.landed and not force:
            return self._refuse("Disarming denied: not landed")
        self.armed = False
        self._emit("disarmed" + (f" ({reason})" if reason else ""), mav2.MAV_SEVERITY_INFO)
        return MAV_RESULT_ACCEPTED

    def set_mode(self, mode: P.Mode, t_s: float) -> int:
        if mode.behaviour == P.OFFBOARD and self.persona.offboard_needs_stream:
            if not self.setpoint_live(t_s):
                return self._refuse("offboard rejected: no setpoint stream")
        if mode.behaviour == P.TAKEOFF:
            return self.takeoff(t_s, self.params["MIS_TAKEOFF_ALT"])
        self._switch(mode)
        if mode.behaviour == P.OFFBOARD:
            self._sp_timed_out = False
            if not self.persona.offboard_needs_stream and self.setpoint is None:
                self._enter_hold()
        return MAV_RESULT_ACCEPTED

    def takeoff(self, t_s: float, height_m: float) -> int:
        if not self.armed:
            return self._refuse("takeoff denied: not armed")
        need = self.persona.takeoff_needs_mode
        if need is not None and self.mode.name != need:
            self._emit(f"takeoff denied: not in {need}", mav2.MAV_SEVERITY_WARNING)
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
        pos = self.vehicle.pos_ned_m
        if mode.behaviour == P.HOLD:
            self._enter_hold()
        elif mode.behaviour == P.LAND:
            self._hold = Setpoint.hold(np.array([*pos[:2], 0.0]))
        elif mode.behaviour == P.RTL:
            # PX4 rtl: climb to RTL_RETURN_ALT first (never descend), then fly home and land
            self._rtl_d_m = min(float(pos[2]), -self.params["RTL_RETURN_ALT"])
        elif mode.behaviour == P.ALTCTL:
            self._hold = Setpoint.hold(pos.copy())
        self._emit(f"mode {mode.name}", mav2.MAV_SEVERITY_INFO)

    def _enter_hold(self) -> None:
        self._braking = True
        self._hold = None

    def _track(self, sp: Setpoint, dt_s: float, auto: bool = True) -> np.ndarray:
        return self.ctl.track(sp, self.vehicle, dt_s, auto)

    def _hold_accel(self, dt_s: float) -> np.ndarray:
        veh = self.vehicle
        if self._braking:
            if float(np.max(np.abs(veh.vel_ned_mps))) > REST_SPEED_MPS:
                return self.ctl.brake(veh, dt_s)
            self._braking = False
            self._hold = Setpoint.hold(veh.pos_ned_m.copy())
        if self._hold is None:
            self._hold = Setpoint.hold(veh.pos_ned_m.copy())
        return self._track(self._hold, dt_s)

    def update(self, t_s: float, dt_s: float) -> np.ndarray:
        """Commanded acceleration for the next physics step; runs timers and failsafes."""
        veh = self.vehicle
        self._update_landed(t_s)
        if not self.armed:
            self.falling = self.falling and not veh.on_ground
            return np.array([0.0, 0.0, GRAVITY_MPS2]) if self.falling else np.zeros(3)
        b = self.mode.behaviour
        if b == P.OFFBOARD:
            return self._offboard_accel(t_s, dt_s)
        if b == P.TAKEOFF:
            if (
                abs(veh.pos_ned_m[2] - self._takeoff_d_m) < TAKEOFF_TOL_M
                and abs(veh.vel_ned_mps[2]) < 0.1
            ):
                self._emit("takeoff complete", mav2.MAV_SEVERITY_INFO)
                self._switch(self.persona.mode(self.persona.hold_mode))
                return self._hold_accel(dt_s)
            assert self._hold is not None
            return self._track(self._hold, dt_s)
        if b == P.LAND:
            return self._land_accel(dt_s)
        if b == P.RTL:
            return self._rtl_accel(dt_s)
        if b == P.ALTCTL and self._hold is not None:
            z = np.zeros(3)
            axes = np.array([False, False, True])
            sp = Setpoint(self._hold.pos_ned_m, z, z, axes, np.zeros(3, bool), np.zeros(3, bool))
            return self._track(sp, dt_s)
        if b == P.STAB:
            return np.zeros(3)
        return self._hold_accel(dt_s)

    def _rtl_accel(self, dt_s: float) -> np.ndarray:
        veh = self.vehicle
        if veh.pos_ned_m[2] > self._rtl_d_m + RTL_TOL_M:  # still climbing: hold north/east
            xy = veh.pos_ned_m[:2] if self._hold is None else self._hold.pos_ned_m[:2]
            self._hold = Setpoint.hold(np.array([*xy, self._rtl_d_m]))
            return self._track(self._hold, dt_s)
        if (
            float(np.linalg.norm(veh.pos_ned_m[:2])) < RTL_TOL_M
            and float(np.linalg.norm(veh.vel_ned_mps)) < 0.1
        ):
            self._switch(self.persona.mode(self.persona.land_mode))
            return self._land_accel(dt_s)
        return self._track(Setpoint.hold(np.array([0.0, 0.0, self._rtl_d_m])), dt_s)

    def _offboard_accel(self, t_s: float, dt_s: float) -> np.ndarray:
        veh = self.vehicle
        age_s = t_s - self.setpoint_t_s
        if self.persona.setpoint_loss_failsafe and age_s > self.params["COM_OF_LOSS_T"]:
            return self._offboard_lost(t_s, age_s, dt_s)
        sp = self.setpoint
        if sp is None:
            return self._hold_accel(dt_s)
        if self.persona.velocity_target_timeout and not sp.has_position:
            if age_s > self.params["GUID_TIMEOUT"]:
                if not self._sp_timed_out:
                    self._sp_timed_out = True
                    self._emit(
                        "guided: velocity target timed out, stopping", mav2.MAV_SEVERITY_WARNING
                    )
                    self._enter_hold()
                return self._hold_accel(dt_s)
        return self.ctl.track(sp, veh, dt_s, False)

    def _offboard_lost(self, t_s: float, age_s: float, dt_s: float) -> np.ndarray:
        """PX4's offboard-loss failsafe by COM_OBL_RC_ACT (see failsafe.py)."""
        self.failsafes += 1
        act = offboard_loss_action(self.params["COM_OBL_RC_ACT"], self.rc_present)
        self._emit(
            f"failsafe: offboard setpoints lost for {age_s:.2f} s, {act.text}",
            mav2.MAV_SEVERITY_CRITICAL,
        )
        if act.mode is None:  # Terminate / Disarm: motors off in the air
            self.disarm(t_s, force=True, reason=f"failsafe {act.text.split()[-1].lower()}")
            self.falling = not self.vehicle.on_ground
            return self.update(t_s, dt_s)
        self._switch(self.persona.mode(act.mode))
        return self.update(t_s, dt_s)

    def _land_accel(self, dt_s: float) -> np.ndarray:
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
        return self._track(sp, dt_s)

    def _update_landed(self, t_s: float) -> None:
        veh = self.vehicle
        speed = float(np.linalg.norm(veh.vel_ned_mps))
        landed = veh.on_ground and speed < LANDED_SPEED_MPS
        if landed and not self.landed:
            self._landed_t_s = t_s
            if self._airborne_since_arm or self.mode.behaviour == P.LAND:
                self._emit("landed", mav2.MAV_SEVERITY_INFO)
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
