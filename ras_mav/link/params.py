"""Params: read and set one autopilot parameter over the PARAM protocol.

PARAM_REQUEST_READ / PARAM_SET, each answered by PARAM_VALUE. PX4 sends its integer
parameters (COM_OBL_RC_ACT, ...) as MAV_PARAM_TYPE_INT32 *bytewise* in the float field
(the int's four bytes reinterpreted as a float), ArduPilot and the built-in SITL as plain
REAL32 values; the value is decoded by the type PARAM_VALUE gives, and a set uses that type.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from ras_mav.link import _protocol as protocol
from ras_mav.link.transport import Link, MavFrame, Message

_INT_TYPES = {protocol.PARAM_TYPE_INT32: "<i", protocol.PARAM_TYPE_UINT32: "<I",
              protocol.PARAM_TYPE_INT16: "<i", protocol.PARAM_TYPE_UINT16: "<I",
              protocol.PARAM_TYPE_INT8: "<i", protocol.PARAM_TYPE_UINT8: "<I"}


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    param_type: int  # MAV_PARAM_TYPE of the vehicle's answer


def param_id(raw: object) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")


def decode(wire_value: float, param_type: int) -> float:
    """The parameter's value from PARAM_VALUE.param_value (bytewise for integer types,
    which is what PX4 sends; a REAL32 type is the float itself)."""
    fmt = _INT_TYPES.get(param_type)
    if fmt is None:
        return float(wire_value)
    return float(struct.unpack(fmt, struct.pack("<f", wire_value))[0])


def encode(value: float, param_type: int) -> float:
    """The float to put in PARAM_SET.param_value for `value` of `param_type`."""
    fmt = _INT_TYPES.get(param_type)
    if fmt is None:
        return float(value)
    return float(struct.unpack("<f", struct.pack(fmt, int(round(value))))[0])


class Params:
    """Parameters of one vehicle (sysid, compid) over `link`."""

    def __init__(self, link: Link, sysid: int, compid: int, timeout_s: float = 1.5,
                 tries: int = 3) -> None:
        self.link, self.sysid, self.compid = link, sysid, compid
        self.timeout_s, self.tries = timeout_s, tries

    def read(self, name: str) -> ParamValue | None:
        msg = self.link._mav.param_request_read_encode(self.sysid, self.compid,
                                                      name.encode("ascii"), -1)
        return self._answer(name, msg, lambda _: True)

    def set(self, name: str, value: float, param_type: int) -> ParamValue | None:
        """Set and return the value the vehicle echoes (the old one if it refused), or None
        when no answer came."""
        msg = self.link._mav.param_set_encode(self.sysid, self.compid, name.encode("ascii"),
                                             encode(value, param_type), param_type)
        got = self._answer(name, msg, lambda p: abs(p.value - value) < 1e-4)
        return got if got is not None else self.read(name)

    def _answer(self, name: str, msg: Message,
                wanted: Callable[[ParamValue], bool]) -> ParamValue | None:
        last: ParamValue | None = None
        for _ in range(self.tries):
            frame = self.link.wait_for(lambda f: self._is(f, name), self.timeout_s,
                                       send=msg)
            if frame is None:
                continue
            last = ParamValue(name, decode(frame.msg.param_value, frame.msg.param_type),
                              int(frame.msg.param_type))
            if wanted(last):
                return last
        return last

    def _is(self, f: MavFrame, name: str) -> bool:
        return (f.name == "PARAM_VALUE" and f.sysid == self.sysid
                and param_id(f.msg.param_id) == name)
