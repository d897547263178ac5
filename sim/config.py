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

    targets: where the vehicle sends first (None: 127.0.0.1:14540+instance and
    127.0.0.1:14550+instance, like PX4 SITL). listen_port: local UDP port (None:
    14580+instance; 0: ephemeral). It also answers any address that talks to it.
    """

    autopilot: str = "px4"
    speed: float = 1.0
    instance: int = 0
    start_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    targets: list[tuple[str, int]] | None = None
    listen_port: int | None = None
    bind_host: str = LOCALHOST
    limits: Limits = field(default_factory=Limits)
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    signing_key: bytes | None = None
    physics_hz: float = 250.0
    truth_csv: Path | None = None
    truth_hz: float = 50.0
    duration_s: float | None = None
    counters_period_s: float = 10.0
    on_event: Callable[[str], None] | None = None

    def resolved_targets(self) -> list[tuple[str, int]]:
        if self.targets is not None:
            return list(self.targets)
        return [(LOCALHOST, OFFBOARD_PORT + self.instance), (LOCALHOST, GCS_PORT + self.instance)]

    def resolved_listen_port(self) -> int:
        if self.listen_port is not None:
            return self.listen_port
        return LISTEN_PORT_BASE + self.instance
