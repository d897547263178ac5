"""Action: arm, disarm, set_mode, takeoff, land, each a COMMAND_LONG answered by COMMAND_ACK."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from ras_mav.link import _protocol as protocol
from ras_mav.link.telemetry import Telemetry
from ras_mav.link.transport import Link

_NAMES = {protocol.CMD_COMPONENT_ARM_DISARM: "arm/disarm", protocol.CMD_DO_SET_MODE: "set mode",
          protocol.CMD_NAV_TAKEOFF: "takeoff", protocol.CMD_NAV_LAND: "land",
          protocol.CMD_REQUEST_MESSAGE: "request message",
          protocol.CMD_SET_MESSAGE_INTERVAL: "set message interval"}


TEMPORARY_TRIES = 3
TEMPORARY_WAIT_S = 0.5


@dataclass(frozen=True)
class ActionResult:
    """The vehicle's answer to one command: ACCEPTED, DENIED, ..., or TIMEOUT (no answer)."""

    what: str
    result: str
    seen_only: bool = False  # no ACK came, but telemetry showed the command's effect

    @property
    def ok(self) -> bool:
        return self.result in ("ACCEPTED", "IN_PROGRESS")

    def __str__(self) -> str:
        return f"{self.what}: {self.result.lower().replace('_', ' ')}"


class Action:
    """Commands to one vehicle; its identity and mode names come from telemetry."""

    def __init__(self, link: Link, telemetry: Telemetry, timeout_s: float = 1.0,
                 retries: int = 5) -> None:
        self.link, self.telemetry = link, telemetry
        self.timeout_s, self.retries = timeout_s, retries

    def command(self, cmd: int, *params: float, what: str | None = None,
                seen: Callable[[Telemetry], bool] | None = None) -> ActionResult:
        """Send COMMAND_LONG (resent with a rising confirmation) until an ACK or time-out;
        a TEMPORARILY_REJECTED answer (PX4's for a refused arm or mode switch, "not now") is
        asked again TEMPORARY_TRIES times, TEMPORARY_WAIT_S vehicle seconds apart. With
        `seen`, a command whose effect telemetry already shows is not resent (its ACK was
        lost, not the command): a vehicle that restarts a command on each resend would
        otherwise do it again."""
        r = self._command_once(cmd, params, what, seen)
        for _ in range(TEMPORARY_TRIES - 1):
            if r.result != "TEMPORARILY_REJECTED":
                break
            self.link.clock.sleep(self.telemetry.clock.wall_s(TEMPORARY_WAIT_S))
            r = self._command_once(cmd, params, what, seen)
        return r

    def _command_once(self, cmd: int, params: tuple[float, ...], what: str | None,
                      seen: Callable[[Telemetry], bool] | None = None) -> ActionResult:
        ident = self.telemetry.identity
        what = what or _NAMES.get(cmd, f"command {cmd}")
        if ident is None:
            return ActionResult(what, "TIMEOUT")
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        for confirmation in range(self.retries):
            if confirmation and seen is not None and seen(self.telemetry):
                return ActionResult(what, "ACCEPTED", seen_only=True)
            msg = self.link._mav.command_long_encode(ident.sysid, ident.compid, cmd,
                                                    confirmation, *p)
            ack = self.link.wait_for(
                lambda f: f.name == "COMMAND_ACK" and f.msg.command == cmd
                and f.sysid == ident.sysid, self.timeout_s, send=msg)
            if ack is not None:
                return ActionResult(what, protocol.RESULT_NAMES.get(ack.msg.result,
                                                             f"RESULT_{ack.msg.result}"))
        return ActionResult(what, "TIMEOUT")

    def confirm(self, r: ActionResult, seen: Callable[[Telemetry], bool],
                timeout_s: float) -> ActionResult:
        """A command whose every ACK was lost but whose effect telemetry shows within
        timeout_s counts as accepted (measured: under 20 % loss the ACK of a takeoff and
        both retries went missing while the vehicle was already climbing)."""
        if r.ok or r.result != "TIMEOUT":
            return r
        if self.telemetry.wait(seen, timeout_s):
            return ActionResult(r.what, "ACCEPTED", seen_only=True)
        return r

    def arm(self) -> ActionResult:
        return self.command(protocol.CMD_COMPONENT_ARM_DISARM, 1.0, what="arm")

    def disarm(self) -> ActionResult:
        return self.command(protocol.CMD_COMPONENT_ARM_DISARM, 0.0, what="disarm")

    def set_mode(self, name: str) -> ActionResult:
        modes = self.telemetry.modes
        return self.command(protocol.CMD_DO_SET_MODE, *modes.set_mode_params(name),
                            what=f"set mode {name}")

    def hold(self) -> ActionResult:
        return self.set_mode(self.telemetry.modes.hold)

    def takeoff(self, height_m: float, seen: Callable[[Telemetry], bool] | None = None
                ) -> ActionResult:
        """Climb to height_m above home (PX4 wants AMSL in param 7, ArduPilot relative);
        `seen`: the climb shows in telemetry (then a lost ACK is not answered by a resend)."""
        ident = self.telemetry.identity
        if ident is not None and ident.autopilot == protocol.MAV_AUTOPILOT_PX4:
            home = self.telemetry.home_alt_m
            alt = home + height_m if home is not None else math.nan
        else:
            alt = height_m
        return self.command(protocol.CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan,
                            alt, what="takeoff", seen=seen)

    def land(self) -> ActionResult:
        return self.command(protocol.CMD_NAV_LAND, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan,
                            math.nan, what="land")

    def request_message(self, msgid: int) -> ActionResult:
        return self.command(protocol.CMD_REQUEST_MESSAGE, float(msgid))

    def request_home_position(self) -> ActionResult:
        return self.request_message(protocol.MSG_HOME_POSITION)
