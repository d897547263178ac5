"""plan.json: round trip, and a corpus of malformed files each named by key, exit 2."""

from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from ras_mav.errors import PlanFormatError
from ras_mav.plan import Plan
from ras_mav.planning import solve_mission

CORPUS = Path(__file__).parent / "corpus" / "plans"
BAD = sorted(CORPUS.glob("*.json"))


def test_round_trip_is_exact(tmp_path, paper_mission):
    plan = solve_mission(paper_mission, planner="rrt-paper", seed=2).plan
    back = Plan.read(plan.write(tmp_path / "plan.json"))
    assert np.array_equal(back.inputs, plan.inputs) and np.array_equal(back.states, plan.states)
    assert (back.reach_index, back.seed, back.planner, back.mission) == \
        (plan.reach_index, 2, "rrt-paper", "paper")
    assert not list(tmp_path.glob(".plan.json.*"))  # no temporary file left behind


def test_corpus_is_large_enough():
    assert len(BAD) >= 10


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_malformed_plan_is_named_by_key(path):
    expect = path.with_suffix(".expect").read_text().strip()
    with pytest.raises(PlanFormatError) as info:
        Plan.read(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path)) and expect in msg


@pytest.mark.parametrize("path", BAD[:6], ids=lambda p: p.stem)
def test_cli_verify_exits_2_on_a_malformed_plan(path, paper_path):
    r = run_cli("verify", str(path), "--mission", str(paper_path))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and str(path) in r.stderr
