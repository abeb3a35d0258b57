"""A map edit over REST reaches the running agents; a job keeps the version it started with."""

from __future__ import annotations

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready


def test_edit_reaches_agents_and_running_job_keeps_its_version(stack: Stack) -> None:
    stack.start_fleet(["1A"], speed=20)
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    assert stack.api("GET", "/robots/1A")["map_version"] == 1

    job = stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_centrifuge"})
    stack.wait_for(lambda: stack.api("GET", f"/jobs/{job['id']}")["status"] == "running", 60)

    # A map editor adds a ceiling landmark beside the backbone while the job runs.
    landmark = {"id": 2990, "x": 5.0, "y": 1.0, "orientation": -90.0, "height": 2.4}
    saved = stack.api("PUT", "/map/floors/2/landmarks/2990?note=extra%20landmark", landmark)
    assert saved["version"] == 2

    robot = stack.wait_for(
        lambda: (r := stack.api("GET", "/robots/1A"))["map_version"] == 2 and r, timeout=30
    )
    assert robot["connected"]
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=180)
    assert done["status"] == "completed"
    assert done["map_version"] == 1  # dispatched before the edit

    later = stack.api("POST", "/jobs", {"source": "st_incubator", "destination": "st_sealer"})
    done_later = stack.wait_for(lambda: job_done(stack, later["id"]), timeout=180)
    assert done_later["status"] == "completed"
    assert done_later["map_version"] == 2
