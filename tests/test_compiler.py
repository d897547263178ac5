"""Compiler: exact resampling, frame mapping, time stretch, writers and `ras-mav compile`."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ras_mav.compiler import (
    compile_plan,
    field_states_at,
    ned_track_to_field,
    plan_needs,
    stretch_factor,
)
from ras_mav.frames import FieldFrame
from ras_mav.planning import solve_mission
from ras_mav.setpoints import DEFAULT_TYPE_MASK, TYPE_MASKS, VehicleLimits
from ras_mav.verify import simulate
from tests.conftest import run_cli


@pytest.fixture(scope="module")
def paper_plan(paper_mission):
    result = solve_mission(paper_mission)
    assert result.plan is not None
    return result.plan


def test_setpoints_at_50hz_match_the_exact_plan(paper_plan):
    """every sample time of the plan is a setpoint, equal to the plan's state there."""
    frame = FieldFrame()
    s = compile_plan(paper_plan, frame)
    assert s.rate_hz == 50 and s.stretch == 1.0 and s.type_mask == DEFAULT_TYPE_MASK
    assert np.allclose(np.diff(s.t_s), 0.02)
    every = round(paper_plan.tau_s * 50)  # 5 setpoints per plan step
    at_samples = slice(0, paper_plan.n_steps * every + 1, every)
    field = ned_track_to_field(frame, s.pos_ned_m[at_samples], s.vel_ned_mps[at_samples])
    assert np.max(np.abs(field - paper_plan.states)) < 1e-9
    assert np.allclose(s.pos_ned_m[:, 2], -frame.alt_m)
    # between samples: the exact parabola, checked against a fine re-simulation
    fine_inputs = np.repeat(paper_plan.inputs, every, axis=0)
    fine = simulate(paper_plan.tau_s / every, paper_plan.x0, fine_inputs)
    got = ned_track_to_field(frame, s.pos_ned_m[: len(fine)], s.vel_ned_mps[: len(fine)])
    assert np.max(np.abs(got - fine)) < 1e-9
    assert np.allclose(s.acc_ned_mps2[:-1, [1, 0]], np.repeat(paper_plan.inputs, every,
                                                               axis=0)[: len(s) - 1])
    assert np.all(s.acc_ned_mps2[-1] == 0) and np.max(np.abs(s.vel_ned_mps[-1])) <= 1e-6


@pytest.mark.parametrize("x_axis,y_axis", [("east", "north"), ("north", "east"),
                                           ("south", "east"), ("west", "south")])
def test_frame_mapping_round_trips(paper_plan, x_axis, y_axis):
    """scale, origin, axis swap and altitude map onto NED and back."""
    frame = FieldFrame(m_per_unit=2.5, origin_ned_m=(10.0, -4.0), x_axis=x_axis,
                       y_axis=y_axis, alt_m=7.0)
    s = compile_plan(paper_plan, frame)
    assert np.allclose(s.pos_ned_m[:, 2], -7.0)
    p0 = frame.to_ned(paper_plan.x0[[0, 2]])
    assert np.allclose(s.pos_ned_m[0], p0)
    back = ned_track_to_field(frame, s.pos_ned_m, s.vel_ned_mps)
    pos, vel, _ = field_states_at(paper_plan, s.t_s)
    assert np.allclose(back[:, [0, 2]], pos) and np.allclose(back[:, [1, 3]], vel)
    speed = np.max(np.abs(s.vel_ned_mps[:, :2]))
    assert speed == pytest.approx(2.5 * np.max(np.abs(paper_plan.states[:, [1, 3]])))


def test_time_stretch_when_limits_are_lower(paper_plan):
    """lower limits stretch time uniformly: same path, v / s, a / s², and a note."""
    frame = FieldFrame(m_per_unit=2.0)  # needs 2 m/s and 2 m/s² per axis
    limits = VehicleLimits(accel_max_mps2=1.0, speed_max_mps=1.5)
    s = compile_plan(paper_plan, frame, limits)
    v_need, a_need = plan_needs(paper_plan, frame)
    assert v_need > 1.5 or a_need > 1.0
    assert s.stretch == pytest.approx(max(1.0, v_need / 1.5, np.sqrt(a_need / 1.0)))
    assert np.max(np.abs(s.vel_ned_mps)) <= 1.5 + 1e-9
    assert np.max(np.abs(s.acc_ned_mps2)) <= 1.0 + 1e-9
    assert s.duration_s == pytest.approx(paper_plan.duration_s * s.stretch, abs=0.02)
    assert s.notes and "stretched" in s.notes[0]
    base = compile_plan(paper_plan, frame)
    assert np.allclose(s.pos_ned_m[-1], base.pos_ned_m[-1])
    # the same path: every stretched setpoint lies on the unstretched plan at t / s
    pos, _, _ = field_states_at(paper_plan, s.t_s / s.stretch)
    assert np.allclose(frame.to_ned(pos), s.pos_ned_m)
    assert stretch_factor(paper_plan, frame, VehicleLimits(10.0, 10.0)) == 1.0


def test_type_masks_are_the_documented_ones():
    assert TYPE_MASKS["position+velocity+acceleration"] == 0x0C00
    assert TYPE_MASKS["velocity+acceleration"] == 0x0C07
    assert TYPE_MASKS["position"] == 0x0DF8 and TYPE_MASKS["velocity"] == 0x0DC7


def test_compile_cli_writes_csv_and_json(tmp_path, paper_plan, paper_path):
    plan_path = paper_plan.write(tmp_path / "plan.json")
    out_csv = tmp_path / "sp.csv"
    r = run_cli("compile", str(plan_path), "--mission", str(paper_path), "--out", str(out_csv))
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == paper_plan.n_steps * 5 + 1 and rows[0]["type_mask"] == "0x0C00"
    out_json = tmp_path / "sp.json"
    r = run_cli("compile", str(plan_path), "--mission", str(paper_path), "--out",
                str(out_json), "--rate", "20", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(out_json.read_text())
    assert data["rate_hz"] == 20 and data["type_mask"] == 0x0C00
    assert json.loads(r.stdout)["setpoints"] == len(data["t_s"])


def test_compile_cli_bad_input_is_one_line(tmp_path, paper_plan, paper_path):
    """a plan for another mission, a bad rate, a missing file: one line, exit 2, no file."""
    other = paper_plan.to_dict()
    other["mission"] = "maze"
    plan_path = tmp_path / "other.json"
    plan_path.write_text(json.dumps(other))
    out = tmp_path / "never.csv"
    for args in (["compile", str(plan_path), "--mission", str(paper_path), "--out", str(out)],
                 ["compile", str(tmp_path / "none.json"), "--mission", str(paper_path)],
                 ["compile", str(paper_plan.write(tmp_path / "p.json")), "--mission",
                  str(paper_path), "--rate", "-5", "--out", str(out)]):
        r = run_cli(*args)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists()
