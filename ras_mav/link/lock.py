"""VehicleLock: which system on the link is the vehicle, chosen once and then held.

Every autopilot HEARTBEAT heard before the lock (not a GCS, not an onboard controller, not
MAV_AUTOPILOT_INVALID) makes its system a candidate. With a target system (`--target-system
N`) the lock takes that system at its first heartbeat. Without one it listens for
LOCK_WINDOW_VEHICLE_S after the first candidate (a heartbeat period, MAVLink's 1 Hz, with
margin; at least LOCK_WINDOW_MIN_S of ground time under a sped-up SITL) and refuses if more
than one system heartbeated: one line naming each system id (exit 2). After the lock,
frames from any other system never reach the ground's view of the vehicle; every frame
received from another system, before or after the lock, is counted.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

from ras_mav.errors import LinkError
from ras_mav.link import _protocol as protocol
from ras_mav.link.transport import MavFrame

LOCK_WINDOW_VEHICLE_S = 1.2  # vehicle seconds listened to after the first candidate
LOCK_WINDOW_MIN_S = 0.5  # and at least this many ground seconds (a SITL at speed 10)


def window_s(rate: float) -> float:
    """Ground seconds to listen after the first candidate, at vehicle clock `rate`."""
    return max(LOCK_WINDOW_VEHICLE_S / max(rate, 1e-6), LOCK_WINDOW_MIN_S)


@dataclass
class Identity:
    """From the vehicle's HEARTBEAT."""

    sysid: int
    compid: int
    autopilot: int
    vehicle_type: int

    @property
    def persona(self) -> str:
        return protocol.persona_name(self.autopilot)


class VehiclesError(LinkError):
    """More than one autopilot heartbeats on the link and none was chosen."""

    def __init__(self, url: str, sysids: list[int]) -> None:
        self.sysids = sysids
        super().__init__(f"{url}: more than one vehicle heartbeats on the link (systems "
                         f"{', '.join(str(s) for s in sysids)}); choose one with "
                         "--target-system N")


def is_autopilot(msg: Any) -> bool:
    """A HEARTBEAT of a vehicle's autopilot (not a GCS, companion or peripheral)."""
    return msg.type not in (protocol.MAV_TYPE_GCS, protocol.MAV_TYPE_ONBOARD_CONTROLLER) \
        and msg.autopilot != protocol.MAV_AUTOPILOT_INVALID


class VehicleLock:
    """Fed every received frame (`observe`); `decide` fixes the vehicle."""

    def __init__(self, target_system: int | None = None) -> None:
        self.target_system = target_system
        self.identity: Identity | None = None
        self.candidates: dict[int, Identity] = {}  # by sysid, in order heard
        self.first_candidate_mono_ns: int | None = None
        self.frames_by_system: dict[int, int] = {}  # every parsed frame received
        self.last_heartbeat: dict[int, Any] = {}  # the latest autopilot HEARTBEAT per system
        self._mutex = threading.Lock()

    def observe(self, frame: MavFrame) -> bool:
        """Count the frame; True if it is the locked vehicle's (the ground may use it)."""
        if not frame.crc_ok:
            return False
        with self._mutex:
            self.frames_by_system[frame.sysid] = self.frames_by_system.get(frame.sysid, 0) + 1
            if self.identity is None and frame.name == "HEARTBEAT" and is_autopilot(frame.msg):
                self._candidate(frame)
            ident = self.identity
        return ident is not None and frame.sysid == ident.sysid

    def _candidate(self, frame: MavFrame) -> None:
        msg = frame.msg
        self.last_heartbeat[frame.sysid] = msg
        if frame.sysid not in self.candidates:
            self.candidates[frame.sysid] = Identity(frame.sysid, frame.compid, msg.autopilot,
                                                    msg.type)
            if self.first_candidate_mono_ns is None:
                self.first_candidate_mono_ns = frame.t_mono_ns
        if frame.sysid == self.target_system:
            self.identity = self.candidates[frame.sysid]

    @property
    def ready(self) -> bool:
        """Something to decide on: the target heartbeated (or, without one, anybody did)."""
        if self.target_system is not None:
            return self.identity is not None
        return self.first_candidate_mono_ns is not None

    def decide(self, url: str) -> Identity:
        """The vehicle: the target system, or the only candidate; VehiclesError if several."""
        with self._mutex:
            if self.identity is None:
                if self.target_system is not None or not self.candidates:
                    raise LinkError(f"{url}: {self.missing()}")
                if len(self.candidates) > 1:
                    raise VehiclesError(url, sorted(self.candidates))
                self.identity = next(iter(self.candidates.values()))
            return self.identity

    def missing(self) -> str:
        heard = sorted(self.candidates)
        also = f" (heard systems {', '.join(map(str, heard))})" if heard else ""
        if self.target_system is not None:
            return f"no heartbeat from target system {self.target_system}{also}"
        return "no heartbeat from a vehicle"

    def foreign(self) -> dict[int, int]:
        """Frames received from systems other than the vehicle's, by system id."""
        with self._mutex:
            me = self.identity.sysid if self.identity is not None else None
            return {s: n for s, n in sorted(self.frames_by_system.items()) if s != me}

    def summary(self) -> dict[str, str]:
        """The lock as log metadata (`lock`): strings, as MCAP metadata wants."""
        foreign = self.foreign()
        ident = self.identity
        return {"target_system": "" if self.target_system is None else str(self.target_system),
                "vehicle_sysid": "" if ident is None else str(ident.sysid),
                "candidates": ",".join(str(s) for s in sorted(self.candidates)),
                "foreign_frames": str(sum(foreign.values())),
                "foreign_by_system": ",".join(f"{s}:{n}" for s, n in foreign.items())}
