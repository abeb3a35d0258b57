"""ETAs of a multifloor job on the real processes (server, simulator, agent): present from
submission, re-estimated as the robot's phases arrive (a move of more than 30 s is sent as
`job.eta_changed`, verified by a Standard Webhooks receiver), cleared as they pass."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready
from tests.webhook_receiver import Receiver

UP = {"source": "st_sample_prep", "destination": "st_plate_reader"}  # floor 2 -> 3


def when(text: str | None) -> datetime | None:
    return datetime.fromisoformat(text) if text else None


def test_a_multifloor_jobs_etas_follow_it_to_delivery(stack: Stack) -> None:
    stack.env.update({"LABFLEET_WEBHOOK_ALLOW_PRIVATE": "true", "LABFLEET_WEBHOOK_POLL_S": "0.2"})
    receiver = Receiver().start()
    try:
        stack.start_fleet(["1A"], speed=25)
        stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
        hook = stack.api("POST", "/webhooks", {"url": receiver.url, "events": ["job.eta_changed"]})
        receiver.secret = hook["secret"]
        submitted = datetime.now(UTC) - timedelta(seconds=1)
        job = stack.api("POST", "/jobs", UP)
        first = stack.wait_for(
            lambda: (j := stack.api("GET", f"/jobs/{job['id']}"))["eta_delivery"] and j
        )
        assert submitted < when(first["eta_pickup"]) < when(first["eta_delivery"])

        # The fleet learns how fast this (simulated, 25x) robot is from its first phases:
        # the estimate moves by far more than 30 s, and the receiver hears of it.
        def moved() -> dict | None:
            sent = [i.payload["data"] for i in receiver.unique()]
            return next(
                (
                    data
                    for data in sent
                    if data["eta_delivery"]
                    and abs(
                        (when(data["eta_delivery"]) - when(first["eta_delivery"])).total_seconds()
                    )
                    > 30
                ),
                None,
            )

        news = stack.wait_for(moved, timeout=120)
        assert all(item.verified for item in receiver.received)
        assert news["id"] == job["id"] and news["status"] in ("assigned", "running")

        picked = stack.wait_for(
            lambda: (j := stack.api("GET", f"/jobs/{job['id']}"))["picked_up_at"] and j,
            timeout=300,
        )
        if not picked["delivered_at"]:
            assert picked["eta_pickup"] is None
        done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=400)
        assert done["status"] == "completed", done["reason"]
        assert (done["eta_pickup"], done["eta_delivery"]) == (None, None)
        assert done["delivered_at"]
    finally:
        receiver.stop()
