"""The JSON Schema of map files is generated from the models and shipped in docs/."""

from __future__ import annotations

import json
import pathlib

from maps.schema import building_json_schema

DOCS = pathlib.Path(__file__).resolve().parents[2] / "docs"


def test_schema_describes_the_building() -> None:
    schema = building_json_schema()
    assert schema["$schema"].endswith("2020-12/schema")
    assert set(schema["required"]) == {"name", "floors"}
    assert "cabins" in schema["$defs"]["Elevator"]["properties"]
    assert "cabin" in json.dumps(schema["$defs"]["Node"])


def test_shipped_schema_is_current() -> None:
    shipped = json.loads((DOCS / "map-schema.json").read_text())
    assert shipped == building_json_schema()
