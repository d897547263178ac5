"""Offboard-loss failsafe: PX4's COM_OBL_RC_ACT numbering and its fall-back without RC.

PX4 (commander/failsafe/failsafe.cpp ``fromOffboardLossActParam``): 0 Position, 1 Altitude,
2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm (default 0). The first three
are manual modes: without a valid RC they cannot run, and ``Failsafe::checkModeFallback``
ends with "if the intended mode cannot run: RTL", so with RC absent they become Return
(framework.cpp ``getSelectedAction`` then keeps RTL as the worst active action).
"""

from __future__ import annotations

from dataclasses import dataclass

POSITION, ALTITUDE, STABILIZED, RETURN, LAND, HOLD, TERMINATE, DISARM = range(8)
NAMES = ("Position", "Altitude", "Stabilized", "Return", "Land", "Hold", "Terminate", "Disarm")
MANUAL = (POSITION, ALTITUDE, STABILIZED)

# what each action flies, as a PX4 mode name of this SITL's persona (None: no mode)
PX4_MODE = {
    POSITION: "POSCTL",
    ALTITUDE: "ALTCTL",
    STABILIZED: "STABILIZED",
    RETURN: "RTL",
    LAND: "LAND",
    HOLD: "LOITER",
    TERMINATE: None,
    DISARM: None,
}


@dataclass(frozen=True)
class LossAction:
    action: int  # the action taken (after the fall-back)
    mode: str | None  # mode entered, None for Terminate / Disarm
    text: str  # the STATUSTEXT sentence


def offboard_loss_action(com_obl_rc_act: float, rc_present: bool) -> LossAction:
    """The action PX4 takes when the offboard stream is lost, with or without RC."""
    asked = int(com_obl_rc_act)
    if not 0 <= asked <= DISARM:
        asked = POSITION  # PX4's switch: default -> Position_mode
    action = asked
    why = ""
    if asked in MANUAL and not rc_present:
        action = RETURN
        why = f" ({NAMES[asked]} needs RC)"
    return LossAction(action, PX4_MODE[action], f"switching to {NAMES[action]}{why}")
