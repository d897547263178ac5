"""Campaign spec files (TOML) -> a CampaignSpec, every key checked like a mission file.

    [campaign]
    name = "paper-grid"            # default: the file's stem
    mode = "plan"                  # "plan" (plan + verify) or "fly" (plan, fly a fresh SITL, judge)
    missions = ["../paper.toml"]   # relative to the spec file, then to the working directory
    planners = ["route-lp"]        # default: each mission's own planner
    repeats = 1                    # planner seeds per case (mission seed + 0 .. repeats-1)
    lockstep = true                # fly mode: lockstep SITL (the default; reproducible, fast)
    speed = 10.0                   # fly mode, lockstep = false (or faults with times): the
                                   # SITL's wall-clock speed factor
    [campaign.starts]              # exactly one of grid / random / list
    grid = [20, 20]                # cell centres ((i + 0.5) W / nx, (j + 0.5) H / ny), at rest
    # random = 500, seed = 1, speed_max = 1.0   (positions uniform, velocities in [-v, v]²)
    # list = [[x, vx, y, vy], ...]
    [[campaign.air]]               # fly mode: air levels (default: one level "calm")
    name = "moderate"
    wind_ne_mps2 = [0.2, 0.1]      # turned by 360°·k/seeds for air seed k (turn_wind = true)
    gust_mps2 = 0.2, noise_pos_m = 0.02, noise_vel_mps = 0.0, lag_s = 0.05, seeds = 3
    [[campaign.faults]]            # fly mode: link faults through the relay (default: none)
    name = "loss20"
    relay = ["both:loss=0.2"]      # `ras-mav relay --fault` items, in vehicle seconds;
                                   # [] = no relay (a level to compare against)

A bad file raises MissionError (file, key path, expected, found): one line, exit 2. Air levels
and faults are read (and checked) in plan mode too, and ignored there: one spec can be run in
either mode.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ras_mav.errors import MissionError, RasMavError
from ras_mav.mission import Mission, load_mission
from ras_mav.planning import registry

MODES = ("plan", "fly")
DEFAULT_SPEED = 10.0  # what the suite's wall-clock flights use
_CAMPAIGN_KEYS = {"name", "mode", "missions", "planners", "repeats", "speed", "lockstep",
                  "starts", "air", "faults"}
_AIR_KEYS = {"name", "wind_ne_mps2", "gust_mps2", "noise_pos_m", "noise_vel_mps", "lag_s",
             "seeds", "turn_wind"}


@dataclass(frozen=True)
class Starts:
    """Exactly one of: grid (nx, ny), random (count, seed, speed_max), list of [x, vx, y, vy]."""

    kind: str  # "grid" | "random" | "list"
    grid: tuple[int, int] = (0, 0)
    count: int = 0
    seed: int = 0
    speed_max: float = 0.0
    states: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class AirLevel:
    """Air the SITL flies in (vehicle units: m/s², m, s); one flight per seed 0..seeds-1."""

    name: str
    wind_ne_mps2: tuple[float, float] = (0.0, 0.0)
    gust_mps2: float = 0.0
    noise_pos_m: float = 0.0
    noise_vel_mps: float = 0.0
    lag_s: float = 0.0
    seeds: int = 1
    turn_wind: bool = True

    def wind_for_seed(self, seed: int) -> tuple[float, float]:
        """The wind of air seed k: the level's vector turned by 360°·k/seeds (k = 0 as given),
        so that a level's seeds blow from evenly spaced directions at the same strength."""
        n, e = self.wind_ne_mps2
        if not self.turn_wind or self.seeds <= 1 or seed % self.seeds == 0:
            return (float(n), float(e))
        a = 2.0 * math.pi * (seed % self.seeds) / self.seeds
        c, s = math.cos(a), math.sin(a)
        return (round(c * n - s * e, 12), round(s * n + c * e, 12))


CALM = AirLevel("calm")


@dataclass(frozen=True)
class FaultLevel:
    """Link faults through `ras-mav relay` (its --fault items, vehicle seconds)."""

    name: str
    relay: tuple[str, ...] = ()


NO_FAULT = FaultLevel("none")


@dataclass(frozen=True)
class CampaignSpec:
    name: str
    mode: str
    path: Path
    missions: tuple[tuple[str, Mission], ...]  # (the path as written, the loaded mission)
    planners: tuple[str, ...]  # empty: each mission's own planner
    repeats: int
    starts: Starts
    air: tuple[AirLevel, ...] = (CALM,)
    faults: tuple[FaultLevel, ...] = (NO_FAULT,)
    speed: float = DEFAULT_SPEED
    lockstep: bool = True  # fly cases on the lockstep SITL (those with timed faults: wall)
    notes: tuple[str, ...] = field(default=())


def load_spec(path: str | Path) -> CampaignSpec:
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError(src, "(file)", "an existing campaign spec", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(src, "(file)", "a readable UTF-8 TOML file", str(exc)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(src, "(syntax)", "valid TOML", str(exc)) from None
    return parse_spec(data, path)


def parse_spec(data: dict[str, Any], path: Path) -> CampaignSpec:
    r = _Keys(str(path))
    r.known(data, "", {"campaign"})
    c = data.get("campaign")
    if not isinstance(c, dict):
        raise MissionError(r.src, "campaign", "a [campaign] table", c if c else "nothing")
    r.known(c, "campaign", _CAMPAIGN_KEYS)
    name = c.get("name", path.stem)
    r.expect(isinstance(name, str) and name, "campaign.name", "a non-empty string", name)
    mode = c.get("mode", "plan")
    r.expect(mode in MODES, "campaign.mode", f"one of {list(MODES)}", mode)
    missions = _missions(r, c, path)
    planners = c.get("planners", [])
    r.expect(isinstance(planners, list) and all(isinstance(p, str) for p in planners),
             "campaign.planners", "a list of planner names", planners)
    for i, p in enumerate(planners):
        r.expect(p in registry.names(), f"campaign.planners[{i}]",
                 f"a planner among {registry.names()}", p)
    repeats = r.integer(c, "repeats", "campaign.repeats", 1, minimum=1)
    speed = r.number(c, "speed", "campaign.speed", DEFAULT_SPEED)
    r.expect(speed > 0, "campaign.speed", "a speed factor > 0", speed)
    lockstep = c.get("lockstep", True)
    r.expect(isinstance(lockstep, bool), "campaign.lockstep", "true or false", lockstep)
    notes = []
    air = tuple(_air(r, item, f"campaign.air[{i}]")
                for i, item in enumerate(r.tables(c, "air", "campaign.air"))) or (CALM,)
    faults = tuple(_fault(r, item, f"campaign.faults[{i}]")
                   for i, item in enumerate(r.tables(c, "faults", "campaign.faults"))) \
        or (NO_FAULT,)
    for what, levels in (("air", air), ("faults", faults)):
        names = [lv.name for lv in levels]
        dup = next((n for n in names if names.count(n) > 1), None)
        r.expect(dup is None, f"campaign.{what}", "levels with distinct names", dup)
    if lockstep and mode == "fly":
        from ras_mav.campaign.flight import timeless

        for fault in faults:
            if not timeless(fault.relay):
                notes.append(f"fault {fault.name!r} has times (delay, jitter, bursts or "
                             f"outages), which a wall-clock relay cannot apply in lockstep: "
                             f"its cases fly on the wall clock at speed {speed:g}")
    return CampaignSpec(name=name, mode=mode, path=path, missions=missions,
                        planners=tuple(planners), repeats=repeats,
                        starts=_starts(r, c.get("starts")), air=air, faults=faults, speed=speed,
                        lockstep=lockstep, notes=tuple(notes))


def resolve_mission_path(spec_path: Path, written: str) -> Path | None:
    """Relative to the spec file first, then to the working directory."""
    p = Path(written)
    for cand in ([p] if p.is_absolute() else [spec_path.parent / p, Path.cwd() / p]):
        if cand.is_file():
            return cand
    return None


def _missions(r: _Keys, c: dict[str, Any], path: Path) -> tuple[tuple[str, Mission], ...]:
    raw = c.get("missions")
    r.expect(raw is not None, "campaign.missions", "a list of mission files", "nothing")
    r.expect(isinstance(raw, list) and raw and all(isinstance(m, str) for m in raw),
             "campaign.missions", "a non-empty list of mission file paths", raw)
    out = []
    for i, written in enumerate(list(raw or [])):
        found = resolve_mission_path(path, written)
        r.expect(found is not None, f"campaign.missions[{i}]",
                 "an existing mission file (relative to the spec, then the working directory)",
                 written)
        assert found is not None
        out.append((written, load_mission(found)))
    return tuple(out)


def _starts(r: _Keys, t: Any) -> Starts:
    key = "campaign.starts"
    r.expect(isinstance(t, dict), key, "a [campaign.starts] table with grid, random or list",
             t if t is not None else "nothing")
    kinds = [k for k in ("grid", "random", "list") if k in t]
    r.expect(len(kinds) == 1, key, "exactly one of grid, random, list", kinds or "none")
    kind = kinds[0]
    r.known(t, key, {"grid"} if kind == "grid" else {"list"} if kind == "list"
            else {"random", "seed", "speed_max"})
    if kind == "grid":
        g = t["grid"]
        r.expect(isinstance(g, list) and len(g) == 2
                 and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in g),
                 f"{key}.grid", "[nx, ny] with two whole numbers > 0", g)
        return Starts("grid", grid=(g[0], g[1]))
    if kind == "random":
        count = r.integer(t, "random", f"{key}.random", 0, minimum=1)
        seed = r.integer(t, "seed", f"{key}.seed", 0, minimum=0)
        vmax = r.number(t, "speed_max", f"{key}.speed_max", 0.0)
        r.expect(vmax >= 0, f"{key}.speed_max", "a speed >= 0", vmax)
        return Starts("random", count=count, seed=seed, speed_max=vmax)
    raw = t["list"]
    r.expect(isinstance(raw, list) and raw, f"{key}.list", "a non-empty list of [x, vx, y, vy]",
             raw)
    states = []
    for i, s in enumerate(raw):
        r.expect(isinstance(s, list) and len(s) == 4 and all(_finite(v) for v in s),
                 f"{key}.list[{i}]", "[x, vx, y, vy] with four finite numbers", s)
        states.append((float(s[0]), float(s[1]), float(s[2]), float(s[3])))
    return Starts("list", states=tuple(states))


def _air(r: _Keys, t: dict[str, Any], key: str) -> AirLevel:
    r.known(t, key, _AIR_KEYS)
    name = t.get("name")
    r.expect(isinstance(name, str) and name, f"{key}.name", "a non-empty string",
             name if name is not None else "nothing")
    wind = t.get("wind_ne_mps2", [0.0, 0.0])
    r.expect(isinstance(wind, list) and len(wind) == 2 and all(_finite(v) for v in wind),
             f"{key}.wind_ne_mps2", "[north, east] in m/s²", wind)
    values = {k: r.number(t, k, f"{key}.{k}", 0.0)
              for k in ("gust_mps2", "noise_pos_m", "noise_vel_mps", "lag_s")}
    for k, v in values.items():
        r.expect(v >= 0, f"{key}.{k}", "a number >= 0", v)
    turn = t.get("turn_wind", True)
    r.expect(isinstance(turn, bool), f"{key}.turn_wind", "true or false", turn)
    return AirLevel(name=str(name), wind_ne_mps2=(float(wind[0]), float(wind[1])),
                    seeds=r.integer(t, "seeds", f"{key}.seeds", 1, minimum=1), turn_wind=turn,
                    **values)


def _fault(r: _Keys, t: dict[str, Any], key: str) -> FaultLevel:
    r.known(t, key, {"name", "relay"})
    name = t.get("name")
    r.expect(isinstance(name, str) and name, f"{key}.name", "a non-empty string",
             name if name is not None else "nothing")
    items = t.get("relay")
    r.expect(isinstance(items, list) and all(isinstance(i, str) for i in items),
             f"{key}.relay", 'a list of relay faults ("both:loss=0.2"; [] = a direct link)',
             items if items is not None else "nothing")
    from ras_mav.relay import parse_faults  # the relay's own grammar, one parser for both

    try:
        parse_faults(list(items or []))
    except RasMavError as exc:
        raise MissionError(r.src, f"{key}.relay", "faults as `ras-mav relay --fault` takes them",
                           str(exc)) from None
    return FaultLevel(name=str(name), relay=tuple(str(i) for i in items or []))


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class _Keys:
    """Checks that raise MissionError with the spec file and the full key path."""

    def __init__(self, src: str) -> None:
        self.src = src

    def expect(self, ok: Any, key_path: str, expected: str, found: Any) -> None:
        if not ok:
            raise MissionError(self.src, key_path, expected, found)

    def known(self, t: dict[str, Any], where: str, keys: set[str]) -> None:
        for k in t:
            if k not in keys:
                raise MissionError(self.src, f"{where}.{k}" if where else k,
                                   f"one of the keys {sorted(keys)}", f"unknown key {k!r}")

    def tables(self, t: dict[str, Any], key: str, key_path: str) -> list[dict[str, Any]]:
        raw = t.get(key, [])
        self.expect(isinstance(raw, list) and all(isinstance(i, dict) for i in raw), key_path,
                    f"an array of tables [[{key_path}]]", raw)
        return raw

    def number(self, t: dict[str, Any], key: str, key_path: str, default: float) -> float:
        v = t.get(key, default)
        self.expect(_finite(v), key_path, "a finite number", v)
        return float(v)

    def integer(self, t: dict[str, Any], key: str, key_path: str, default: int,
                minimum: int) -> int:
        v = t.get(key, default)
        self.expect(isinstance(v, int) and not isinstance(v, bool) and v >= minimum, key_path,
                    f"a whole number >= {minimum}", v)
        return int(v)
