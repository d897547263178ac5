"""Flight logs: MCAP writer (Recorder), topic schemas, and the reader (open_flight)."""

from ras_mav.record.reader import FlightLog, open_flight
from ras_mav.record.writer import Recorder

__all__ = ["FlightLog", "Recorder", "open_flight"]
