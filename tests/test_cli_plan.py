"""`ras-mav plan` and `ras-mav verify` as a user runs them."""

import json

import numpy as np
from conftest import run_cli

from ras_mav.plan import FORMAT_TAG, Plan

FIGURES = ("plan.png", "path.png", "inputs.png", "velocities.png", "positions.png")


def test_plan_writes_a_verified_plan_and_five_figures(tmp_path, paper_path):
    out = tmp_path / "p"
    r = run_cli("plan", str(paper_path), "--out", str(out), "--seed", "3", "--planner",
                "rrt-paper")
    assert r.returncode == 0, r.stderr
    assert "plan found" in r.stdout and "VERIFIED" in r.stdout
    data = json.loads((out / "plan.json").read_text())
    assert data["format"] == FORMAT_TAG and data["seed"] == 3 and data["planner"] == "rrt-paper"
    assert len(data["states"]) == len(data["inputs"]) + 1
    for key in ("tau", "x0", "reach_index", "params", "stats"):
        assert key in data
    assert data["stats"]["iterations"] > 0 and data["stats"]["tree_nodes"] > 1
    for name in FIGURES:
        f = out / name
        assert f.stat().st_size > 10_000 and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    v = run_cli("verify", str(out / "plan.json"), "--mission", str(paper_path), "--json")
    assert v.returncode == 0, v.stderr
    verdict = json.loads(v.stdout)
    assert verdict["ok"] and verdict["checks"]["avoid_between"]["ok"]
    assert verdict["min_clearance"] >= 0


def test_default_planner_plans_the_paper_mission(tmp_path, paper_path):
    from ras_mav.planning import registry

    r = run_cli("plan", str(paper_path), "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["planner"] == registry.DEFAULT_PLANNER and s["verified"]
    assert s["verdict"]["min_clearance"] >= 0.1 - 1e-6  # the mission's margin is kept
    for name in FIGURES:
        assert (tmp_path / name).stat().st_size > 10_000


def test_plan_json_output_and_start_override(tmp_path, paper_path):
    r = run_cli("plan", str(paper_path), "--out", str(tmp_path), "--start", "0.5,0,4.5,0",
                "--json", "--no-figures", "--seed", "2")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["found"] and s["verified"] and s["verdict"]["ok"]
    plan = Plan.read(tmp_path / "plan.json")
    assert np.array_equal(plan.x0, [0.5, 0, 4.5, 0])


def test_no_path_found_exits_1_and_draws_the_tree(tmp_path, paper_path):
    r = run_cli("plan", str(paper_path), "--out", str(tmp_path), "--max-iterations", "30",
                "--planner", "rrt-paper")
    assert r.returncode == 1
    assert "not found" in r.stdout
    assert not (tmp_path / "plan.json").exists()
    assert (tmp_path / "plan.png").stat().st_size > 10_000


def test_verify_fails_a_doctored_plan_with_the_first_violation(tmp_path, paper_path):
    out = tmp_path / "p"
    assert run_cli("plan", str(paper_path), "--out", str(out), "--no-figures").returncode == 0
    data = json.loads((out / "plan.json").read_text())
    data["inputs"][10] = [1.8, 0.0]  # over u_max; states no longer follow from the inputs
    (out / "bad.json").write_text(json.dumps(data))
    v = run_cli("verify", str(out / "bad.json"), "--mission", str(paper_path))
    assert v.returncode == 1
    assert "FAIL u_bound" in v.stdout and "at step 10" in v.stdout
    assert "FAIL states" in v.stdout


def test_bad_arguments_exit_2_with_one_line(tmp_path, paper_path):
    cases = [
        ("plan", str(paper_path), "--start", "1,2,3"),
        ("plan", str(paper_path), "--start", "1.5,0,1.5,0"),
        ("plan", str(paper_path), "--planner", "dijkstra"),
        ("plan", str(paper_path), "--planner", "rrt-paper", "--param", "goal_bias=2"),
        ("plan", str(paper_path), "--param", "nonsense"),
        ("plan", str(tmp_path / "missing.toml")),
        ("verify", str(tmp_path / "missing.json"), "--mission", str(paper_path)),
        ("plan",),
    ]
    for args in cases:
        r = run_cli(*args, "--out", str(tmp_path / "o")) if args[0] == "plan" and len(args) > 1 \
            else run_cli(*args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) <= 2, args
    assert not (tmp_path / "o" / "plan.json").exists()


def test_malformed_plan_files_exit_2(tmp_path, paper_path):
    bad = {
        "not-json.json": "{ nope",
        "wrong-tag.json": json.dumps({"format": "other/1"}),
        "short-states.json": json.dumps({"format": FORMAT_TAG, "tau": 0.1, "x0": [0, 0, 0, 0],
                                         "inputs": [[0, 0]], "states": [[0, 0, 0, 0]],
                                         "reach_index": 0, "planner": "x"}),
        "nan.json": json.dumps({"format": FORMAT_TAG, "tau": 0.1, "x0": [0, 0, 0, 0],
                                "inputs": [], "states": [[0, "NaN", 0, 0]],
                                "reach_index": 0, "planner": "x"}),
    }
    for name, text in bad.items():
        f = tmp_path / name
        f.write_text(text)
        r = run_cli("verify", str(f), "--mission", str(paper_path))
        assert r.returncode == 2, (name, r.stderr)
        assert str(f) in r.stderr and "Traceback" not in r.stderr
