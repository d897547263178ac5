"""SitlConfig: every knob of the simulated vehicle, with PX4-SITL-like defaults."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .disturbances import DisturbanceConfig
from .vehicle import Limits

OFFBOARD_PORT = 14540
GCS_PORT = 14550
LISTEN_PORT_BASE = 14580
LOCALHOST = "127.0.0.1"


@dataclass
class SitlConfig:
    """Configuration of one simulated vehicle.

    targets: where the vehicle sends first on its onboard-mode link (None, with no
    gcs_targets either: 127.0.0.1:14540+instance onboard and 127.0.0.1:14550+instance on a
    normal-mode link, like PX4 SITL). gcs_targets: normal-mode link destinations.
    listen_port: local UDP port (None: 14580+instance; 0: ephemeral). It also answers any
    address that talks to it (on the onboard link unless that address is a target).
    """

    autopilot: str = "px4"
    speed: float = 1.0
    instance: int = 0
    start_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    targets: list[tuple[str, int]] | None = None
    gcs_targets: list[tuple[str, int]] | None = None
    listen_port: int | None = None
    bind_host: str = LOCALHOST
    limits: Limits | None = None  # None: the vehicle's defaults (params.py)
    vehicle: str = "ideal"  # "ideal" (the paper's double integrator) or "px4"
    takeoff_floor: bool = False  # PX4: MIS_TAKEOFF_ALT is the minimum takeoff height
    rc_present: bool = False  # a valid RC: PX4's manual-mode failsafe fall-backs can run
    link_rates: str = "compat"  # "px4": PX4's per-link tables; "compat": one table everywhere
    params: dict[str, float] = field(default_factory=dict)  # starting values by name
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    signing_key: bytes | None = None
    physics_hz: float = 250.0
    lockstep: bool = False  # the ground grants vehicle time (sim/lockstep.py); speed unused
    truth_csv: Path | None = None
    truth_hz: float = 50.0
    duration_s: float | None = None
    counters_period_s: float = 10.0
    on_event: Callable[[str], None] | None = None

    def resolved_targets(self) -> list[tuple[str, int]]:
        """Every target, onboard link first."""
        return [a for _, addrs in self.resolved_links() for a in addrs]

    def resolved_links(self) -> list[tuple[str, list[tuple[str, int]]]]:
        """(link mode, targets) per link; the first is the one new peers join."""
        if self.targets is None and self.gcs_targets is None:
            return [
                ("onboard", [(LOCALHOST, OFFBOARD_PORT + self.instance)]),
                ("normal", [(LOCALHOST, GCS_PORT + self.instance)]),
            ]
        return [("onboard", list(self.targets or [])), ("normal", list(self.gcs_targets or []))]

    def resolved_listen_port(self) -> int:
        if self.listen_port is not None:
            return self.listen_port
        return LISTEN_PORT_BASE + self.instance
