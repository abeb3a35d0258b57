"""Values a database may not store are refused alike on SQLite and PostgreSQL (422, not 500),
and integers are 64-bit on both (PostgreSQL's INTEGER has 32 bits, its BIGINT 64)."""

from __future__ import annotations

import pytest

from tests.factories import FakeRobot, create_robot, login, post_job

JOB = {"source": "st_sample_prep", "destination": "st_centrifuge"}


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/robots", {"id": "9Z", "name": "n" * 129}),  # robots.name is VARCHAR(128)
        ("/robots", {"id": "9Z", "charger": "c" * 65}),  # robots.charger is VARCHAR(64)
        ("/robots", {"id": "9Z", "name": "a\x00b"}),  # PostgreSQL text has no NUL
        ("/jobs", {**JOB, "note": "a\x00b"}),
        ("/jobs", {**JOB, "external_ref": "a\x00b"}),
        ("/api-keys", {"name": "a\x00b"}),
    ],
    ids=["long-robot-name", "long-charger", "nul-robot-name", "nul-note", "nul-ref", "nul-key"],
)
def test_unstorable_text_is_422_and_nothing_is_saved(client, path: str, body: dict) -> None:
    headers = login(client)
    response = client.post(f"/api/v1{path}", json=body, headers=headers)
    assert response.status_code == 422, response.text
    assert client.get("/api/v1/robots", headers=headers).json() == []
    assert client.get("/api/v1/jobs", headers=headers).json() == []


def test_nul_in_a_map_note_is_422(client) -> None:
    editor = login(client)
    building = client.get("/api/v1/map", headers=editor).json()["building"]
    response = client.put(
        "/api/v1/map", json={"building": building, "note": "a\x00b"}, headers=editor
    )
    assert response.status_code == 422, response.text
    response = client.delete(
        "/api/v1/map/floors/2/doors/D2", params={"note": "a\x00b"}, headers=editor
    )
    assert response.status_code == 422, response.text
    assert [v["version"] for v in client.get("/api/v1/map/versions", headers=editor).json()] == [1]


def test_ids_beyond_32_bits_are_looked_up_not_an_error(client) -> None:
    headers = login(client)
    assert client.get(f"/api/v1/jobs/{2**40}", headers=headers).status_code == 404
    assert client.get(f"/api/v1/map/versions/{2**40}", headers=headers).status_code == 404


def test_a_robot_event_seq_beyond_32_bits_is_stored(client) -> None:
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    try:
        job_id = post_job(client, headers)
        robot.take_job()
        robot.event(job_id, 2**40, "accepted")
        robot.event(job_id, 2**40, "accepted")  # a duplicate: acked again, stored once
        robot.event(job_id, 2**40 + 1, "started", phase="to_source")
        job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
        assert (job["status"], job["phase"]) == ("running", "to_source")
        assert [e["kind"] for e in job["events"]] == ["created", "assigned", "accepted", "started"]
    finally:
        robot.close()
