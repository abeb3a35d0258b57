"""The built web app is served at / with an SPA fallback; API paths are not swallowed."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.main import create_app


def test_serves_index_assets_and_fallback(server_settings, tmp_path) -> None:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<html>LabFleet app</html>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    server_settings.frontend_dir = dist
    with TestClient(create_app(server_settings)) as client:
        assert "LabFleet app" in client.get("/").text
        assert client.get("/assets/app.js").text == "console.log(1)"
        assert "LabFleet app" in client.get("/jobs/12").text  # client-side route
        assert client.get("/assets/missing.js").status_code == 404
        assert client.get("/api/v1/nope").status_code == 404
        assert (
            client.get("/../secret").status_code == 404
            or "LabFleet" in client.get("/../secret").text
        )
        assert client.get("/api/v1/health").json()["status"] == "ok"
