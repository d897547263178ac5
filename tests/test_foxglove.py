"""Every foxglove.* message of a real flight log is valid under Foxglove's published JSON
schemas (vendored from @foxglove/schemas, pinned), required fields present and no field
they do not define; the channels carry exactly those schemas; the shipped layout names
topics the log has."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from conftest import ROOT, run_cli
from mcap.reader import make_reader

from ras_mav.record import schemas as S

VENDORED = ROOT / "ras_mav" / "record" / "foxglove_schemas"


def strict(schema: Any) -> Any:
    """The schema with additionalProperties false on every object it defines: a field the
    published schema does not name is an error too."""
    if isinstance(schema, dict):
        out = {k: strict(v) for k, v in schema.items()}
        if out.get("type") == "object" and "properties" in out:
            out.setdefault("additionalProperties", False)
        return out
    if isinstance(schema, list):
        return [strict(v) for v in schema]
    return schema


def validator(schema: dict[str, Any]) -> jsonschema.protocols.Validator:
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft7Validator)
    cls.check_schema(schema)
    return cls(strict(schema))


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory, paper_path) -> Path:
    log = tmp_path_factory.mktemp("fox") / "flight.mcap"
    r = run_cli("fly", str(paper_path), "--sitl", "--speed", "10", "--log", str(log),
                timeout=180)
    # the spec verdict does not matter here (CPU load can spoil it); the log must be whole
    assert r.returncode in (0, 1) and "flight:" in r.stdout, r.stdout + r.stderr
    assert "log incomplete" not in r.stdout, r.stdout
    return log


def test_vendored_schemas_are_foxgloves_and_pinned():
    readme = (VENDORED / "README.md").read_text()
    assert f"`@foxglove/schemas` {S.FOXGLOVE_SCHEMAS_VERSION}" in readme
    assert "MIT License" in (VENDORED / "LICENSE").read_text()
    for t in S.FOXGLOVE_TYPES:
        schema = json.loads((VENDORED / f"foxglove.{t}.json").read_text())
        assert schema["title"] == f"foxglove.{t}"
        assert "foxglove-sdk" in schema["$comment"]
        validator(schema)  # a valid JSON schema itself
    # the scene entity requires the primitive lists the old hand-written subset lacked
    entity = json.loads((VENDORED / "foxglove.SceneUpdate.json").read_text())
    required = set(entity["properties"]["entities"]["items"]["required"])
    assert {"arrows", "spheres", "cylinders", "lines", "triangles", "texts", "models",
            "metadata"} <= required


def test_every_foxglove_message_of_a_flight_is_valid(flight_log):
    counts: Counter[str] = Counter()
    validators: dict[int, Any] = {}
    errors: list[str] = []
    children: set[str] = set()
    with open(flight_log, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            if not schema.name.startswith("foxglove."):
                continue
            v = validators.get(schema.id)
            if v is None:
                published = json.loads((VENDORED / f"{schema.name}.json").read_text())
                assert schema.encoding == "jsonschema"
                assert json.loads(schema.data) == published, schema.name
                v = validators[schema.id] = validator(published)
            data = json.loads(message.data)
            counts[channel.topic] += 1
            errors += [f"{channel.topic}: {e.message}" for e in v.iter_errors(data)][:3]
            if channel.topic == S.TF:
                children.add(data["child_frame_id"])
    assert not errors, errors[:10]
    for topic in (S.LOG, S.VEHICLE_POSE, S.PLAN_PATH, S.TF, S.FIELD, S.VEHICLE_FIX):
        assert counts[topic] > 0, (topic, counts)
    assert children == {S.NED_FRAME, S.BODY_FRAME}
    # one base_link transform per pose, and a fix at the telemetry's GLOBAL_POSITION_INT rate
    assert counts[S.TF] == counts[S.VEHICLE_POSE] + 1
    assert counts[S.VEHICLE_FIX] > 50


def test_fix_is_where_the_sitl_says(flight_log):
    from ras_mav.record import open_flight

    log = open_flight(flight_log)
    fixes = log.topic(S.VEHICLE_FIX)
    gpi = log.topic(S.decoded_topic("rx", "GLOBAL_POSITION_INT"))
    assert len(fixes) == len(gpi)
    assert fixes[-1]["latitude"] == pytest.approx(gpi[-1]["lat"] / 1e7)
    assert fixes[-1]["longitude"] == pytest.approx(gpi[-1]["lon"] / 1e7)


def test_layout_names_topics_the_log_has(flight_log):
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    text = json.dumps(layout)
    with open(flight_log, "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    named = {t for t in topics if f'"{t}"' in text or f'"{t}.' in text}
    for needed in (S.FIELD, S.PLAN_PATH, S.VEHICLE_POSE, S.VEHICLE_FIX, S.LOG, S.SETPOINT,
                   S.VEHICLE_STATE):
        assert needed in named, needed
    kinds = {k.split("!")[0] for k in layout["configById"]}
    assert {"3D", "Plot", "RosOut", "map"} <= kinds, kinds
