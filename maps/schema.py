"""JSON Schema of the building map file, generated from the models (docs/map-schema.json)."""

from __future__ import annotations

import json
import pathlib

from maps.model import Building

SCHEMA_ID = "https://labfleet.example/schemas/building.json"


def building_json_schema() -> dict:
    """The JSON Schema (draft 2020-12) a building file (YAML or JSON) must satisfy."""
    schema = Building.model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        **schema,
    }


def write_building_json_schema(path: str | pathlib.Path) -> None:
    """Write the schema as indented JSON (what `labfleet map schema --out FILE` does)."""
    text = json.dumps(building_json_schema(), indent=2, sort_keys=False) + "\n"
    pathlib.Path(path).write_text(text, encoding="utf-8")
