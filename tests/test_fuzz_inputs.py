"""A seeded, property-based generator of malformed inputs (hypothesis, derandomized).

Missions, plans, their files' bytes and flight logs are mutated at random (values of the
wrong type or size, nan/inf/huge/tiny numbers, deep nesting, flipped and cut bytes); each
must load or be refused with the loader's own one-line error, never another exception.
Bounded: a fixed number of examples each, derandomized, a few seconds in all.
"""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ras_mav.cli.main import main
from ras_mav.errors import LogFormatError, MissionError, PlanFormatError
from ras_mav.mission import parse_mission
from ras_mav.plan import Plan
from ras_mav.record import Recorder, open_flight
from ras_mav.record import schemas as S
from tests.conftest import MISSIONS

SETTINGS = settings(derandomize=True, max_examples=100, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])
PAPER = tomllib.loads((MISSIONS / "paper.toml").read_text())
PAPER_TEXT = (MISSIONS / "paper.toml").read_bytes()

SPECIAL_NUMBERS = st.sampled_from([0, -1, 1e308, -1e308, 1e-300, 1e-7, 2**63 - 1, 2**64,
                                   float("nan"), float("inf"), -float("inf"), 10**30, 0.5])
SCALARS = st.one_of(SPECIAL_NUMBERS, st.integers(-2**70, 2**70),
                    st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(max_size=12))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def _paths(data: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path into nested dicts and lists."""
    out = [prefix] if prefix else []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _paths(v, (*prefix, i))
    return out


def _set(data: object, path: tuple, value: object) -> None:
    for key in path[:-1]:
        data = data[key]  # type: ignore[index]
    data[path[-1]] = value  # type: ignore[index]


MISSION_PATHS = _paths(PAPER) + [("dynamics", "tau_s"), ("planner", "max_iterations"),
                                 ("planner", "time_limit_s"), ("frame", "rate_hz"),
                                 ("flight", "speed"), ("unsafe",), ("start", "vx")]


@SETTINGS
@given(edits=st.lists(st.tuples(st.sampled_from(MISSION_PATHS), VALUES), min_size=1,
                      max_size=3))
def test_mutated_missions_load_or_name_the_key(edits):
    data = copy.deepcopy(PAPER)
    for path, value in edits:
        try:
            _set(data, path, value)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit replaced a parent
    try:
        m = parse_mission(data, "fuzz.toml")
    except MissionError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("fuzz.toml: ")
        return
    assert 1e-3 <= m.problem.dynamics.tau_s <= 10 and len(m.problem.unsafe) <= 200


def _plan_dict() -> dict:
    return {"format": "ras-mav.plan/1", "mission": "paper", "planner": "x", "params": {},
            "seed": 0, "tau": 0.1, "x0": [0.5, 0.0, 0.5, 0.0], "reach_index": 1,
            "inputs": [[0.0, 0.0], [1.0, 0.0]], "stats": {},
            "states": [[0.5, 0.0, 0.5, 0.0], [0.5, 0.0, 0.5, 0.0], [0.505, 0.1, 0.5, 0.0]]}


PLAN_PATHS = _paths(_plan_dict()) + [("mission",), ("params",), ("stats",), ("extra",)]


@SETTINGS
@given(edits=st.lists(st.tuples(st.sampled_from(PLAN_PATHS), VALUES), min_size=1, max_size=3))
def test_mutated_plans_load_or_name_the_key(edits):
    data = _plan_dict()
    for path, value in edits:
        try:
            _set(data, path, value)
        except (KeyError, IndexError, TypeError):
            continue
    try:
        plan = Plan.from_dict(data, "fuzz.json")
    except PlanFormatError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("fuzz.json: ")
        return
    assert plan.states.shape == (plan.n_steps + 1, 4)


def _mutate(blob: bytes, ops: list[tuple[int, int, int]]) -> bytes:
    b = bytearray(blob)
    for kind, at, byte in ops:
        at %= max(1, len(b))
        if kind == 0:
            b[at:at + 1] = bytes([byte])
        elif kind == 1:
            b[at:at] = bytes([byte]) * (1 + byte % 7)
        elif kind == 2:
            del b[at:at + 1 + byte % 16]
        else:
            b = b[:at]
    return bytes(b)


OPS = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 1 << 20), st.integers(0, 255)),
               min_size=1, max_size=6)


@SETTINGS
@given(ops=OPS)
def test_mutated_file_bytes_are_refused_in_one_line(ops, tmp_path_factory):
    d = tmp_path_factory.mktemp("bytes")
    mission = d / "m.toml"
    mission.write_bytes(_mutate(PAPER_TEXT, ops))
    plan = d / "p.json"
    plan.write_bytes(_mutate(json.dumps(_plan_dict()).encode(), ops))
    from ras_mav.mission import load_mission

    for loader, path, err in ((load_mission, mission, MissionError),
                              (Plan.read, plan, PlanFormatError)):
        try:
            loader(path)
        except err as exc:
            assert "\n" not in str(exc) and str(exc).startswith(str(path))


def _good_log(path: Path) -> bytes:
    with Recorder(path, chunk_size=256) as rec:
        for i in range(20):
            rec.message(S.LOG, {"message": f"line {i}", "level": 2})
            rec.message(S.PHASE, {"t_mono_ns": i, "phase": "stream", "detail": ""})
        rec.attach(S.ATTACH_PLAN, json.dumps(_plan_dict()).encode())
    return path.read_bytes()


@SETTINGS
@given(ops=OPS)
def test_mutated_logs_open_or_are_refused_in_one_line(ops, tmp_path_factory, capsys):
    d = tmp_path_factory.mktemp("logs")
    good = d / "good.mcap"
    blob = _good_log(good) if not good.exists() else good.read_bytes()
    bad = d / "bad.mcap"
    bad.write_bytes(_mutate(blob, ops))
    try:
        open_flight(bad)
    except LogFormatError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(bad))
    capsys.readouterr()
    rc = main(["analyze", str(bad), "--json"])
    err = capsys.readouterr().err
    assert rc in (0, 1, 2) and "internal error" not in err, err
