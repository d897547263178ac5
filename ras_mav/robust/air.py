"""The air a mission declares (`[flight.air]`): wind, gusts, position noise, actuator lag.

The quantities are the ones the SITL takes (`sim/disturbances.py`): a constant wind
acceleration, a first-order Gauss-Markov gust acceleration (stationary std, correlation
time), white noise on the reported position, and a first-order lag between commanded and
applied acceleration. Four named levels follow issue 13's table; "moderate" is the default,
because a real multicopter always flies in some air.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ras_mav.errors import MissionError


@dataclass(frozen=True)
class Air:
    """Declared air, in vehicle units (NED, metres, seconds).

    wind_ne_mps2: steady wind as an acceleration (north, east), m/s².
    gust_mps2: stationary std of the Gauss-Markov gust acceleration per horizontal axis.
    gust_tau_s: the gust's correlation time.
    noise_pos_m: std of the white noise on each reported position sample.
    lag_s: time constant of the actuator lag.
    level: the preset it came from ("" when given explicitly or changed).
    """

    wind_ne_mps2: tuple[float, float] = (0.0, 0.0)
    gust_mps2: float = 0.0
    gust_tau_s: float = 2.0
    noise_pos_m: float = 0.0
    lag_s: float = 0.0
    level: str = ""

    def __post_init__(self) -> None:
        if min(self.gust_mps2, self.noise_pos_m, self.lag_s) < 0 or not self.gust_tau_s > 0:
            raise ValueError("gust, noise and lag must be >= 0 and gust_tau_s > 0")

    @property
    def wind_mps2(self) -> float:
        """Magnitude of the wind acceleration: the per-axis bound when its direction is
        unknown (the campaign varies the direction by seed)."""
        return float(math.hypot(*self.wind_ne_mps2))

    @property
    def wind_ne(self) -> np.ndarray:
        """(2,) wind acceleration (north, east), m/s²."""
        return np.array(self.wind_ne_mps2, dtype=float)

    def describe(self) -> str:
        name = f"{self.level} " if self.level else ""
        n, e = self.wind_ne_mps2
        return (f"air {name}(wind {n:g},{e:g} m/s², gust {self.gust_mps2:g} m/s² "
                f"tau {self.gust_tau_s:g} s, noise {self.noise_pos_m:g} m, lag {self.lag_s:g} s)")


AIR_LEVELS: dict[str, Air] = {
    "calm": Air(level="calm"),
    "light": Air((0.1, 0.05), 0.1, 2.0, 0.01, 0.03, "light"),
    "moderate": Air((0.2, 0.1), 0.2, 2.0, 0.02, 0.05, "moderate"),
    "strong": Air((0.4, -0.3), 0.4, 2.0, 0.05, 0.1, "strong"),
}
DEFAULT_AIR_LEVEL = "moderate"

_KEYS = ("level", "wind_ne_mps2", "gust_mps2", "gust_tau_s", "noise_pos_m", "lag_s")


def air_level(name: str) -> Air:
    """The named preset; KeyError names the known levels."""
    try:
        return AIR_LEVELS[name]
    except KeyError:
        raise KeyError(f"unknown air level {name!r}; known: {', '.join(AIR_LEVELS)}") from None


def parse_air(table: object, src: str = "(mission)", key_path: str = "flight.air") -> Air:
    """A mission's `[flight.air]` table -> Air, or MissionError naming the key path.

    `level` picks a preset (default "moderate"); explicit keys override it, so
    `{level = "light", lag_s = 0.1}` is light air with a slower actuator. An absent table
    (None) is the default level.
    """
    if table is None:
        return AIR_LEVELS[DEFAULT_AIR_LEVEL]
    if not isinstance(table, dict):
        raise MissionError(src, key_path, "a [flight.air] table", table)
    for key in table:
        if key not in _KEYS:
            raise MissionError(src, f"{key_path}.{key}", f"one of the keys {sorted(_KEYS)}",
                               f"unknown key {key!r}")
    level = table.get("level", DEFAULT_AIR_LEVEL)
    if not isinstance(level, str) or level not in AIR_LEVELS:
        raise MissionError(src, f"{key_path}.level", f"one of {list(AIR_LEVELS)}", level)
    base = AIR_LEVELS[level]
    wind = base.wind_ne_mps2
    if "wind_ne_mps2" in table:
        raw = table["wind_ne_mps2"]
        if not (isinstance(raw, list) and len(raw) == 2 and all(_is_number(v) for v in raw)):
            raise MissionError(src, f"{key_path}.wind_ne_mps2",
                               "[north, east] in m/s² (two finite numbers)", raw)
        wind = (float(raw[0]), float(raw[1]))

    def get(key: str, default: float, positive: bool = False) -> float:
        if key not in table:
            return default
        return _number(table[key], src, f"{key_path}.{key}", positive)

    air = Air(wind_ne_mps2=wind, gust_mps2=get("gust_mps2", base.gust_mps2),
              gust_tau_s=get("gust_tau_s", base.gust_tau_s, positive=True),
              noise_pos_m=get("noise_pos_m", base.noise_pos_m), lag_s=get("lag_s", base.lag_s))
    explicit = any(k in table for k in _KEYS if k != "level")
    return replace(air, level="" if explicit else level)


def _is_number(value: object) -> bool:
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value))


def _number(value: object, src: str, key_path: str, positive: bool) -> float:
    if not _is_number(value):
        raise MissionError(src, key_path, "a finite number", value)
    assert isinstance(value, int | float)
    x = float(value)
    if positive and not x > 0:
        raise MissionError(src, key_path, "a number > 0", value)
    if not positive and x < 0:
        raise MissionError(src, key_path, "a number >= 0", value)
    return x
