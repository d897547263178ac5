"""Post-flight analysis of MCAP flight logs: spec verdict, metrics, reports, exports, replay."""

from __future__ import annotations

import gc
from pathlib import Path

from ras_mav.record import FlightLog, open_flight


def load_log(path: str | Path) -> FlightLog:
    """open_flight with the cyclic garbage collector paused.

    Why: a long log decodes into millions of small, acyclic dicts; each allocation burst
    triggers the collector's full passes over all of them, which made loading an hour-long
    log grow faster than linearly (measured 2x per message at 10 min). Nothing here forms
    cycles, so pausing it changes no result.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        return open_flight(path)
    finally:
        if enabled:
            gc.enable()
