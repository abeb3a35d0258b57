"""A LIMS's webhook receiver hears every step of a multifloor job exactly once (by
`webhook-id`), verified with the Standard Webhooks library, although it was down for a while
and the server was killed and restarted in between; on the real processes."""

from __future__ import annotations

import signal

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready
from tests.webhook_receiver import Receiver

UP = {"source": "st_sample_prep", "destination": "st_plate_reader"}  # floor 2 -> 3
STEPS = ["job.created", "job.assigned", "job.picked_up", "job.delivered", "job.completed"]


def test_every_step_arrives_once_in_order_across_an_outage_and_a_restart(stack: Stack) -> None:
    stack.env.update(
        {
            "LABFLEET_WEBHOOK_ALLOW_PRIVATE": "true",  # the receiver is on 127.0.0.1
            "LABFLEET_WEBHOOK_RETRY_BASE_S": "0.2",
            "LABFLEET_WEBHOOK_RETRY_MAX_S": "1",
            "LABFLEET_WEBHOOK_POLL_S": "0.2",
        }
    )
    receiver = Receiver().start()
    port = receiver.server.server_address[1] if receiver.server else 0
    try:
        stack.start_fleet(["1A"], speed=25)
        stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
        hook = stack.api("POST", "/webhooks", {"url": receiver.url, "events": STEPS})
        receiver.secret = hook["secret"]
        job = stack.api("POST", "/jobs", UP)
        stack.wait_for(lambda: "job.assigned" in receiver.types(), timeout=60)

        receiver.stop()  # the LIMS is down from here on
        stack.wait_for(lambda: stack.api("GET", f"/jobs/{job['id']}")["picked_up_at"], timeout=300)
        stack.kill("server", signal.SIGKILL)  # pending deliveries are only in the database
        stack.start_server()
        done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=400)
        assert done["status"] == "completed", done["reason"]
        assert 3 in done["floors"] and 2 in done["floors"]
        log = stack.api("GET", f"/webhooks/{hook['id']}/deliveries")
        assert any(d["status"] == "pending" and d["attempts"] > 0 for d in log), log

        receiver.start(port)  # back up: everything that waited arrives
        stack.wait_for(lambda: len(receiver.unique()) >= len(STEPS), timeout=60)
        stack.wait_for(
            lambda: all(
                d["status"] == "delivered"
                for d in stack.api("GET", f"/webhooks/{hook['id']}/deliveries")
            ),
            timeout=30,
        )
        assert receiver.types() == STEPS
        assert all(item.verified for item in receiver.received)
        assert {item.payload["data"]["id"] for item in receiver.unique()} == {job["id"]}
        delivered = receiver.unique()[3].payload["data"]
        assert delivered["delivered_station"] == "st_plate_reader"
        assert delivered["status"] == "running"  # delivered before the robot is home
    finally:
        receiver.stop()
