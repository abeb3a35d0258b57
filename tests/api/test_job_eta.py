"""ETAs on jobs (issue 20): present while a job is open, re-estimated as its robot reports
phases, published on the events stream and sent as `job.eta_changed` when they move by more
than `eta_min_change_s` (30 s), cleared once passed."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime, timedelta

import pytest
from fastapi.testclient import TestClient

from tests.api.test_webhooks import make_client, subscribe
from tests.factories import FakeRobot, create_robot, events_of, eventually, login
from tests.webhook_receiver import Receiver

UP = {"source": "st_sample_prep", "destination": "st_plate_reader"}  # floor 2 -> 3


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    running = Receiver().start()
    yield running
    running.stop()


def get(client: TestClient, job_id: int) -> dict:
    return client.get(f"/api/v1/jobs/{job_id}", headers=login(client)).json()


def when(text: str | None) -> datetime | None:
    return datetime.fromisoformat(text) if text else None


def sent(receiver: Receiver, job_id: int) -> list[dict]:
    return [
        item.payload["data"]
        for item in receiver.unique()
        if item.payload["type"] == "job.eta_changed" and item.payload["data"]["id"] == job_id
    ]


def test_etas_follow_the_phases_move_the_webhook_and_clear(server_settings, receiver) -> None:
    with make_client(server_settings, eta_min_change_s=30.0) as client:
        hook = subscribe(client, receiver.url, ["job.eta_changed"])
        receiver.secret = hook["secret"]
        robot = FakeRobot(client, "1A", create_robot(client, "1A"))
        robot.connect()
        headers = login(client)
        first = client.post("/api/v1/jobs", json=UP, headers=headers).json()["id"]
        assert robot.take_job().job_id == first
        second = client.post("/api/v1/jobs", json=UP, headers=headers).json()["id"]

        # Both open jobs carry ETAs: after now, delivery after pick-up, the queued one after
        # the robot is home from the first.
        jobs = eventually(
            lambda: (
                (js := [get(client, j) for j in (first, second)])
                and all(j["eta_delivery"] for j in js)
                and js
            )
        )
        now = datetime.now(UTC) - timedelta(seconds=1)
        for job in jobs:
            assert now < when(job["eta_pickup"]) < when(job["eta_delivery"])
        assert when(jobs[1]["eta_pickup"]) > when(jobs[0]["eta_delivery"])
        listed = client.get("/api/v1/jobs?status=assigned,queued", headers=headers).json()
        assert {j["id"]: j["eta_delivery"] for j in listed} == {
            first: jobs[0]["eta_delivery"],
            second: jobs[1]["eta_delivery"],
        }
        # The LIMS heard of the first estimate of each.
        eventually(lambda: sent(receiver, first) and sent(receiver, second), timeout=10)
        assert sent(receiver, first)[0]["eta_delivery"] == jobs[0]["eta_delivery"]

        ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
        with client.websocket_connect(f"/api/v1/events?ticket={ticket}") as events:
            snapshot = events.receive_json()
            in_snapshot = {j["id"]: j for j in snapshot["jobs"]}
            assert in_snapshot[first]["eta_delivery"] == jobs[0]["eta_delivery"]
            # The robot reaches its source far sooner than the model's minutes: the
            # estimates learn it and move by more than 30 s.
            robot.event(first, 1, "accepted")
            robot.event(first, 2, "phase", phase="to_source")
            robot.event(first, 3, "phase", phase="grasping")
            streamed = None
            while streamed is None:
                for event in events_of(events.receive_json()):
                    job = event.get("job") or {}
                    if job.get("id") == first and job["eta_delivery"] != jobs[0]["eta_delivery"]:
                        streamed = job
        moved = when(streamed["eta_delivery"])
        assert moved is not None
        assert (when(jobs[0]["eta_delivery"]) - moved).total_seconds() > 30
        assert get(client, first)["eta_delivery"] == streamed["eta_delivery"]
        news = eventually(lambda: len(sent(receiver, first)) >= 2 and sent(receiver, first))
        assert news[-1]["eta_delivery"] == streamed["eta_delivery"]
        assert all(item.verified for item in receiver.received)

        # Picked up: no pick-up ETA any more; delivered: none at all.
        robot.event(first, 4, "phase", phase="to_destination")
        job = eventually(lambda: (j := get(client, first))["picked_up_at"] and j)
        assert job["eta_pickup"] is None and job["eta_delivery"] is not None
        robot.event(first, 5, "phase", phase="placing")
        robot.event(first, 6, "phase", phase="to_charger")
        job = get(client, first)
        assert job["delivered_at"] and (job["eta_pickup"], job["eta_delivery"]) == (None, None)
        robot.event(first, 7, "phase", phase="docking")
        robot.event(first, 8, "finished")
        robot.state("idle")
        job = get(client, first)
        assert job["status"] == "completed"
        assert (job["eta_pickup"], job["eta_delivery"]) == (None, None)
        # The second job is on the robot now, with ETAs of its own.
        assert robot.take_job().job_id == second
        assert eventually(lambda: get(client, second)["eta_delivery"])
        client.post(f"/api/v1/jobs/{second}/cancel", headers=headers)
        robot.event(second, 1, "cancelled", reason="cancelled")
        job = eventually(lambda: (j := get(client, second))["status"] == "cancelled" and j)
        assert (job["eta_pickup"], job["eta_delivery"]) == (None, None)
        robot.close()


def test_without_a_robot_a_queued_job_has_no_eta(client) -> None:
    job_id = client.post("/api/v1/jobs", json=UP, headers=login(client)).json()["id"]
    job = get(client, job_id)
    assert job["status"] == "queued"
    assert (job["eta_pickup"], job["eta_delivery"]) == (None, None)
