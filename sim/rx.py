"""Received datagrams: framing, validation, signing, and dispatch to the vehicle.

Nothing received may crash the loop or move the vehicle unless it is a valid, addressed
(and, with signing, correctly signed) command or setpoint. Every rejection is counted.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav2

from . import signing
from .commander import CommandOutcome
from .fastframe import read_lone
from .lockstep import LOCKSTEP_CMD
from .tracking import SetpointError, parse_local_ned

if TYPE_CHECKING:
    from .server import SitlServer

SYSID = 1
COMPID = 1
UNSIGNED_OK = (mav2.MAVLINK_MSG_ID_HEARTBEAT, mav2.MAVLINK_MSG_ID_RADIO_STATUS)
STATUSTEXT_PERIOD_S = 5.0
_SETPOINT = mav2.MAVLink_set_position_target_local_ned_message
Vec3 = tuple[float, float, float]
# MAVLink FTP payload codes (mavlink.io/en/services/ftp.html; not in the dialect)
FTP_NAK = 129
FTP_ERR_FILE_NOT_FOUND = 10


# the counters of what the vehicle refused (the server reports them when they change)
REJECT_COUNTERS = frozenset({
    "bad_crc", "bad_prefix", "malformed", "truncated", "unknown_msgid", "not_for_us",
    "bad_setpoint", "bad_param", "unsigned_rejected", "bad_signature", "replay",
    "setpoint_ignored"})


class RxHandler:
    """Parses datagrams with a robust pymavlink parser and routes each message."""

    REJECT_COUNTERS = REJECT_COUNTERS

    def __init__(self, server: SitlServer) -> None:
        self.srv = server
        self._mav = mav2.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
        self._mav.robust_parsing = True
        key = server.config.signing_key
        self._verifier = signing.SignatureVerifier(key) if key else None
        self._last_reject_text = -1e9
        self._handlers = {
            mav2.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            mav2.MAVLINK_MSG_ID_COMMAND_LONG: self._command_long,
            mav2.MAVLINK_MSG_ID_COMMAND_INT: self._command_int,
            mav2.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._setpoint,
            mav2.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._param_list,
            mav2.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._param_read,
            mav2.MAVLINK_MSG_ID_PARAM_SET: self._param_set,
            mav2.MAVLINK_MSG_ID_SET_MODE: self._set_mode,
            mav2.MAVLINK_MSG_ID_TIMESYNC: self._timesync,
            mav2.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._mission_list,
            mav2.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._ftp,
        }

    # ----- framing
    def _reset_parser(self) -> None:
        m = self._mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mav2.HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        srv = self.srv
        srv.count("rx_datagrams")
        if self._verifier is None and _lone_setpoint(self, data, addr):
            return
        self._reset_parser()
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - hostile input must never stop the vehicle
            srv.count("malformed")
            msgs = []
        if self._mav.buf_len() > 0:
            srv.count("truncated")
        for msg in msgs:
            try:
                self._message(msg, addr)
            except Exception:  # noqa: BLE001
                srv.count("malformed")
                self._reject_text("malformed")

    def _message(self, msg: mav2.MAVLink_message, addr: tuple[str, int]) -> None:
        srv = self.srv
        if isinstance(msg, mav2.MAVLink_bad_data):
            reason = str(getattr(msg, "reason", ""))
            if "CRC" in reason:
                srv.count("bad_crc")
            elif "prefix" in reason:
                srv.count("bad_prefix")
            else:
                srv.count("malformed")
            self._reject_text("bad frame")
            return
        if isinstance(msg, mav2.MAVLink_unknown):
            srv.count("unknown_msgid")
            return
        msgid = msg.get_msgId()
        if self._verifier is not None:
            outcome = self._verifier.check(bytes(msg.get_msgbuf()))
            if outcome != signing.OK and not (outcome == signing.UNSIGNED and msgid in UNSIGNED_OK):
                srv.count("unsigned_rejected" if outcome == signing.UNSIGNED else outcome)
                self._reject_text(outcome)
                return
        srv.count("rx_frames")
        srv.learn_peer(addr)
        handler = self._handlers.get(msgid)
        if handler is not None:
            handler(msg, addr)

    def _reject_text(self, what: str) -> None:
        now = time.monotonic()
        if now - self._last_reject_text >= STATUSTEXT_PERIOD_S:
            self._last_reject_text = now
            rejected = sum(v for k, v in self.srv.counters.items() if k in self.REJECT_COUNTERS)
            self.srv.statustext(
                f"rejected input ({what}), total {rejected}", mav2.MAV_SEVERITY_WARNING
            )

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        ok = target_system in (0, SYSID) and (target_component in (None, 0, COMPID))
        if not ok:
            self.srv.count("not_for_us")
        return ok

    # ----- handlers
    def _heartbeat(self, msg, addr) -> None:
        pass

    def _ack(self, msg, command: int, outcome: CommandOutcome, addr) -> None:
        srv = self.srv
        ack = srv._tx.command_ack_encode(
            command & 0xFFFF, outcome.result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        srv.send(ack, addr)
        for reply in outcome.replies:
            srv.send(reply, addr)

    def _command_long(self, msg, addr) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if msg.command == LOCKSTEP_CMD and self.srv.lockstep is not None:
            self.srv.lockstep.grant(msg, addr)
            return
        self.srv.count("commands")
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        outcome = self.srv.commander.handle(
            msg.command, params, self.srv.time_s, self.srv.link_for(addr).schedule
        )
        self._ack(msg, msg.command, outcome, addr)

    def _command_int(self, msg, addr) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.srv.count("commands")
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        outcome = self.srv.commander.handle(
            msg.command, params, self.srv.time_s, self.srv.link_for(addr).schedule
        )
        self._ack(msg, msg.command, outcome, addr)

    def _setpoint(self, msg, addr) -> None:
        self._setpoint_fields(msg.target_system, msg.target_component, msg.type_mask,
                              msg.coordinate_frame, (msg.x, msg.y, msg.z),
                              (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), msg.yaw)

    def _setpoint_fields(self, target_system: int, target_component: int, type_mask: int,
                         frame: int, pos: Vec3, vel: Vec3, acc: Vec3, yaw: float) -> None:
        if not self._for_us(target_system, target_component):
            return
        srv = self.srv
        try:
            sp = parse_local_ned(type_mask, frame, pos, vel, acc, yaw)
        except SetpointError as exc:
            srv.count("bad_setpoint")
            self._reject_text(str(exc)[:30])
            return
        if srv.fc.on_setpoint(sp, srv.time_s):
            srv.count("setpoints")
        else:
            srv.count("setpoint_ignored")

    def _param_value(self, name: str, addr) -> None:
        p = self.srv.params
        msg = self.srv._tx.param_value_encode(
            name.encode("ascii"), p[name], mav2.MAV_PARAM_TYPE_REAL32, len(p.names), p.index(name)
        )
        self.srv.send(msg, addr)

    def _param_list(self, msg, addr) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            for name in self.srv.params.names:
                self._param_value(name, addr)

    @staticmethod
    def _param_name(raw) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", "replace")
        return str(raw).rstrip("\x00")

    def _param_read(self, msg, addr) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        names = self.srv.params.names
        name = self._param_name(msg.param_id)
        if msg.param_index >= 0:
            name = names[msg.param_index] if msg.param_index < len(names) else ""
        if name in names:
            self._param_value(name, addr)
        else:
            self.srv.count("bad_param")

    def _param_set(self, msg, addr) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        srv = self.srv
        name = self._param_name(msg.param_id)
        if name not in srv.params.names:
            srv.count("bad_param")
            return
        value = float(msg.param_value)
        if srv.params.set(name, value):
            srv._on_fc_event(f"param {name}={value:g}", mav2.MAV_SEVERITY_INFO)
        else:
            srv.count("bad_param")
            srv.statustext(f"param {name}: value rejected", mav2.MAV_SEVERITY_WARNING)
        self._param_value(name, addr)  # echo the value in force, as PX4 does

    def _set_mode(self, msg, addr) -> None:
        if not self._for_us(msg.target_system):
            return
        fc = self.srv.fc
        mode = fc.persona.mode_from_custom(msg.custom_mode)
        result = mav2.MAV_RESULT_UNSUPPORTED if mode is None else fc.set_mode(mode, self.srv.time_s)
        self._ack(msg, mav2.MAVLINK_MSG_ID_SET_MODE, CommandOutcome(result), addr)

    def _timesync(self, msg, addr) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.srv.time_s * 1e9)
            self.srv.send(self.srv._tx.timesync_encode(now_ns, msg.ts1), addr)

    def _mission_list(self, msg, addr) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        mtype = getattr(msg, "mission_type", 0)
        reply = self.srv._tx.mission_count_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, mtype
        )
        self.srv.send(reply, addr)

    def _ftp(self, msg, addr) -> None:
        """No MAVLink FTP here: NAK every request so clients fall back to the PARAM protocol."""
        if not self._for_us(msg.target_system, msg.target_component):
            return
        req = bytes(msg.payload)
        seq = (int.from_bytes(req[0:2], "little") + 1) & 0xFFFF
        payload = bytearray(251)
        payload[0:2] = seq.to_bytes(2, "little")
        payload[2] = req[2]  # session
        payload[3] = FTP_NAK
        payload[4] = 1  # size of data: one error code
        payload[5] = req[3]  # the opcode being answered
        payload[12] = FTP_ERR_FILE_NOT_FOUND
        reply = self.srv._tx.file_transfer_protocol_encode(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(payload)
        )
        self.srv.send(reply, addr)


def _lone_setpoint(rx: RxHandler, data: bytes, addr: tuple[str, int]) -> bool:
    """A datagram that is one valid unsigned setpoint frame (the ground's stream, one
    per lockstep frame), handled as the generic path would, without pymavlink's parser
    (fastframe.py). False for anything else, untouched."""
    frame = read_lone(data, _SETPOINT)
    if frame is None:
        return False
    (_t, x, y, z, vx, vy, vz, afx, afy, afz, yaw, _rate, type_mask, target_system,
     target_component, coordinate_frame), _sysid, _compid = frame
    srv = rx.srv
    srv.count("rx_frames")
    srv.learn_peer(addr)
    try:
        rx._setpoint_fields(target_system, target_component, type_mask, coordinate_frame,
                            (x, y, z), (vx, vy, vz), (afx, afy, afz), yaw)
    except Exception:  # noqa: BLE001 - as the generic path: never stop the vehicle
        srv.count("malformed")
        rx._reject_text("malformed")
    return True
