"""SIGKILL the server with one job running and one queued: both survive and complete."""

from __future__ import annotations

import signal
import time

from labfleet_cli.stack import Stack
from tests.integration.conftest import ON_EVERY_DATABASE, job_done, robots_ready


@ON_EVERY_DATABASE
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


def test_a_job_that_ends_while_the_server_is_down_completes(stack: Stack) -> None:
    """The robot finishes while the server is down: its last events wait in the agent's
    outbox, the job is listed when it reconnects, and the replayed events complete it."""
    stack.start_fleet(["1A"], speed=15, batteries=[95])
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    job = stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_sealer"})
    stack.wait_for(lambda: stack.api("GET", f"/jobs/{job['id']}")["phase"] == "placing", 120)

    stack.kill("server", signal.SIGKILL)
    time.sleep(20)  # 300 s of robot time at speed 15: placed, home and docked meanwhile
    stack.start_server()

    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=120)
    assert done["status"] == "completed", done
    kinds = [e["kind"] for e in done["events"]]
    assert "reconnected" in kinds and kinds[-1] == "finished", kinds
