"""docs/openapi.json is the server's OpenAPI, and it documents the events stream's frames."""

from __future__ import annotations

import json

from tests.conftest import REPO


def test_the_committed_openapi_document_is_current(client) -> None:
    committed = json.loads((REPO / "docs" / "openapi.json").read_text())
    assert committed == client.app.openapi(), (
        "docs/openapi.json is out of date: run `.venv/bin/labfleet openapi > docs/openapi.json`"
    )


def test_the_events_frames_are_in_the_openapi(client) -> None:
    schemas = client.app.openapi()["components"]["schemas"]
    frame = schemas["EventFrame"]
    assert frame["discriminator"]["mapping"] == {
        "snapshot": "#/components/schemas/Snapshot",
        "events": "#/components/schemas/EventBatch",
    }
    kinds = schemas["EventBatch"]["properties"]["events"]["items"]["discriminator"]["mapping"]
    assert set(kinds) == {"robot", "job", "alert", "elevator", "map"}
    snapshot = client.app.openapi()["paths"]["/api/v1/events"]["get"]["responses"]["200"]
    assert snapshot["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/Snapshot"
    }
