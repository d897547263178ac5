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

from pymavlink.dialects.v20 import ardupilotmega as mav2

from . import persona as P
from .failsafe import offboard_loss_action
from .modes import AutoModes, Controller
from .params import Params
from .tracking import Setpoint
from .vec import ZERO3, Vec3, norm_lt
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
LANDED_SPEED_MPS = 0.1
NO_ARMING = (P.LAND, P.RTL)  # PX4 mode_req_prevent_arming
FALL3: Vec3 = (0.0, 0.0, GRAVITY_MPS2)


class FlightController:
    """Mode state machine on top of the vehicle model."""

    def __init__(self, persona: P.Persona, params: Params, vehicle: VehicleModel,
                 on_event: Callable[[str, int], None], controller: Controller,
                 rc_present: bool = False) -> None:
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
        self.auto = AutoModes(vehicle, params, controller)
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
            self.auto.start_hold()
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
                self.auto.start_hold()
        return MAV_RESULT_ACCEPTED

    def takeoff(self, t_s: float, height_m: float) -> int:
        if not self.armed:
            return self._refuse("takeoff denied: not armed")
        need = self.persona.takeoff_needs_mode
        if need is not None and self.mode.name != need:
            self._emit(f"takeoff denied: not in {need}", mav2.MAV_SEVERITY_WARNING)
            return MAV_RESULT_DENIED
        if self.mode.behaviour == P.TAKEOFF:  # a resend (its ACK lost) during the climb:
            return MAV_RESULT_ACCEPTED  # idempotent, as MAVLink asks (sim/README.md)
        target = self.auto.start_takeoff(height_m)
        if self.persona.takeoff_mode == self.persona.offboard_mode:
            self.setpoint = target  # ArduPilot: a position target in GUIDED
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
        self.auto.enter(mode.behaviour)
        self._emit(f"mode {mode.name}", mav2.MAV_SEVERITY_INFO)

    def update(self, t_s: float, dt_s: float) -> Vec3:
        """Commanded acceleration for the next physics step; runs timers and failsafes."""
        veh = self.vehicle
        self._update_landed(t_s)
        if not self.armed:
            self.falling = self.falling and not veh.on_ground
            return FALL3 if self.falling else ZERO3
        b = self.mode.behaviour
        auto = self.auto
        if b == P.OFFBOARD:
            return self._offboard_accel(t_s, dt_s)
        if b == P.TAKEOFF:
            if not auto.takeoff_done():
                return auto.takeoff_accel(dt_s)
            self._emit("takeoff complete", mav2.MAV_SEVERITY_INFO)
            self._switch(self.persona.mode(self.persona.hold_mode))
        elif b == P.RTL:
            if not auto.rtl_home():
                return auto.rtl_accel(dt_s)
            self._switch(self.persona.mode(self.persona.land_mode))
        b = self.mode.behaviour
        if b == P.LAND:
            return auto.land_accel(dt_s)
        if b == P.ALTCTL:
            return auto.altctl_accel(dt_s)
        if b == P.STAB:
            return ZERO3
        return auto.hold_accel(dt_s)

    def _offboard_accel(self, t_s: float, dt_s: float) -> Vec3:
        veh = self.vehicle
        age_s = t_s - self.setpoint_t_s
        if self.persona.setpoint_loss_failsafe and age_s > self.params["COM_OF_LOSS_T"]:
            return self._offboard_lost(t_s, age_s, dt_s)
        sp = self.setpoint
        if sp is None:
            return self.auto.hold_accel(dt_s)
        if self.persona.velocity_target_timeout and not sp.has_position:
            if age_s > self.params["GUID_TIMEOUT"]:
                if not self._sp_timed_out:
                    self._sp_timed_out = True
                    self._emit(
                        "guided: velocity target timed out, stopping", mav2.MAV_SEVERITY_WARNING
                    )
                    self.auto.start_hold()
                return self.auto.hold_accel(dt_s)
        return self.ctl.accel(sp, veh, dt_s, False)

    def _offboard_lost(self, t_s: float, age_s: float, dt_s: float) -> Vec3:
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

    def _update_landed(self, t_s: float) -> None:
        veh = self.vehicle
        on_ground = veh.on_ground
        landed = on_ground and norm_lt(LANDED_SPEED_MPS, *veh.vel3)
        if landed and not self.landed:
            self._landed_t_s = t_s
            if self._airborne_since_arm or self.mode.behaviour == P.LAND:
                self._emit("landed", mav2.MAV_SEVERITY_INFO)
        elif not landed and self.landed:
            self._landed_t_s = None
        if not on_ground:
            self._airborne_since_arm = True
        self.landed = landed
        if self.armed and landed and self._landed_t_s is not None:
            if (self._airborne_since_arm or self.mode.behaviour == P.LAND) and (
                t_s - self._landed_t_s >= self.params["COM_DISARM_LAND"]
            ):
                self.disarm(t_s, reason="auto-disarm after landing")
                self._airborne_since_arm = False
