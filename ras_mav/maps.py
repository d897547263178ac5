"""Seeded map families -> Problem values, for tests, benchmarks and campaigns (issue 14).

Every family is a function `(seed, size, count) -> Problem`; the same arguments give the same
map. Fields are square, [0, size]², 1 m per unit; the start is (0.5, 0.5) at rest and the
target the far 1×1 corner [size-1, size]² (the maze: its far cell). Random boxes keep a
minimum gap `gap` from each other and from the field's edges, so that with the default
gap 0.3 the 0.1 clearance margin always leaves a passage (the inflated boxes never touch),
and keep the start's and the target's neighbourhoods clear.

    random-boxes  boxes of side 0.5-2.0 × min(size, 25)/25, at least `gap` apart (the
                  scale saturates at 25 so that 50 × 50 with 300 and 100 × 100 with 1000
                  boxes fit: 0.5-2 m obstacles on a big field)
    forest        many small boxes (side 0.2-0.5), at least `gap` apart
    corridors     horizontal walls across the field, each with one door; serpentine
    maze          a perfect maze (randomised depth-first search) of thin walls on a grid
    large         random-boxes on a big field (default 100 × 100, 1000 boxes)
    mission       an existing mission file from missions/ (`--name paper`)
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ras_mav.model import AvoidStrength, Box, DoubleIntegrator, Problem, Target

MARGIN = 0.1  # the clearance the generated missions ask the planners to keep
GAP = 0.3  # smallest distance between random boxes (> 2 × MARGIN, so a passage remains)
START_XY = (0.5, 0.5)
_CLEAR = 0.3  # boxes keep at least this far from the start point and from the target box
_ATTEMPTS_PER_BOX = 400
MISSIONS_DIR = Path(__file__).resolve().parents[1] / "missions"


@dataclass(frozen=True)
class MapArgs:
    """What a family needs; unused fields are ignored by a family (documented per family)."""

    seed: int = 0
    size: float = 0.0  # field side (units); 0 = the family's default
    count: int = -1  # number of boxes; -1 = the family's default
    gap: float = GAP
    name: str = "paper"  # family "mission": the mission file's stem
    side: tuple[float, float] = (0.0, 0.0)  # random boxes' side range; (0, 0) = default


def _problem(size: float, boxes: list[Box], target: Box | None = None) -> Problem:
    tgt = target or Box(size - 1.0, size, size - 1.0, size)
    return Problem(DoubleIntegrator(0.1, 1.0, 1.0), Box(0.0, size, 0.0, size), tuple(boxes),
                   Target(tgt, 0.1), np.array([START_XY[0], 0.0, START_XY[1], 0.0]),
                   AvoidStrength.CONTINUOUS, MARGIN)


def separation(a: Box, b: Box) -> float:
    """Chebyshev-style gap between two boxes: the larger of the per-axis gaps (<= 0: overlap)."""
    return max(a.x_lo - b.x_hi, b.x_lo - a.x_hi, a.y_lo - b.y_hi, b.y_lo - a.y_hi)


def place_boxes(seed: int, size: float, count: int, side_lo: float, side_hi: float,
                gap: float) -> list[Box]:
    """`count` boxes of sides in [side_lo, side_hi], pairwise >= gap apart, >= gap inside the
    field, clear of the start and the target corner. Raises ValueError if they do not fit."""
    rng = np.random.default_rng(seed)
    target = Box(size - 1.0, size, size - 1.0, size)
    start = Box(START_XY[0], START_XY[0], START_XY[1], START_XY[1])
    cell = max(side_hi + gap, 1e-9)  # a uniform grid of buckets: only neighbours are checked
    buckets: dict[tuple[int, int], list[Box]] = {}
    boxes: list[Box] = []
    attempts = 0
    while len(boxes) < count:
        attempts += 1
        if attempts > _ATTEMPTS_PER_BOX * max(count, 1):
            raise ValueError(f"could place only {len(boxes)} of {count} boxes of side "
                             f"{side_lo:g}-{side_hi:g} at least {gap:g} apart in a "
                             f"{size:g} x {size:g} field")
        w, h = rng.uniform(side_lo, side_hi, 2)
        x, y = rng.uniform(gap, size - gap - w), rng.uniform(gap, size - gap - h)
        box = Box(float(x), float(x + w), float(y), float(y + h))
        if (separation(box, target) < _CLEAR or separation(box, start) < _CLEAR + MARGIN):
            continue
        ci, cj = int(box.x_lo // cell), int(box.y_lo // cell)
        near = (b for di in (-1, 0, 1) for dj in (-1, 0, 1)
                for b in buckets.get((ci + di, cj + dj), ()))
        if any(separation(box, b) < gap for b in near):
            continue
        boxes.append(box)
        buckets.setdefault((ci, cj), []).append(box)
    return boxes


def random_boxes(a: MapArgs) -> Problem:
    """Boxes of side 0.5-2.0 × min(size, 25)/25 (default 20 × 20, 100 boxes)."""
    size = a.size or 20.0
    count = 100 if a.count < 0 else a.count
    unit = min(size, 25.0) / 25.0
    lo, hi = a.side if a.side[1] > 0 else (0.5 * unit, 2.0 * unit)
    return _problem(size, place_boxes(a.seed, size, count, lo, hi, a.gap))


def forest(a: MapArgs) -> Problem:
    """Many small boxes, side 0.2-0.5 (default 20 × 20, size² / 2 trees)."""
    size = a.size or 20.0
    count = int(size * size / 2) if a.count < 0 else a.count
    return _problem(size, place_boxes(a.seed, size, count, 0.2, 0.5, a.gap))


def large(a: MapArgs) -> Problem:
    """random-boxes on a big field: default 100 × 100 with 1000 boxes."""
    size = a.size or 100.0
    return random_boxes(MapArgs(a.seed, size, 1000 if a.count < 0 else a.count, a.gap,
                                side=a.side))


def corridors(a: MapArgs) -> Problem:
    """`count` horizontal walls (thickness 0.2) spanning the field, each with one door of
    width 1.0 at a seeded place, alternating sides' halves so the route weaves (default
    10 × 10, size/2 - 1 walls)."""
    size = a.size or 10.0
    n = max(int(size / 2) - 1, 1) if a.count < 0 else a.count
    rng = np.random.default_rng(a.seed)
    thick, door = 0.2, 1.0
    pitch = size / (n + 1)
    if pitch < thick + 4 * MARGIN + 0.4:
        raise ValueError(f"{n} walls do not fit in a {size:g} field (pitch {pitch:.2f})")
    boxes: list[Box] = []
    for i in range(n):
        y = pitch * (i + 1) - thick / 2
        half = (0.0, size / 2 - door) if i % 2 else (size / 2, size - door)
        x0 = float(rng.uniform(*half))
        if x0 > 0:
            boxes.append(Box(0.0, x0, y, y + thick))
        if x0 + door < size:
            boxes.append(Box(x0 + door, size, y, y + thick))
    return _problem(size, boxes)


def maze(a: MapArgs) -> Problem:
    """A perfect maze on a grid of 1.5-unit cells with walls 0.2 thick (default 9 × 9);
    the target is the far corner cell's inside."""
    cell, thick = 1.5, 0.2
    size = a.size or 9.0
    n = int(size / cell)
    if n < 2:
        raise ValueError(f"a maze needs a field of at least {2 * cell:g}, found {size:g}")
    size = n * cell
    rng = np.random.default_rng(a.seed)
    open_walls = _carve(n, rng)
    half = thick / 2
    boxes: list[Box] = []
    for i in range(n - 1):  # vertical wall lines at x = (i+1) cell, merged into runs
        x = (i + 1) * cell
        for j0, j1 in _runs([((i, j), (i + 1, j)) not in open_walls for j in range(n)]):
            boxes.append(Box(x - half, x + half, j0 * cell, j1 * cell))
    for j in range(n - 1):  # horizontal wall lines at y = (j+1) cell
        y = (j + 1) * cell
        for i0, i1 in _runs([((i, j), (i, j + 1)) not in open_walls for i in range(n)]):
            boxes.append(Box(i0 * cell, i1 * cell, y - half, y + half))
    lo = size - cell + half
    return _problem(size, boxes, Box(lo, size, lo, size))


def _carve(n: int, rng: np.random.Generator) -> set[tuple[tuple[int, int], tuple[int, int]]]:
    """Randomised depth-first search: the set of opened walls, each as (cell, cell) sorted."""
    seen = {(0, 0)}
    stack = [(0, 0)]
    opened: set[tuple[tuple[int, int], tuple[int, int]]] = set()
    while stack:
        i, j = stack[-1]
        nbrs = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= i + di < n and 0 <= j + dj < n and (i + di, j + dj) not in seen]
        if not nbrs:
            stack.pop()
            continue
        nxt = nbrs[int(rng.integers(len(nbrs)))]
        opened.add((min((i, j), nxt), max((i, j), nxt)))
        seen.add(nxt)
        stack.append(nxt)
    return opened


def _runs(closed: list[bool]) -> list[tuple[int, int]]:
    """[start, end) of each maximal run of closed wall segments."""
    out: list[tuple[int, int]] = []
    start: int | None = None
    for k, c in enumerate([*closed, False]):
        if c and start is None:
            start = k
        elif not c and start is not None:
            out.append((start, k))
            start = None
    return out


def mission(a: MapArgs) -> Problem:
    """An existing mission file from missions/ by name (seed, size and count are ignored)."""
    from ras_mav.mission import load_mission

    return load_mission(MISSIONS_DIR / f"{a.name}.toml").problem


FAMILIES: dict[str, Callable[[MapArgs], Problem]] = {
    "random-boxes": random_boxes,
    "forest": forest,
    "corridors": corridors,
    "maze": maze,
    "large": large,
    "mission": mission,
}


def make_map(family: str, seed: int = 0, size: float = 0.0, count: int = -1,
             gap: float = GAP, name: str = "paper",
             side: tuple[float, float] = (0.0, 0.0)) -> Problem:
    """The family's map for these arguments; ValueError names a bad family or a misfit."""
    if family not in FAMILIES:
        raise ValueError(f"unknown map family {family!r}; expected one of {sorted(FAMILIES)}")
    return FAMILIES[family](MapArgs(seed, float(size), int(count), float(gap), name,
                                     (float(side[0]), float(side[1]))))


def _interval(lo: float, hi: float) -> str:
    return f"[{lo!r}, {hi!r}]"


def mission_toml(problem: Problem, name: str, description: str = "", seed: int = 0) -> str:
    """A mission file that `load_mission` reads back to the same Problem (floats by repr)."""
    d, f, t = problem.dynamics, problem.field, problem.target
    x0 = [float(v) for v in problem.x0]
    lines = [f"name = {_quote(name)}", f"description = {_quote(description)}", "",
             "[dynamics]", f"tau_s = {d.tau_s!r}", f"u_max = {d.u_max!r}",
             f"v_max = {d.v_max!r}", "", "[field]", f"x = {_interval(f.x_lo, f.x_hi)}",
             f"y = {_interval(f.y_lo, f.y_hi)}", ""]
    for b in problem.unsafe:
        lines += ["[[unsafe]]", f"x = {_interval(b.x_lo, b.x_hi)}",
                  f"y = {_interval(b.y_lo, b.y_hi)}", ""]
    lines += ["[target]", f"x = {_interval(t.box.x_lo, t.box.x_hi)}",
              f"y = {_interval(t.box.y_lo, t.box.y_hi)}", f"v_tol = {t.v_tol!r}", "",
              "[start]", f"x = {x0[0]!r}", f"y = {x0[2]!r}", f"vx = {x0[1]!r}",
              f"vy = {x0[3]!r}", "", "[avoid]", f'strength = "{problem.avoid.value}"',
              f"margin = {float(problem.margin)!r}", "", "[planner]", f"seed = {seed}", "",
              "[frame]", "m_per_unit = 1.0", ""]
    return "\n".join(lines)


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_mission(problem: Problem, path: str | Path, name: str, description: str = "",
                  seed: int = 0) -> Path:
    """Write the mission file atomically (never half-written)."""
    path = Path(path)
    text = mission_toml(problem, name, description, seed)
    fd, tmp = tempfile.mkstemp(dir=path.parent or Path("."), prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def lower_bound_s(problem: Problem) -> float:
    """Obstacle-free minimum time from x0 to rest in the target, per axis (the slower axis):
    bang-bang with |u| <= u_max and |v| <= v_max, to the nearest point of the target box."""
    d = problem.dynamics
    b = problem.target.box
    out = 0.0
    for p, v, lo, hi in ((problem.x0[0], problem.x0[1], b.x_lo, b.x_hi),
                         (problem.x0[2], problem.x0[3], b.y_lo, b.y_hi)):
        out = max(out, axis_rest_time_s(float(p), float(v), lo, hi, d.u_max, d.v_max))
    return out


def axis_rest_time_s(p: float, v: float, lo: float, hi: float, u_max: float,
                     v_max: float) -> float:
    """Least time for a 1-D double integrator at (p, v) to be at rest anywhere in [lo, hi]."""
    stop = p + v * abs(v) / (2 * u_max)  # where full braking ends
    t_brake = abs(v) / u_max
    if lo <= stop <= hi:
        return t_brake
    goal = lo if stop < lo else hi
    s = 1.0 if goal > stop else -1.0
    # Move toward goal: velocity w along s; from v (signed along s: vs) to rest at distance D.
    vs, dist = s * v, s * (goal - p)
    return _rest_to_rest_time(vs, dist, u_max, v_max)


def _rest_to_rest_time(vs: float, dist: float, u_max: float, v_max: float) -> float:
    """Least time from speed vs (along the motion, may be < 0) at 0 to rest at dist > 0."""
    # Accelerate to peak w, cruise if w hits v_max, brake to 0.
    # Distance with peak w (w >= max(vs, 0)): (w² - vs²)/(2u) + w²/(2u).
    w2 = (2 * u_max * dist + vs * vs) / 2
    w = math.sqrt(max(w2, 0.0))
    if w <= v_max:
        return (w - vs) / u_max + w / u_max
    d_ramp = (v_max * v_max - vs * vs) / (2 * u_max) + v_max * v_max / (2 * u_max)
    return (v_max - vs) / u_max + v_max / u_max + (dist - d_ramp) / v_max
