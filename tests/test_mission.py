"""Mission files: the shipped ones load; each malformed one gets one line naming the key."""

from pathlib import Path

import numpy as np
import pytest
from conftest import MISSIONS, run_cli

from ras_mav.errors import MissionError
from ras_mav.mission import load_mission

CORPUS = Path(__file__).parent / "corpus" / "missions"
BAD = sorted(CORPUS.glob("*.toml"))


def expected_key(path: Path) -> str:
    first = path.read_bytes().split(b"\n", 1)[0].decode("utf-8", "replace")
    return first.split("expect:", 1)[1].strip() if "expect:" in first else "(file)"


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_missions_load(path):
    m = load_mission(path)
    assert m.problem.state_valid(m.problem.x0)
    assert m.name


def test_paper_mission_has_the_papers_numbers(paper_mission):
    p = paper_mission.problem
    assert p.dynamics.tau_s == 0.1 and p.dynamics.u_max == 1 and p.dynamics.v_max == 1
    assert [b.bounds for b in p.unsafe] == [(1, 2, 1, 2), (1, 2, 3, 5), (3, 4, 1, 2),
                                            (3, 4, 2.5, 3.5)]
    assert p.target.box.bounds == (4, 5, 4, 5) and p.target.v_tol == 0.1
    assert np.array_equal(p.x0, [0.5, 0, 0.5, 0])
    assert paper_mission.frame.m_per_unit == 1 and paper_mission.frame.alt_m == 2


def test_defaults_fill_an_almost_empty_file(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text("[start]\nx = 0.5\ny = 0.5\n")
    m = load_mission(f)
    assert m.name == "tiny" and m.problem.unsafe == () and m.frame.rate_hz == 50
    assert not m.frame.explicit


def test_corpus_is_large_enough():
    assert len(BAD) >= 30


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_malformed_mission_names_the_key(path):
    with pytest.raises(MissionError) as info:
        load_mission(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    assert f": {expected_key(path)}:" in message


@pytest.mark.parametrize("path", BAD[:12], ids=lambda p: p.stem)
def test_cli_exits_2_with_one_line_and_no_traceback(path, tmp_path):
    out = tmp_path / "out"
    r = run_cli("plan", str(path), "--out", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert expected_key(path) in lines[0] and str(path) in lines[0]
    assert not out.exists()  # nothing half-written


def test_per_planner_tables_feed_that_planner(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('[planner]\nname = "rrt-paper"\nseed = 4\n[planner.rrt-paper]\nkp = 3.0\n'
                 '[start]\nx = 0.5\ny = 0.5\n')
    cfg = load_mission(f).planner
    assert cfg.params.kp == 3.0 and cfg.params_for("rrt-paper").kp == 3.0 and cfg.seed == 4
    f.write_text('[planner]\nname = "rrt-paper"\nkp = 2.5\n[start]\nx = 0.5\ny = 0.5\n')
    assert load_mission(f).planner.params.kp == 2.5
