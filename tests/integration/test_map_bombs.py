"""Map-file bombs against a real server process: refused fast, memory bounded, /health up."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import pytest

from labfleet_cli.stack import ApiError, Stack
from tests.bombs import xlsx_far_cell, xlsx_zip_bomb, yaml_anchor_bomb
from tests.integration.probes import HealthProbe, peak_rss_mb

pytestmark = pytest.mark.alone  # see Makefile: run with nothing beside it


def upload(stack: Stack, path: str, body: bytes, content_type: str) -> ApiError:
    request = urllib.request.Request(stack.base_url + "/api/v1" + path, data=body, method="POST")
    request.add_header("Content-Type", content_type)
    request.add_header("Authorization", f"Bearer {stack.admin_token()}")
    try:
        urllib.request.urlopen(request, timeout=60).close()
    except urllib.error.HTTPError as exc:
        return ApiError(exc.code, json.loads(exc.read()))
    raise AssertionError(f"{path} accepted the bomb")


def multipart(name: str, content: bytes) -> tuple[bytes, str]:
    boundary = "labfleet-test-boundary"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{name}"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    return head + content + f"\r\n--{boundary}--\r\n".encode(), (
        f"multipart/form-data; boundary={boundary}"
    )


def test_bombs_are_refused_while_health_answers_and_the_server_keeps_its_memory(
    stack: Stack,
) -> None:
    stack.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
    stack.start_server()
    server = stack.processes["server"].pid
    bombs = [
        ("/map/import", yaml_anchor_bomb(), "application/yaml", "YAML aliases are not allowed"),
        ("/map/sheet?apply=true", *multipart("far.xlsx", xlsx_far_cell()), "5000 rows x 16384"),
        ("/map/sheet?apply=true", *multipart("bomb.xlsx", xlsx_zip_bomb()), "unpacks to 86 MB"),
    ]
    upload(stack, *bombs[0][:3])  # the first read starts the worker pool; measure from here
    before_mb = peak_rss_mb(server)
    with HealthProbe(stack.base_url) as probe:
        for path, body, content_type, message in bombs:
            start = time.monotonic()
            error = upload(stack, path, body, content_type)
            assert time.monotonic() - start < 15, path
            assert error.status == 422
            assert message in error.body["detail"]["problems"][0]["message"]
        time.sleep(0.5)
    assert probe.failures == 0
    assert probe.p99() < 1.0, sorted(probe.latencies)[-5:]
    assert peak_rss_mb(server) - before_mb < 50  # the server never held an expansion
    assert [v["version"] for v in stack.api("GET", "/map/versions")] == [1]
