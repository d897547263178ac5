"""ras-mav: plan, fly and record reach-avoid-stay missions over MAVLink."""

__version__ = "0.1.0"
