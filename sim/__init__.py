"""ras-mav's built-in SITL: a double-integrator multicopter behind MAVLink 2 over UDP.

Independent of ``ras_mav`` on purpose: it speaks MAVLink only, so it checks the planner's
model from the outside. See README.md in this folder.
"""

from .config import SitlConfig
from .disturbances import DisturbanceConfig
from .server import Event, SitlServer, TruthState
from .vehicle import Limits, VehicleModel

__all__ = [
    "DisturbanceConfig",
    "Event",
    "Limits",
    "SitlConfig",
    "SitlServer",
    "TruthState",
    "VehicleModel",
]
