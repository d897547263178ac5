"""Mission files (TOML) -> a Mission value, every key checked, defaults where sensible.

A bad file raises MissionError naming the file, the key path, what was expected and what
was found (DESIGN.md §3). Every number is checked against a physical range (RANGES, stated
in the message) before anything is allocated from it. Layout, with defaults:

    name = "paper"                      # default: the file's stem
    [dynamics]  tau_s = 0.1, u_max = 1.0, v_max = 1.0
    [field]     x = [0, 5], y = [0, 5]
    [[unsafe]]  x = [lo, hi], y = [lo, hi]        (any number, also none)
    [target]    x = [4, 5], y = [4, 5], v_tol = 0.1, settle_margin = half the smaller
                half-width (the plan ends at rest that far inside the target)
    [start]     x, y (required), vx = 0, vy = 0
    [avoid]     strength = "continuous" | "sample", margin = 0.0
    [planner]   name (default: the default planner), seed = 0, time_limit_s, and the
                planner's own parameters; [planner.<other>] tables for other planners
    [frame]     m_per_unit = 1, origin_ned_m = [0, 0], x_axis = "east", y_axis = "north",
                alt_m = 2, rate_hz = 50
    [flight]    stay_s = 5, speed = 1, land = true, track_error_max_m = 1.0, headroom = 0.8,
                robust = true, autopilot = "px4" | "ideal"
    [flight.air]  level = "moderate", wind_ne_mps2, gust_mps2, gust_tau_s, noise_pos_m, lag_s:
                the air the flight expects (ras_mav/robust/air.py); with robust = true it sets
                the clearance margin, the headroom, the replanning thresholds and the flown
                verdict's position tolerance; robust = false is today's open-loop flight
                (fixed headroom, no settle margin, no replanning)
    [flight.disturbances]  wind_ne_mps2 = [0, 0], gust_mps2 = 0, noise_pos_m = 0,
                noise_vel_mps = 0, lag_s = 0, seed = 0
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ras_mav import fileio
from ras_mav.errors import MissionError
from ras_mav.frames import AXES, FieldFrame
from ras_mav.model import AvoidStrength, Box, DoubleIntegrator, Problem, Target
from ras_mav.planning import registry
from ras_mav.robust import Air, parse_air, settle_margin_default

# key path -> (lo, hi, unit): the range every mission number must lie in (closed).
RANGES: dict[str, tuple[float, float, str]] = {
    "dynamics.tau_s": (1e-3, 10.0, "s"),
    "dynamics.u_max": (1e-3, 100.0, "units/s²"),
    "dynamics.v_max": (1e-3, 100.0, "units/s"),
    "coordinate": (-1e4, 1e4, "units"),  # every field, box, target and start coordinate
    "target.v_tol": (1e-6, 100.0, "units/s"),
    "avoid.margin": (0.0, 100.0, "units"),
    "planner.time_limit_s": (1e-3, 86400.0, "s"),
    "frame.m_per_unit": (1e-3, 1e3, "m"),
    "frame.origin_ned_m": (-1e6, 1e6, "m"),
    "frame.alt_m": (0.1, 1e4, "m"),
    "frame.rate_hz": (1.0, 1000.0, "Hz"),
    "flight.stay_s": (0.0, 3600.0, "s"),
    "flight.speed": (0.01, 100.0, "x"),
    "flight.track_error_max_m": (1e-3, 1e3, "m"),
    "target.settle_margin": (0.0, 1e4, "units"),
    "flight.disturbances.wind_ne_mps2": (-100.0, 100.0, "m/s²"),
    "flight.disturbances.gust_mps2": (0.0, 100.0, "m/s²"),
    "flight.disturbances.noise_pos_m": (0.0, 100.0, "m"),
    "flight.disturbances.noise_vel_mps": (0.0, 100.0, "m/s"),
    "flight.disturbances.lag_s": (0.0, 10.0, "s"),
}
MAX_BOXES = 5000  # [[unsafe]] tables: large fields (issue 14) have 1000; planning time is capped
MAX_SEED = 2**63 - 1
DEFAULT_TIME_LIMIT_S = 60.0  # planning stops (TIMEOUT) after this unless [planner] says


def range_text(key: str) -> str:
    lo, hi, unit = RANGES[key]
    return f"a number in [{lo:g}, {hi:g}] {unit}"


@dataclass(frozen=True)
class PlannerConfig:
    name: str
    params: Any  # the selected planner's params dataclass
    seed: int = 0
    time_limit_s: float | None = DEFAULT_TIME_LIMIT_S
    per_planner: dict[str, Any] = field(default_factory=dict)  # name -> params dataclass

    def params_for(self, name: str) -> Any:
        """The mission's parameters for planner `name` (its defaults if it names none)."""
        if name == self.name:
            return self.params
        if name in self.per_planner:
            return self.per_planner[name]
        return registry.get(name).params_type()


@dataclass(frozen=True)
class Disturbances:
    """Seeded disturbances for the SITL, in vehicle units (NED, metres, seconds)."""

    wind_ne_mps2: tuple[float, float] = (0.0, 0.0)
    gust_mps2: float = 0.0
    noise_pos_m: float = 0.0
    noise_vel_mps: float = 0.0
    lag_s: float = 0.0
    seed: int = 0

    @property
    def any(self) -> bool:
        return any([*self.wind_ne_mps2, self.gust_mps2, self.noise_pos_m, self.noise_vel_mps,
                    self.lag_s])


@dataclass(frozen=True)
class FlightConfig:
    stay_s: float = 5.0  # hold in the target after the plan ends
    speed: float = 1.0  # SITL speed factor
    land: bool = True  # land and disarm after the stay (else hold)
    track_error_max_m: float = 1.0  # abort to a hold beyond this tracking error
    headroom: float = 0.8  # the stream uses at most this share of the accel and speed limits
    #                        limit (time is stretched to fit); the rest is for corrections
    disturbances: Disturbances = field(default_factory=Disturbances)
    air: Air = field(default_factory=lambda: parse_air(None))  # the air the flight expects
    robust: bool = True  # margin, headroom and settle from the air, replanning in flight
    autopilot: str = "px4"  # whose position loop the robust model uses: "px4" | "ideal"


AUTOPILOTS = ("ideal", "px4")


@dataclass(frozen=True)
class Mission:
    name: str
    problem: Problem
    planner: PlannerConfig
    frame: FieldFrame
    flight: FlightConfig
    path: Path | None = None
    text: str = ""  # the file as read, for the flight log's attachment
    settle_margin: float = 0.0  # field units: the plan ends at rest this far inside the target


def load_mission(path: str | Path) -> Mission:
    path = Path(path)
    src = str(path)
    text = fileio.read_text(path, "mission",
                            lambda want, found: MissionError(src, "(file)", want, found))
    data = fileio.loads_toml(text, lambda where, want, found: MissionError(src, where, want,
                                                                           found))
    return parse_mission(data, src, text, path)


def parse_mission(
    data: dict[str, Any], src: str = "<mission>", text: str = "", path: Path | None = None
) -> Mission:
    r = _Reader(src)
    r.known(data, "", {"name", "description", "dynamics", "field", "unsafe", "target", "start",
                       "avoid", "planner", "frame", "flight"})
    name = r.string(data, "name", default=path.stem if path else "mission")
    r.string(data, "description", default="")

    dyn_t = r.table(data, "dynamics")
    r.known(dyn_t, "dynamics", {"tau_s", "u_max", "v_max"})
    dyn = DoubleIntegrator(
        tau_s=r.ranged(dyn_t, "dynamics.tau_s", 0.1),
        u_max=r.ranged(dyn_t, "dynamics.u_max", 1.0),
        v_max=r.ranged(dyn_t, "dynamics.v_max", 1.0),
    )
    field_t = r.table(data, "field")
    r.known(field_t, "field", {"x", "y"})
    field_box = Box(*r.interval(field_t, "field.x", (0.0, 5.0)),
                    *r.interval(field_t, "field.y", (0.0, 5.0)))

    unsafe_raw = data.get("unsafe", [])
    if not isinstance(unsafe_raw, list):
        raise MissionError(src, "unsafe", "an array of tables [[unsafe]]", unsafe_raw)
    if len(unsafe_raw) > MAX_BOXES:
        raise MissionError(src, "unsafe", f"at most {MAX_BOXES} boxes",
                           f"{len(unsafe_raw)} boxes")
    unsafe = []
    for i, item in enumerate(unsafe_raw):
        key = f"unsafe[{i}]"
        if not isinstance(item, dict):
            raise MissionError(src, key, "a table with x and y", item)
        r.known(item, key, {"x", "y", "name"})
        box = Box(*r.interval(item, f"{key}.x"), *r.interval(item, f"{key}.y"))
        if (box.x_hi <= field_box.x_lo or box.x_lo >= field_box.x_hi
                or box.y_hi <= field_box.y_lo or box.y_lo >= field_box.y_hi):
            raise MissionError(src, key, f"a box that overlaps the field {list(field_box.bounds)}",
                               f"{list(box.bounds)}, wholly outside it")
        unsafe.append(box)

    tgt_t = r.table(data, "target")
    r.known(tgt_t, "target", {"x", "y", "v_tol", "settle_margin"})
    tbox = Box(*r.interval(tgt_t, "target.x", (4.0, 5.0)), *r.interval(tgt_t, "target.y",
                                                                        (4.0, 5.0)))
    r.inside(tbox, field_box, "target")
    target = Target(tbox, r.ranged(tgt_t, "target.v_tol", 0.1))
    settle = r.ranged(tgt_t, "target.settle_margin", settle_margin_default(target))
    half = min(tbox.x_hi - tbox.x_lo, tbox.y_hi - tbox.y_lo) / 2
    if settle >= half:
        raise MissionError(src, "target.settle_margin",
                           f"a margin below the target's smaller half-width {half:g}", settle)

    start_t = r.table(data, "start", required=True)
    r.known(start_t, "start", {"x", "y", "vx", "vy"})
    x0 = np.array([r.number(start_t, "start.x"), r.number(start_t, "start.vx", 0.0),
                   r.number(start_t, "start.y"), r.number(start_t, "start.vy", 0.0)])
    x0 = x0.tolist()  # plain floats: messages show 1.5, not np.float64(1.5)
    fb = field_box
    if not (fb.x_lo <= x0[0] <= fb.x_hi and fb.y_lo <= x0[2] <= fb.y_hi):
        raise MissionError(src, "start", f"a position inside the field {list(field_box.bounds)}",
                           [x0[0], x0[2]])
    for axis, v in (("vx", x0[1]), ("vy", x0[3])):
        if abs(v) > dyn.v_max:
            raise MissionError(src, f"start.{axis}", f"|v| <= v_max = {dyn.v_max}", v)
    for i, box in enumerate(unsafe):
        if box.contains(x0[0], x0[2]):
            raise MissionError(src, "start", f"a position outside unsafe[{i}] {list(box.bounds)}",
                               [x0[0], x0[2]])

    avoid_t = r.table(data, "avoid")
    r.known(avoid_t, "avoid", {"strength", "margin"})
    strength = r.choice(avoid_t, "avoid.strength", [s.value for s in AvoidStrength],
                        "continuous")
    margin = r.ranged(avoid_t, "avoid.margin", 0.0)
    problem = Problem(dyn, field_box, tuple(unsafe), target, np.array(x0),
                      AvoidStrength(strength), margin)

    flight = _flight(r, r.table(data, "flight"))
    return Mission(
        name=name,
        problem=problem,
        planner=_planner(r, r.table(data, "planner")),
        frame=_frame(r, data),
        flight=flight,
        path=path,
        text=text,
        settle_margin=settle if flight.robust else 0.0,
    )


def _planner(r: _Reader, t: dict[str, Any]) -> PlannerConfig:
    """[planner]: name, seed, time_limit_s, the selected planner's parameters, and optional
    [planner.<name>] tables with the parameters of other planners (used by --planner)."""
    known = registry.names()
    name = r.choice(t, "planner.name", known, registry.DEFAULT_PLANNER)
    seed = r.integer(t, "planner.seed", 0)
    limit = r.ranged(t, "planner.time_limit_s", DEFAULT_TIME_LIMIT_S)
    tables = {k: v for k, v in t.items() if isinstance(v, dict)}
    for key in tables:
        if key not in known:
            raise MissionError(r.src, f"planner.{key}", f"a table named after a planner {known}",
                               key)
    flat = {k: v for k, v in t.items()
            if k not in ("name", "seed", "time_limit_s") and k not in tables}
    per = {k: make_planner_params(k, v, r.src, f"planner.{k}") for k, v in tables.items()}
    if flat:
        params = make_planner_params(name, {**tables.get(name, {}), **flat}, r.src, "planner")
    else:
        params = per.get(name) or make_planner_params(name, {}, r.src, "planner")
    return PlannerConfig(name, params, seed, limit, per)


def make_planner_params(name: str, values: dict[str, Any], src: str, prefix: str) -> Any:
    """The planner's params dataclass from a mapping; each bad key named (also for --param)."""
    spec = registry.get(name)
    import dataclasses

    fields = {f.name: f for f in dataclasses.fields(spec.params_type)}
    for key, value in values.items():
        if key not in fields:
            raise MissionError(src, f"{prefix}.{key}",
                               f"a parameter of {name} ({', '.join(sorted(fields))})", key)
        default = fields[key].default
        if isinstance(default, bool) != isinstance(value, bool) or (
            isinstance(default, int | float) and not isinstance(value, int | float)
        ) or (isinstance(default, str) and not isinstance(value, str)) or (
            isinstance(default, int) and not isinstance(default, bool)
            and isinstance(value, float)
        ):
            raise MissionError(src, f"{prefix}.{key}", f"a {type(default).__name__}", value)
        _check_param_range(key, value, src, f"{prefix}.{key}")
    try:
        return spec.make_params(values)
    except (ValueError, TypeError) as exc:
        key = next((k for k in values if k in str(exc)), "")
        raise MissionError(src, f"{prefix}.{key}" if key else prefix, str(exc),
                           values.get(key, values)) from None


# Planner parameters: iteration counts, horizons and time limits bounded before any
# allocation or search; any other number finite and within PARAM_DEFAULT_RANGE.
PARAM_RANGES: dict[str, tuple[float, float]] = {
    "max_iterations": (1, 1_000_000), "max_steps": (1, 100_000), "extend_steps": (1, 1000),
    "coarse_factor": (1, 100), "head_steps": (0, 10_000), "window": (0, 100),
    "max_up": (0, 100), "max_down": (0, 100), "time_limit_s": (1e-3, 86400.0),
    "milp_time_limit_s": (1e-3, 86400.0), "compress_time_limit_s": (1e-3, 86400.0),
    "coast_s": (0.0, 60.0), "slack": (1.0, 100.0), "estimate_scale": (1e-3, 100.0),
    "margin": (0.0, 100.0), "goal_bias": (0.0, 1.0), "kp": (1e-6, 1e3),
    "damping": (0.0, 1e3),
}
PARAM_DEFAULT_RANGE = (-1e6, 1e6)


def _check_param_range(key: str, value: Any, src: str, key_path: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return
    lo, hi = PARAM_RANGES.get(key, PARAM_DEFAULT_RANGE)
    if not (math.isfinite(value) and lo <= value <= hi):
        kind = "a whole number" if isinstance(value, int) else "a number"
        raise MissionError(src, key_path, f"{kind} in [{lo:g}, {hi:g}]", value)


def _frame(r: _Reader, data: dict[str, Any]) -> FieldFrame:
    explicit = "frame" in data
    t = r.table(data, "frame")
    r.known(t, "frame", {"m_per_unit", "origin_ned_m", "x_axis", "y_axis", "alt_m", "rate_hz"})
    origin = r.pair(t, "frame.origin_ned_m", "[north_m, east_m]")
    x_axis = r.choice(t, "frame.x_axis", list(AXES), "east")
    y_axis = r.choice(t, "frame.y_axis", list(AXES), "north")
    if {x_axis, y_axis} in ({"north", "south"}, {"east", "west"}) or x_axis == y_axis:
        raise MissionError(r.src, "frame.y_axis", f"an axis perpendicular to x_axis ({x_axis})",
                           y_axis)
    return FieldFrame(
        m_per_unit=r.ranged(t, "frame.m_per_unit", 1.0),
        origin_ned_m=origin,
        x_axis=x_axis,
        y_axis=y_axis,
        alt_m=r.ranged(t, "frame.alt_m", 2.0),
        rate_hz=r.ranged(t, "frame.rate_hz", 50.0),
        explicit=explicit and {"m_per_unit", "origin_ned_m", "alt_m"} <= set(t),
    )


def _flight(r: _Reader, t: dict[str, Any]) -> FlightConfig:
    r.known(t, "flight", {"stay_s", "speed", "land", "track_error_max_m", "headroom",
                          "disturbances", "air", "robust", "autopilot"})
    d = r.table(t, "disturbances", key_path="flight.disturbances")
    r.known(d, "flight.disturbances", {"wind_ne_mps2", "gust_mps2", "noise_pos_m",
                                       "noise_vel_mps", "lag_s", "seed"})
    wind = r.pair(d, "flight.disturbances.wind_ne_mps2", "[north, east] in m/s²")
    land, robust = t.get("land", True), t.get("robust", True)
    for key, flag in (("land", land), ("robust", robust)):
        if not isinstance(flag, bool):
            raise MissionError(r.src, f"flight.{key}", "true or false", flag)
    return FlightConfig(
        stay_s=r.ranged(t, "flight.stay_s", 5.0),
        speed=r.ranged(t, "flight.speed", 1.0),
        land=land,
        track_error_max_m=r.ranged(t, "flight.track_error_max_m", 1.0),
        headroom=_headroom(r, t),
        disturbances=Disturbances(
            wind_ne_mps2=wind,
            gust_mps2=r.ranged(d, "flight.disturbances.gust_mps2", 0.0),
            noise_pos_m=r.ranged(d, "flight.disturbances.noise_pos_m", 0.0),
            noise_vel_mps=r.ranged(d, "flight.disturbances.noise_vel_mps", 0.0),
            lag_s=r.ranged(d, "flight.disturbances.lag_s", 0.0),
            seed=r.integer(d, "flight.disturbances.seed", 0),
        ),
        air=parse_air(t.get("air"), r.src, "flight.air"),
        robust=robust,
        autopilot=r.choice(t, "flight.autopilot", list(AUTOPILOTS), "px4"),
    )


def _headroom(r: _Reader, t: dict[str, Any]) -> float:
    value = r.positive(t, "flight.headroom", 0.8)
    if value > 1.0:
        raise MissionError(r.src, "flight.headroom", "a fraction in (0, 1]", value)
    return value


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class _Reader:
    """Typed look-ups that raise MissionError with the full key path."""

    def __init__(self, src: str) -> None:
        self.src = src

    def _leaf(self, key_path: str) -> str:
        return key_path.rsplit(".", 1)[-1]

    def known(self, t: dict[str, Any], where: str, keys: set[str]) -> None:
        for k in t:
            if k not in keys:
                path = f"{where}.{k}" if where else k
                raise MissionError(self.src, path, f"one of the keys {sorted(keys)}",
                                   f"unknown key {k!r}")

    def table(self, data: dict[str, Any], key: str, required: bool = False,
              key_path: str | None = None) -> dict[str, Any]:
        value = data.get(key)
        if value is None:
            if required:
                raise MissionError(self.src, key_path or key, f"a [{key}] table", "nothing")
            return {}
        if not isinstance(value, dict):
            raise MissionError(self.src, key_path or key, f"a [{key}] table", value)
        return value

    def number(self, t: dict[str, Any], key_path: str, default: float | None = None) -> float:
        value = t.get(self._leaf(key_path), default)
        if value is None:
            raise MissionError(self.src, key_path, "a number", "nothing (the key is required)")
        if not _is_number(value):
            raise MissionError(self.src, key_path, "a finite number", value)
        return float(value)

    def positive(self, t: dict[str, Any], key_path: str, default: float | None = None) -> float:
        value = self.number(t, key_path, default)
        if not value > 0:
            raise MissionError(self.src, key_path, "a number > 0", value)
        return value

    def ranged(self, t: dict[str, Any], key_path: str, default: float,
               range_key: str | None = None) -> float:
        """A number within RANGES[range_key or key_path], the range named in the error."""
        key = range_key or key_path
        value = self.number(t, key_path, default)
        lo, hi, _ = RANGES[key]
        if not lo <= value <= hi:
            raise MissionError(self.src, key_path, range_text(key), value)
        return value

    def pair(self, t: dict[str, Any], key_path: str, what: str) -> tuple[float, float]:
        value = t.get(self._leaf(key_path), [0.0, 0.0])
        if not isinstance(value, list) or len(value) != 2 or not all(_is_number(v)
                                                                     for v in value):
            raise MissionError(self.src, key_path, what, value)
        lo, hi, unit = RANGES[key_path]
        if not all(lo <= v <= hi for v in value):
            raise MissionError(self.src, key_path, f"{what} within [{lo:g}, {hi:g}] {unit}",
                               value)
        return float(value[0]), float(value[1])

    def integer(self, t: dict[str, Any], key_path: str, default: int) -> int:
        value = t.get(self._leaf(key_path), default)
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_SEED:
            raise MissionError(self.src, key_path, f"a whole number in [0, {MAX_SEED}]", value)
        return value

    def string(self, t: dict[str, Any], key_path: str, default: str) -> str:
        value = t.get(self._leaf(key_path), default)
        if not isinstance(value, str):
            raise MissionError(self.src, key_path, "a string", value)
        if len(value) > 4096:
            raise MissionError(self.src, key_path, "a string of at most 4096 characters",
                               f"{len(value)} characters")
        return value

    def choice(self, t: dict[str, Any], key_path: str, options: list[str], default: str) -> str:
        value = t.get(self._leaf(key_path), default)
        if value not in options:
            raise MissionError(self.src, key_path, f"one of {options}", value)
        return value

    def interval(self, t: dict[str, Any], key_path: str,
                 default: tuple[float, float] | None = None) -> tuple[float, float]:
        value = t.get(self._leaf(key_path), list(default) if default else None)
        if value is None:
            raise MissionError(self.src, key_path, "[lo, hi]", "nothing (the key is required)")
        if (not isinstance(value, list) or len(value) != 2
                or not all(_is_number(v) for v in value)):
            raise MissionError(self.src, key_path, "[lo, hi] with two finite numbers", value)
        lo, hi = float(value[0]), float(value[1])
        if not lo < hi:
            raise MissionError(self.src, key_path, "lo < hi", value)
        c_lo, c_hi, unit = RANGES["coordinate"]
        if not (c_lo <= lo and hi <= c_hi):
            raise MissionError(self.src, key_path, f"[lo, hi] within [{c_lo:g}, {c_hi:g}] {unit}",
                               value)
        return lo, hi

    def inside(self, box: Box, outer: Box, key_path: str) -> None:
        if not (outer.x_lo <= box.x_lo and box.x_hi <= outer.x_hi
                and outer.y_lo <= box.y_lo and box.y_hi <= outer.y_hi):
            raise MissionError(self.src, key_path, f"a box inside the field {list(outer.bounds)}",
                               list(box.bounds))
