"""Reading the vehicle's parameters one by one (PARAM_REQUEST_READ -> PARAM_VALUE), and its
horizontal limits from them, for Telemetry."""

from __future__ import annotations

from ras_mav.link import _protocol as protocol
from ras_mav.link.lock import Identity
from ras_mav.link.transport import Link


def param_id(raw: object) -> str:
    """A PARAM_VALUE's param_id as text (NUL padding removed)."""
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")


def read_param(link: Link, ident: Identity, name: str, timeout_s: float) -> float | None:
    """The parameter's value (asked twice, timeout_s each), or None without an answer."""
    for _ in range(2):
        frame = link.wait_for(
            lambda f: f.name == "PARAM_VALUE" and f.sysid == ident.sysid
            and param_id(f.msg.param_id) == name,
            timeout_s, send=link._mav.param_request_read_encode(
                ident.sysid, ident.compid, name.encode("ascii"), -1))
        if frame is not None:
            return float(frame.msg.param_value)
    return None


def limit_param_names(ident: Identity | None) -> tuple[str, str, float]:
    """(accel name, speed name, scale to SI) of the autopilot's horizontal limits (PX4's
    when the autopilot is not known)."""
    autopilot = ident.autopilot if ident is not None else protocol.MAV_AUTOPILOT_PX4
    accel_name, speed_name = protocol.LIMIT_PARAMS.get(autopilot,
                                                protocol.LIMIT_PARAMS[protocol.MAV_AUTOPILOT_PX4])
    return accel_name, speed_name, protocol.LIMIT_PARAM_SCALE.get(autopilot, 1.0)
