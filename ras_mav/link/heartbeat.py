"""GcsHeartbeat: the ground's own HEARTBEAT, once per vehicle second, on its own thread.

An autopilot counts a GCS (here an onboard controller) as lost when its heartbeats stop;
the period follows the vehicle's clock rate, so a SITL at speed 10 hears one every 0.1 s
of ground time. The waits run on the link's Clock.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from ras_mav.link import _protocol as protocol
from ras_mav.link.transport import Link, MavFrame


def send_heartbeat(link: Link, as_gcs: bool = False) -> MavFrame:
    """One HEARTBEAT as an onboard controller (or, `as_gcs`, a GCS) with no autopilot, state
    ACTIVE. PX4 counts only MAV_TYPE_GCS heartbeats for its data-link-loss failsafe
    (NAV_DLL_ACT): as an onboard controller ras-mav is not a GCS link to PX4."""
    kind = protocol.MAV_TYPE_GCS if as_gcs else protocol.MAV_TYPE_ONBOARD_CONTROLLER
    return link.send(link._mav.heartbeat_encode(
        kind, protocol.MAV_AUTOPILOT_INVALID, 0, 0, protocol.MAV_STATE_ACTIVE))


class GcsHeartbeat:
    """Send a heartbeat every 1 / rate() ground seconds (rate at least 1) until stop()."""

    def __init__(self, link: Link, rate: Callable[[], float] = lambda: 1.0,
                 as_gcs: bool = False) -> None:
        self.link, self.rate, self.as_gcs = link, rate, as_gcs
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> GcsHeartbeat:
        self._thread = self.link.clock.start_thread(self._run, "ras-mav-heartbeat")
        return self

    def stop(self) -> None:
        self._stop.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            send_heartbeat(self.link, self.as_gcs)
            self.link.clock.wait(self._stop, 1.0 / max(1.0, self.rate()))
