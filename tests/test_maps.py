"""Seeded map families: deterministic, geometry as promised, and a written mission file that
load_mission reads back to the same Problem (and `ras-mav plan` plans)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ras_mav import maps
from ras_mav.mission import load_mission

ROOT = Path(__file__).resolve().parent.parent
SMALL = {"random-boxes": dict(size=10, count=15), "forest": dict(size=8, count=30),
         "corridors": dict(size=8), "maze": dict(size=6), "large": dict(size=30, count=60),
         "mission": dict(name="maze")}


def _same(a, b) -> bool:
    return (a.dynamics == b.dynamics and a.field == b.field and a.unsafe == b.unsafe
            and a.target == b.target and np.array_equal(a.x0, b.x0) and a.avoid == b.avoid
            and a.margin == b.margin)


@pytest.mark.parametrize("family", sorted(maps.FAMILIES))
def test_deterministic_and_clear(family):
    a = maps.make_map(family, 3, **SMALL[family])
    b = maps.make_map(family, 3, **SMALL[family])
    assert _same(a, b)
    assert a.state_valid(a.x0)
    assert a.unsafe
    for box in a.unsafe:
        assert not box.contains(a.x0[0], a.x0[2])


@pytest.mark.parametrize("family", ["random-boxes", "forest", "large", "corridors", "maze"])
def test_seed_changes_map(family):
    assert (maps.make_map(family, 1, **SMALL[family]).unsafe
            != maps.make_map(family, 2, **SMALL[family]).unsafe)


@pytest.mark.parametrize("family", ["random-boxes", "forest"])
def test_gap_respected(family):
    p = maps.make_map(family, 5, **SMALL[family])
    boxes = p.unsafe
    f = p.field
    for i, a in enumerate(boxes):
        assert a.x_lo >= f.x_lo + maps.GAP - 1e-12 and a.y_hi <= f.y_hi - maps.GAP + 1e-12
        assert maps.separation(a, p.target.box) >= 0.3 - 1e-12
        for b in boxes[i + 1:]:
            assert maps.separation(a, b) >= maps.GAP - 1e-12


def test_count_and_size():
    p = maps.make_map("random-boxes", 0, size=12, count=20)
    assert len(p.unsafe) == 20 and p.field.x_hi == 12
    assert p.target.box.bounds == (11, 12, 11, 12)


def test_misfit_is_a_clear_error():
    with pytest.raises(ValueError, match="could place only"):
        maps.make_map("random-boxes", 0, size=5, count=500)
    with pytest.raises(ValueError, match="unknown map family"):
        maps.make_map("nope")


@pytest.mark.parametrize("family", sorted(maps.FAMILIES))
def test_mission_file_round_trip(family, tmp_path):
    p = maps.make_map(family, 4, **SMALL[family])
    path = maps.write_mission(p, tmp_path / "m.toml", f"{family}-4", 'a "quoted" map')
    back = load_mission(path)
    assert _same(p, back.problem)
    assert back.name == f"{family}-4"


def test_lower_bound():
    p = maps.make_map("random-boxes", 0, size=20, count=5)
    # 18.5 units per axis at rest-to-rest: 1 s up to v_max, 17.5 s cruise, 1 s down.
    assert maps.lower_bound_s(p) == pytest.approx(19.5)
    assert maps.axis_rest_time_s(0.0, 0.0, 0.5, 1.0, 1.0, 1.0) == pytest.approx(2 * 0.5 ** 0.5)
    assert maps.axis_rest_time_s(0.7, 0.0, 0.5, 1.0, 1.0, 1.0) == 0.0


def test_tool_writes_a_plannable_mission(tmp_path):
    out = tmp_path / "m.toml"
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "make_map.py"), "random-boxes",
                          "--seed", "2", "--size", "8", "--count", "6", "--out", str(out)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    plan = subprocess.run([sys.executable, "-m", "ras_mav", "plan", str(out), "--out",
                           str(tmp_path / "plan.json"), "--no-figures"],
                          capture_output=True, text=True, timeout=120)
    assert plan.returncode == 0, plan.stderr + plan.stdout


def test_tool_bad_input_exits_2(tmp_path):
    out = tmp_path / "m.toml"
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "make_map.py"), "random-boxes",
                          "--size", "5", "--count", "500", "--out", str(out)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "could place only" in run.stderr
    assert not out.exists()
