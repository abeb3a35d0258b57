"""SIGKILL the server with one job running and one queued: both survive and complete."""

from __future__ import annotations

import signal

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready


def test_server_killed_mid_job_loses_nothing(stack: Stack) -> None:
    stack.start_fleet(["1A"], speed=15, batteries=[95])
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    first = stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_sealer"})
    second = stack.api("POST", "/jobs", {"source": "st_incubator", "destination": "st_storage"})
    stack.wait_for(
        lambda: stack.api("GET", f"/jobs/{first['id']}")["phase"] in ("to_destination", "placing"),
        timeout=120,
    )
    assert stack.api("GET", f"/jobs/{second['id']}")["status"] == "queued"

    stack.kill("server", signal.SIGKILL)
    stack.start_server()

    for job in (first, second):
        done = stack.wait_for(lambda j=job: job_done(stack, j["id"]), timeout=240)
        assert done["status"] == "completed", done
        seqs = [e["seq"] for e in done["events"]]
        assert len(seqs) == len(set(seqs)), "an event was stored twice"
        assert seqs == list(range(1, len(seqs) + 1)), "an event was lost"
