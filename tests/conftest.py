"""Shared fixtures: a server app on a temporary, migrated SQLite database."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLE_MAP = REPO / "maps" / "buildings" / "celisca.yaml"
ADMIN_PASSWORD = "admin-password-1"


@pytest.fixture
def server_settings(tmp_path: Path):
    """Settings for one test: temp DB and data dir, no live view, fast ticks."""
    from backend.settings import Settings

    return Settings(
        environment="test",
        database_url=f"sqlite:///{tmp_path / 'labfleet.db'}",
        data_dir=tmp_path,
        secret_key="test-secret-key",
        admin_password=ADMIN_PASSWORD,
        map_file=SAMPLE_MAP,
        frontend_dir=tmp_path / "no-frontend",
        live_view_enabled=False,
        state_flush_interval_s=0.05,
        dispatch_interval_s=0.2,
        robot_disconnect_timeout_s=30.0,
        min_battery_percent=20.0,
    )


@pytest.fixture
def client(server_settings) -> Iterator:
    """A TestClient whose lifespan (migrations, bootstrap, hub) has run."""
    from fastapi.testclient import TestClient

    from backend.main import create_app

    with TestClient(create_app(server_settings)) as test_client:
        yield test_client
