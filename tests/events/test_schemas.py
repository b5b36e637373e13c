"""schemas/ is generated from the event Structs and must never drift from them."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from dalog import events as ev
from dalog.events import codec
from dalog.events import schemas as schemas_io
from dalog.events.codec import SchemaDriftError

SCHEMAS = Path(__file__).resolve().parents[2] / "schemas"


def test_committed_schemas_match_the_structs() -> None:
    assert schemas_io.drift(SCHEMAS) == []


def test_check_fails_when_a_schema_file_is_edited(tmp_path: Path) -> None:
    d = tmp_path / "schemas"
    shutil.copytree(SCHEMAS, d)
    target = d / codec.schema_filename(ev.Decision)
    data = json.loads(target.read_text())
    data["properties"].pop("belief")
    target.write_text(json.dumps(data))
    with pytest.raises(SchemaDriftError, match=r"Decision.*out of date"):
        schemas_io.check(d)


def test_check_fails_when_a_schema_is_missing_or_stale(tmp_path: Path) -> None:
    d = tmp_path / "schemas"
    shutil.copytree(SCHEMAS, d)
    (d / codec.schema_filename(ev.Reward)).unlink()
    (d / "dalog.Gone.v1.schema.json").write_text("{}")
    problems = schemas_io.drift(d)
    assert any("Reward" in p and "missing" in p for p in problems)
    assert any("Gone" in p for p in problems)
    schemas_io.write(d)
    assert schemas_io.drift(d) == []


def test_cli_check_exits_nonzero_with_one_line_on_drift(tmp_path: Path) -> None:
    d = tmp_path / "schemas"
    shutil.copytree(SCHEMAS, d)
    (d / codec.schema_filename(ev.Perception)).write_text("{}\n")
    proc = subprocess.run([sys.executable, "-m", "dalog", "schemas", "--check", "--dir", str(d)],
                          capture_output=True, text=True)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Perception" in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize("cls", ev.EVENT_TYPES, ids=lambda c: c.__name__)
def test_schema_has_the_object_at_its_root_and_keeps_defs(cls: type[ev.Event]) -> None:
    schema = codec.json_schema(cls)
    assert "$ref" not in schema
    assert schema["type"] == "object"
    assert schema["title"] == f"dalog.{cls.__name__}"
    assert "seq" in schema["properties"] and "turn" in schema["properties"]
    # every internal reference resolves inside the same document
    text = json.dumps(schema)
    for ref in {r.split('"')[0] for r in text.split('"$ref": "#/$defs/')[1:]}:
        assert ref in schema["$defs"]
    jsonschema.Draft202012Validator.check_schema(schema)


def test_an_encoded_event_validates_against_its_schema_and_a_bad_one_does_not() -> None:
    reward = ev.Reward(seq=3, turn=1, value=-1, judged_turn=1, latency_s=0.5)
    validator = jsonschema.Draft202012Validator(codec.json_schema(ev.Reward))
    validator.validate(json.loads(codec.encode(reward)))
    bad = json.loads(codec.encode(reward)) | {"value": 2}
    assert not validator.is_valid(bad)
