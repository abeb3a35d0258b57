"""Security headers on every response: a CSP per kind of page, framing, nosniff."""

from __future__ import annotations

import base64
import hashlib
import re

from fastapi.testclient import TestClient

from backend.main import create_app


def test_api_answers_forbid_everything_and_framing(client) -> None:
    for response in (
        client.get("/api/v1/health"),
        client.get("/api/v1/robots"),  # 401
        client.post(
            "/api/v1/auth/token", content="[" * 100, headers={"Content-Type": "application/json"}
        ),
    ):
        assert response.headers["content-security-policy"].startswith("default-src 'none'")
        assert response.headers["x-frame-options"] == "DENY"
        assert response.headers["x-content-type-options"] == "nosniff"
        assert response.headers["referrer-policy"] == "no-referrer"


def test_web_app_gets_a_self_only_policy(server_settings, tmp_path) -> None:
    dist = tmp_path / "dist"
    dist.mkdir()
    (dist / "index.html").write_text("<html>app</html>")
    server_settings.frontend_dir = dist
    with TestClient(create_app(server_settings)) as client:
        policy = client.get("/jobs").headers["content-security-policy"]
    assert "script-src 'self';" in policy and "'unsafe-inline'" not in policy.split("style")[0]
    assert "frame-ancestors 'self'" in policy
    assert "connect-src 'self'" in policy


def test_docs_allow_their_one_inline_script_by_hash(client) -> None:
    response = client.get("/docs")
    scripts = re.findall(r"<script>(.*?)</script>", response.text, re.S)
    assert scripts
    policy = response.headers["content-security-policy"]
    for script in scripts:
        digest = base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in policy
    assert "'unsafe-inline'" not in policy.split("style-src")[0]
    assert response.headers["x-frame-options"] == "DENY"


def test_405_names_every_method_of_the_path(client) -> None:
    response = client.request("OPTIONS", "/api/v1/robots")
    assert response.status_code == 405
    assert set(response.headers["allow"].split(", ")) >= {"GET", "POST"}
    response = client.get("/api/v1/auth/token")
    assert response.status_code == 405
    assert response.headers["allow"] == "POST"
