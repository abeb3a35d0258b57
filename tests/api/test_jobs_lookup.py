"""Lookup for integrators: by external_ref (filter and one job), and Idempotency-Key reuse."""

from __future__ import annotations

import statistics
import time
from datetime import UTC, datetime, timedelta
from urllib.parse import quote

import pytest

from backend.db.models import JobRow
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


def insert_jobs(client, count: int) -> datetime:
    """`count` ended jobs straight into the database, one a second from a day ago (the
    n-th: ref `LIMS/n`, created by `lims-a` or, each tenth, `lims-b`; every third from
    `st_incubator`); the time of the first."""
    start = datetime.now(UTC) - timedelta(days=1)
    rows = [
        {
            "source": "st_incubator" if n % 3 == 0 else "st_sample_prep",
            "destination": "st_centrifuge",
            "floors": [2],
            "priority": 0,
            "external_ref": f"LIMS/{n}",
            "note": "",
            "status": "failed" if n % 7 == 0 else "completed",
            "created_by": "lims-b" if n % 10 == 0 else "lims-a",
            "created_at": start + timedelta(seconds=n),
            "updated_at": start + timedelta(seconds=n),
        }
        for n in range(count)
    ]
    with client.app.state.sessions() as session:
        session.execute(JobRow.__table__.insert(), rows)
        session.commit()
    return start


def pages(client, headers, **params) -> list[list[dict]]:
    """Every page of GET /jobs with `params`, following X-Next-Cursor."""
    out = []
    while True:
        answer = client.get("/api/v1/jobs", params=params, headers=headers)
        assert answer.status_code == 200, answer.text
        out.append(answer.json())
        cursor = answer.headers.get("x-next-cursor")
        if cursor is None:
            return out
        params = {**params, "cursor": cursor}


def test_cursor_pages_with_filters_cover_each_job_once(client) -> None:
    start = insert_jobs(client, 400)
    headers = login(client)
    walked = pages(client, headers, created_by="lims-b", limit=7)
    ids = [job["id"] for page in walked for job in page]
    assert len(ids) == 40 == len(set(ids)) and ids == sorted(ids, reverse=True)
    assert all(len(page) == 7 for page in walked[:-1]) and len(walked) == 6
    assert {job["created_by"] for page in walked for job in page} == {"lims-b"}
    failed_from = pages(client, headers, status="failed", station="st_incubator", limit=5)
    jobs = [job for page in failed_from for job in page]
    assert len(jobs) == len([n for n in range(400) if n % 7 == 0 and n % 3 == 0])
    assert all(j["status"] == "failed" and j["source"] == "st_incubator" for j in jobs)
    window = client.get(
        "/api/v1/jobs",
        params={
            "created_after": (start + timedelta(seconds=100)).isoformat(),
            "created_before": (start + timedelta(seconds=110)).isoformat(),
            "limit": 1000,
        },
        headers=headers,
    ).json()
    assert sorted(j["external_ref"] for j in window) == sorted(f"LIMS/{n}" for n in range(100, 110))
    assert (
        "x-next-cursor"
        not in client.get("/api/v1/jobs", params={"limit": 1000}, headers=headers).headers
    )
    bad = client.get("/api/v1/jobs", params={"cursor": "abc"}, headers=headers)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "cursor"]
    bad = client.get("/api/v1/jobs", params={"created_after": "yesterday"}, headers=headers)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "created_after"]


@pytest.mark.alone
def test_lookup_and_pages_among_10000_jobs_are_fast(client) -> None:
    insert_jobs(client, 10_000)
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
    assert median_ms("/api/v1/jobs?limit=100") < 50
    assert median_ms("/api/v1/jobs?limit=100&cursor=200") < 50  # the last page
    assert median_ms("/api/v1/jobs?limit=100&status=failed&created_by=lims-b") < 50
    assert client.get("/api/v1/jobs/by-ref/LIMS/4321", headers=headers).json()["external_ref"] == (
        "LIMS/4321"
    )


def test_a_rest_job_gets_the_web_apps_default_priority(client) -> None:
    job = submit(client, api_key_headers(client))
    assert job["priority"] == 5
    form = (REPO / "frontend" / "src" / "pages" / "Jobs.tsx").read_text()
    assert "const [priority, setPriority] = useState(5);" in form
