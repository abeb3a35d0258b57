"""Fixtures that run the real system: server, simulator and agents as processes."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from maps.io import default_building_path, load_building


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[Stack]:
    with Stack(tmp_path / "run") as running:
        yield running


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
