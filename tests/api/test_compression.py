"""Responses are gzipped for clients that accept it (issue 19): large JSON and the web app's
files; small answers, packed files (XLSX) and websockets are left as they are."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from fastapi.testclient import TestClient

from backend.main import create_app
from tests.factories import login

DIST = Path(__file__).resolve().parents[2] / "frontend" / "dist"
GZIP = {"Accept-Encoding": "gzip"}
IDENTITY = {"Accept-Encoding": "identity"}


def raw_body(client: TestClient, url: str, headers: dict[str, str]) -> tuple[dict, bytes]:
    """The headers and the bytes as they came over the wire (not decoded)."""
    with client.stream("GET", url, headers=headers) as response:
        assert response.status_code == 200, url
        return dict(response.headers), b"".join(response.iter_raw())


def test_large_json_is_gzipped_only_when_the_client_accepts_it(client) -> None:
    headers = login(client)
    sent, body = raw_body(client, "/api/v1/map", {**headers, **GZIP})
    assert sent["content-encoding"] == "gzip" and "accept-encoding" in sent["vary"].lower()
    building = json.loads(gzip.decompress(body))["building"]
    assert building["floors"], "the map came through whole"
    assert len(body) < len(gzip.decompress(body)) / 3  # a map is mostly repeated keys

    plain, body = raw_body(client, "/api/v1/map", {**headers, **IDENTITY})
    assert "content-encoding" not in plain
    assert json.loads(body)["building"] == building


def test_small_answers_and_xlsx_are_not_gzipped(client) -> None:
    sent, _ = raw_body(client, "/api/v1/health", GZIP)
    assert "content-encoding" not in sent  # under LABFLEET_GZIP_MIN_BYTES
    sent, body = raw_body(client, "/api/v1/map/sheet?format=xlsx", {**login(client), **GZIP})
    assert "content-encoding" not in sent and body[:2] == b"PK"  # a zip already
    sent, _ = raw_body(client, "/api/v1/map/sheet?format=csv", {**login(client), **GZIP})
    assert sent["content-encoding"] == "gzip"


def test_the_web_app_bundle_is_gzipped(server_settings) -> None:
    bundle = next((DIST / "assets").glob("index-*.js"))  # built by `make install`
    server_settings.frontend_dir = DIST
    with TestClient(create_app(server_settings)) as client:
        sent, body = raw_body(client, f"/assets/{bundle.name}", GZIP)
        assert sent["content-encoding"] == "gzip"
        assert gzip.decompress(body) == bundle.read_bytes()
        assert len(body) < bundle.stat().st_size / 2


def test_websockets_pass_through_unchanged(client) -> None:
    headers = login(client)
    ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
    with client.websocket_connect(f"/api/v1/events?ticket={ticket}", headers=GZIP) as events:
        assert events.receive_json()["type"] == "snapshot"


def test_compression_can_be_turned_off(server_settings) -> None:
    server_settings.gzip_min_bytes = 0
    with TestClient(create_app(server_settings)) as client:
        sent, body = raw_body(client, "/api/v1/map", {**login(client), **GZIP})
        assert "content-encoding" not in sent and json.loads(body)["building"]
