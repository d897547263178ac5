"""Each verifier check fails on a hand-made trajectory built to break it, and only then."""

import numpy as np
import pytest

from ras_mav.model import AvoidStrength, DoubleIntegrator
from ras_mav.plan import Plan
from ras_mav.verify import verify

DYN = DoubleIntegrator()


def make_plan(x0, inputs, reach_index=None):
    x0 = np.asarray(x0, float)
    inputs = np.asarray(inputs, float).reshape(-1, 2)
    states = DYN.rollout(x0, inputs)
    return Plan(0.1, x0, inputs, states, 0 if reach_index is None else reach_index, "hand")


def failed(verdict):
    return {n for n, c in verdict.checks.items() if not c.ok}


def test_a_plan_at_rest_in_the_target_passes(paper_problem):
    x0 = [4.5, 0, 4.5, 0]
    v = verify(paper_problem.with_start(x0), make_plan(x0, np.zeros((3, 2))))
    assert v.ok and failed(v) == set()


def test_states_check_catches_a_doctored_state(paper_problem):
    x0 = [4.5, 0, 4.5, 0]
    plan = make_plan(x0, np.zeros((3, 2)))
    plan.states[2, 0] += 0.01
    v = verify(paper_problem.with_start(x0), plan)
    assert failed(v) == {"states"} and v.checks["states"].first_step == 2


def test_states_check_catches_a_plan_for_another_start(paper_problem):
    plan = make_plan([4.5, 0, 4.5, 0], np.zeros((3, 2)))
    v = verify(paper_problem, plan)  # the mission starts at (0.5, 0.5)
    assert "states" in failed(v)


def test_domain_fails_when_the_path_leaves_the_field(paper_problem):
    x0 = [0.05, -0.9, 0.5, 0.0]
    plan = make_plan(x0, [[1.0, 0.0]] * 9)
    v = verify(paper_problem.with_start(x0), plan)
    assert "domain" in failed(v)
    assert v.checks["domain"].first_step == 0  # between samples 0 and 1 it crosses x = 0


def test_avoid_samples_fails_on_a_sample_in_a_box(paper_problem):
    x0 = [0.9, 1.0, 1.5, 0.0]
    plan = make_plan(x0, [[0.0, 0.0]] * 3)
    v = verify(paper_problem.with_start(x0), plan)
    assert {"avoid_samples", "avoid_between"} <= failed(v)
    assert v.checks["avoid_samples"].first_step == 1
    assert v.min_clearance == 0.0


def test_avoid_between_fails_on_a_corner_cut_with_all_samples_outside(paper_problem):
    x0 = [0.97, 0.9, 1.06, -0.9]
    plan = make_plan(x0, [[0.0, 0.0]])
    v = verify(paper_problem.with_start(x0), plan)
    assert v.checks["avoid_samples"].ok
    assert not v.checks["avoid_between"].ok and v.checks["avoid_between"].first_step == 0
    assert v.min_clearance_samples > 0 and v.min_clearance == 0.0
    # The paper's literal spec (samples only) does not require the between-samples check.
    sample_problem = paper_problem.with_start(x0)
    from dataclasses import replace

    v2 = verify(replace(sample_problem, avoid=AvoidStrength.SAMPLE), plan)
    assert "avoid_between" not in v2.required


def test_u_bound_fails_above_u_max(paper_problem):
    x0 = [4.5, 0, 4.5, 0]
    plan = make_plan(x0, [[0.0, 0.0], [1.5, 0.0], [-1.5, 0.0]])
    v = verify(paper_problem.with_start(x0), plan)
    assert "u_bound" in failed(v) and v.checks["u_bound"].first_step == 1


def test_v_bound_fails_above_v_max(paper_problem):
    x0 = [0.2, 1.0, 0.5, 0.0]
    plan = make_plan(x0, [[1.0, 0.0]])
    v = verify(paper_problem.with_start(x0), plan)
    assert "v_bound" in failed(v) and v.checks["v_bound"].first_step == 1


def test_reach_fails_when_the_target_is_never_entered(paper_problem):
    x0 = [0.5, 0, 0.5, 0]
    v = verify(paper_problem.with_start(x0), make_plan(x0, np.zeros((5, 2))))
    assert {"reach", "stay"} <= failed(v)


def test_reach_fails_when_the_plan_misstates_its_reach_index(paper_problem):
    x0 = [4.5, 0, 4.5, 0]
    v = verify(paper_problem.with_start(x0), make_plan(x0, np.zeros((3, 2)), reach_index=2))
    assert failed(v) == {"reach"}


def test_stay_fails_when_the_vehicle_drifts_out(paper_problem):
    x0 = [4.95, 0.1, 4.5, 0.0]
    v = verify(paper_problem.with_start(x0), make_plan(x0, np.zeros((8, 2))))
    assert "stay" in failed(v)
    # x = 4.95 + 0.01 k: on the edge at k = 5, out of the box just after it.
    assert v.checks["stay"].first_step == 5


def test_stay_fails_when_not_at_rest(paper_problem):
    x0 = [4.5, 0.05, 4.5, 0.0]
    v = verify(paper_problem.with_start(x0), make_plan(x0, np.zeros((3, 2))))
    assert failed(v) == {"stay"} and "not at rest" in v.checks["stay"].detail


@pytest.mark.parametrize("check", ["domain", "avoid_samples", "u_bound", "v_bound"])
def test_first_violation_is_reported_with_its_time(paper_problem, check):
    cases = {
        "domain": ([0.05, -0.9, 0.5, 0.0], [[1.0, 0.0]] * 9),
        "avoid_samples": ([0.9, 1.0, 1.5, 0.0], [[0.0, 0.0]] * 3),
        "u_bound": ([4.5, 0, 4.5, 0], [[0.0, 0.0], [1.5, 0.0], [-1.5, 0.0]]),
        "v_bound": ([0.2, 1.0, 0.5, 0.0], [[1.0, 0.0]]),
    }
    x0, u = cases[check]
    v = verify(paper_problem.with_start(x0), make_plan(x0, u))
    c = v.checks[check]
    assert c.first_time_s == pytest.approx(c.first_step * 0.1)
    assert v.first_violation is not None
