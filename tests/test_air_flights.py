"""Issue 13 in flight, judged by the SITL's truth: short seeded flights of the default (robust)
flight in light and moderate air hold the spec; in strong air the vehicle stays out of every
box (it holds or aborts with a one-line reason); a gust pulse makes the flight replan, and
the replan is logged on /plan/replan. Lockstep flights on the default (PX4-like) SITL:
deterministic and not sensitive to the machine's load."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from ras_mav.campaign.flight import AirSample, FlightRequest, fly
from ras_mav.campaign.truth import judge_truth
from ras_mav.mission import load_mission
from ras_mav.planning import solve_mission
from ras_mav.record import schemas
from ras_mav.record.reader import open_flight
from ras_mav.robust import AIR_LEVELS
from tests.conftest import MISSIONS

SPEED = 10.0  # unused in lockstep


def _mission(tmp_path: Path):
    text = (MISSIONS / "paper-framed.toml").read_text()
    text = text.replace("stay_s = 3.0", "stay_s = 1.5").replace("seed = 1\n",
                                                                'seed = 1\nname = "route-lp"\n')
    (tmp_path / "m.toml").write_text(text)
    m = load_mission(tmp_path / "m.toml")
    return m


def _air(level: str, seed: int) -> AirSample:
    a = AIR_LEVELS[level]
    return AirSample(wind_ne_mps2=a.wind_ne_mps2, gust_mps2=a.gust_mps2,
                     noise_pos_m=a.noise_pos_m, lag_s=a.lag_s, seed=seed)


def _fly(tmp_path: Path, air: AirSample, start=(0.5, 2.5), sitl_args: tuple[str, ...] = ()):
    m = _mission(tmp_path)
    m = dataclasses.replace(m, problem=m.problem.with_start([start[0], 0.0, start[1], 0.0]))
    plan = solve_mission(m).plan
    assert plan is not None
    req = FlightRequest(m, plan, air, (), SPEED, True, tmp_path / "f.mcap",
                        tmp_path / "truth.csv", tmp_path / "pids", sitl_args)
    out = fly(req)
    return m, out, judge_truth(req.truth_csv, m), req.log


@pytest.mark.parametrize("level", ["light", "moderate"])
def test_default_flight_holds_the_spec_by_the_truth(tmp_path, level):
    m, out, truth, _ = _fly(tmp_path, _air(level, 1))
    assert out.ok, out.reason
    assert truth.min_clearance_m > 0.0 and truth.reached and truth.stayed, truth
    assert truth.settle_depth_m >= 0.1  # the settle point is 0.25 inside


def test_strong_air_stays_out_of_every_box(tmp_path):
    """Strong air against the declared moderate: the hover measures it stronger, the flight
    is planned again for it (or does not start the transit), and the truth never touches a
    box; it holds or aborts with a one-line reason."""
    m, out, truth, log = _fly(tmp_path, _air("strong", 1))
    assert truth.rows > 0 and truth.min_clearance_m > 0.0, truth
    if not out.ok:
        assert out.reason and "\n" not in out.reason
    said = [str(msg.data.get("message")) for msg in open_flight(log).messages[schemas.LOG]]
    assert any("stronger than the declared moderate air" in s for s in said), said


def test_the_same_strong_air_case_flies_the_same_truth_twice(tmp_path):
    """Lockstep and a replanner whose budget is work, not wall time: the same case and seed
    give the same truth, bit for bit (strong air replans several times)."""
    runs = []
    for k in (1, 2):
        (tmp_path / str(k)).mkdir()
        _, out, _, log = _fly(tmp_path / str(k), _air("strong", 3), start=(4.5, 0.5))
        runs.append(((tmp_path / str(k) / "truth.csv").read_bytes(), out.reason))
        replans = open_flight(log).messages.get(schemas.PLAN_REPLAN, [])
        assert len(replans) >= 2, out.reason
    assert runs[0] == runs[1]


def test_a_gust_pulse_triggers_a_replan(tmp_path):
    """Calm air but for a 1 m/s² pulse north from 18 s to 19.5 s of simulated time, in the
    stream (after the hover that measures the air): the vehicle drifts beyond the declared
    air's tube, ras-mav replans from the measured state, logs it on /plan/replan, and still
    holds the spec by the truth."""
    m, out, truth, log = _fly(tmp_path, AirSample(seed=2), start=(0.5, 0.5),
                              sitl_args=("--gust-pulse", "18,1.5,1.0,0"))
    replans = [msg.data for msg in open_flight(log).messages.get(schemas.PLAN_REPLAN, [])]
    assert replans, out.reason
    first = replans[0]
    assert first["action"] in ("replan", "skip", "abort") and first["reason"]
    made = [r for r in replans if r["action"] == "replan"]
    assert made and len(made[0]["states"]) >= 2 and made[0]["splice_t_s"] > made[0]["t_s"]
    assert truth.min_clearance_m > 0.0, truth
    if out.ok:
        assert truth.reached and truth.stayed
