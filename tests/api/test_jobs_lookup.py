"""Lookup for integrators: by external_ref (filter and one job), and Idempotency-Key reuse."""

from __future__ import annotations

import statistics
import time
from urllib.parse import quote

import pytest

from tests.conftest import REPO
from tests.factories import api_key_headers, login

JOB = {"source": "st_sample_prep", "destination": "st_centrifuge"}


def submit(client, headers, **body) -> dict:
    answer = client.post("/api/v1/jobs", json={**JOB, **body}, headers=headers)
    assert answer.status_code in (200, 201), answer.text
    return answer.json()


def test_jobs_filter_by_external_ref(client) -> None:
    headers = api_key_headers(client)
    a = submit(client, headers, external_ref="LIMS-A/1")
    submit(client, headers, external_ref="LIMS-A/2")
    again = submit(client, headers, external_ref="LIMS-A/1")
    submit(client, headers)
    found = client.get("/api/v1/jobs", params={"external_ref": "LIMS-A/1"}, headers=headers)
    assert found.status_code == 200
    assert [j["id"] for j in found.json()] == [again["id"], a["id"]]
    none = client.get("/api/v1/jobs", params={"external_ref": "nope"}, headers=headers).json()
    assert none == []
    too_long = client.get("/api/v1/jobs", params={"external_ref": "x" * 257}, headers=headers)
    assert too_long.status_code == 422
    assert too_long.json()["detail"][0]["loc"] == ["query", "external_ref"]


def test_job_by_ref_is_the_newest_with_that_ref(client) -> None:
    headers = api_key_headers(client)
    submit(client, headers, external_ref="LIMS-A/1")
    newest = submit(client, headers, external_ref="LIMS-A/1", note="second try")
    answer = client.get(f"/api/v1/jobs/by-ref/{quote('LIMS-A/1', safe='')}", headers=headers)
    assert answer.status_code == 200, answer.text
    assert answer.json()["id"] == newest["id"] and answer.json()["events"]
    slash = client.get("/api/v1/jobs/by-ref/LIMS-A/1", headers=headers)
    assert slash.json()["id"] == newest["id"]
    missing = client.get("/api/v1/jobs/by-ref/LIMS-Z", headers=headers)
    assert missing.status_code == 404 and "LIMS-Z" in missing.json()["detail"]


def test_an_idempotency_key_reused_with_another_body_is_422_naming_it(client) -> None:
    headers = {**api_key_headers(client), "Idempotency-Key": "order-77"}
    first = client.post("/api/v1/jobs", json={**JOB, "external_ref": "O-77"}, headers=headers)
    assert first.status_code == 201
    same = client.post("/api/v1/jobs", json={**JOB, "external_ref": "O-77"}, headers=headers)
    assert (same.status_code, same.json()["id"]) == (200, first.json()["id"])
    other = client.post(
        "/api/v1/jobs",
        json={**JOB, "destination": "st_plate_reader", "external_ref": "O-77"},
        headers=headers,
    )
    assert other.status_code == 422, other.text
    detail = other.json()["detail"][0]
    assert detail["loc"] == ["header", "Idempotency-Key"]
    assert "'order-77'" in detail["msg"] and "destination" in detail["msg"]
    assert len(client.get("/api/v1/jobs", headers=login(client)).json()) == 1


def test_a_key_reused_after_the_hub_forgot_it_is_checked_too(client) -> None:
    headers = {**api_key_headers(client), "Idempotency-Key": "old-key"}
    first = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
    client.app.state.hub.jobs._by_key.clear()  # a day later: only the database knows it
    same = client.post("/api/v1/jobs", json=JOB, headers=headers)
    assert (same.status_code, same.json()["id"]) == (200, first["id"])
    other = client.post("/api/v1/jobs", json={**JOB, "priority": 9}, headers=headers)
    assert other.status_code == 422 and "priority" in other.json()["detail"][0]["msg"]


@pytest.mark.alone
def test_lookup_by_ref_among_10000_jobs_is_fast(client) -> None:
    from datetime import UTC, datetime

    from backend.db.models import JobRow

    now = datetime.now(UTC)
    rows = [
        {
            "source": "st_sample_prep",
            "destination": "st_centrifuge",
            "floors": [2],
            "priority": 0,
            "external_ref": f"LIMS/{n}",
            "note": "",
            "status": "completed",
            "created_by": "lims",
            "created_at": now,
            "updated_at": now,
        }
        for n in range(10_000)
    ]
    with client.app.state.sessions() as session:
        session.execute(JobRow.__table__.insert(), rows)
        session.commit()
    headers = login(client)

    def median_ms(url: str) -> float:
        times = []
        for _ in range(7):
            start = time.perf_counter()
            answer = client.get(url, headers=headers)
            times.append((time.perf_counter() - start) * 1000)
            assert answer.status_code == 200, answer.text
        return statistics.median(times)

    assert median_ms("/api/v1/jobs?external_ref=LIMS%2F4321") < 50
    assert median_ms("/api/v1/jobs/by-ref/LIMS%2F4321") < 50
    assert client.get("/api/v1/jobs/by-ref/LIMS/4321", headers=headers).json()["external_ref"] == (
        "LIMS/4321"
    )


def test_a_rest_job_gets_the_web_apps_default_priority(client) -> None:
    job = submit(client, api_key_headers(client))
    assert job["priority"] == 5
    form = (REPO / "frontend" / "src" / "pages" / "Jobs.tsx").read_text()
    assert "const [priority, setPriority] = useState(5);" in form
