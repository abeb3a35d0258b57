"""Fixtures that run the real system: server, simulator and agents as processes."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from maps.io import default_building_path, load_building
from tests.databases import BACKENDS, postgres_server, sqlite_url

# On a test: run it once per database backend, ids [sqlite] and [postgresql]. Without it,
# `stack` uses SQLite only (the whole system is slow to run twice).
ON_EVERY_DATABASE = pytest.mark.parametrize("stack", BACKENDS, indirect=True)


@pytest.fixture
def stack(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Stack]:
    backend = getattr(request, "param", "sqlite")
    run_dir = tmp_path / "run"
    if backend == "sqlite":
        with Stack(run_dir, database_url=sqlite_url(run_dir)) as running:
            yield running
        return
    server = postgres_server()
    url = server.create_database()
    try:
        with Stack(run_dir, database_url=url) as running:
            yield running
    finally:
        server.drop_database(url)


@pytest.fixture(scope="session")
def building_index() -> BuildingIndex:
    return BuildingIndex(load_building(default_building_path()))


def job_done(stack: Stack, job_id: int) -> dict | None:
    job = stack.api("GET", f"/jobs/{job_id}")
    return job if job["status"] in ("completed", "failed", "cancelled") else None


def robots_ready(stack: Stack, robot_ids: list[str]) -> bool:
    robots = {r["id"]: r for r in stack.api("GET", "/robots")}
    return all(
        robots.get(rid, {}).get("connected")
        and robots[rid].get("status") in ("idle", "charging")
        and robots[rid].get("map_version")
        for rid in robot_ids
    )
