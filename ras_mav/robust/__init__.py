"""Robust flight's pure-computation core: declared air, the closed-loop model, the
tracking-error tube (clearance margin, acceleration headroom) and the stay certificate.

No I/O here: the mission loader calls `parse_air`, planning and flight call the rest.
"""

from ras_mav.robust.air import AIR_LEVELS, DEFAULT_AIR_LEVEL, Air, air_level, parse_air
from ras_mav.robust.closed_loop import (
    GROUND_CORRECTION,
    NO_GROUND_CORRECTION,
    PX4_DEFAULT,
    SITL_IDEAL,
    AutopilotGains,
    GroundCorrection,
    Loop,
    StateSpace,
    closed_loop,
    loop_for,
)
from ras_mav.robust.stay_certificate import (
    StayCertificate,
    certify_stay,
    room_in_box,
    settle_margin_default,
)
from ras_mav.robust.tube import (
    K_SIGMA,
    K_SIGMA_HEADROOM,
    Headroom,
    Margin,
    Tube,
    headroom_for,
    margin_for,
    plan_error_m,
    tube_for,
)

__all__ = [
    "AIR_LEVELS", "DEFAULT_AIR_LEVEL", "GROUND_CORRECTION", "K_SIGMA", "K_SIGMA_HEADROOM",
    "NO_GROUND_CORRECTION",
    "PX4_DEFAULT", "SITL_IDEAL", "Air", "AutopilotGains", "GroundCorrection", "Headroom", "Loop",
    "Margin", "StateSpace", "StayCertificate", "Tube", "air_level", "certify_stay",
    "closed_loop", "headroom_for", "loop_for", "margin_for", "parse_air", "plan_error_m",
    "room_in_box", "settle_margin_default", "tube_for",
]
