"""Faults on the real processes: agents and the server killed mid-ride or holding a plate.

The elevator must never hold two robots, a lease must outlive a crash of the server or of
its holder's agent, and a plate left on a robot must go back before the robot works again.
"""

from __future__ import annotations

import signal
import sqlite3
import time

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready
from tests.integration.test_multifloor import UP, max_occupants


def phase(stack: Stack, job_id: int) -> str | None:
    return stack.api("GET", f"/jobs/{job_id}")["phase"]


def car(stack: Stack) -> dict:
    return next(e for e in stack.api("GET", "/elevators") if e["id"] == "E1")


def stored_leases(stack: Stack) -> dict[str, str]:
    """The leases in the server's database file (read while the server is down)."""
    with sqlite3.connect(stack.run_dir / "labfleet.db") as db:
        return dict(db.execute("SELECT elevator_id, holder FROM elevator_leases"))


def test_a_killed_rider_keeps_the_car_until_it_is_out(stack: Stack) -> None:
    stack.start_fleet(["1A", "2B"], speed=25, batteries=[95, 90])
    stack.wait_for(lambda: robots_ready(stack, ["1A", "2B"]), timeout=60)
    first = stack.api("POST", "/jobs", UP)
    stack.wait_for(lambda: phase(stack, first["id"]) == "elevator_ride", timeout=300)
    second = stack.api("POST", "/jobs", {"source": "st_liquid_handler", "destination": "st_pcr"})
    rider = stack.api("GET", f"/jobs/{first['id']}")["robot_id"]
    waiter = "2B" if rider == "1A" else "1A"
    stack.wait_for(lambda: car(stack)["queue"] == [waiter], timeout=300)

    stack.kill(f"agent-{rider}", signal.SIGKILL)
    time.sleep(3)  # the server must not pass the car on while the rider may be inside
    assert car(stack)["holder"] == rider
    assert stack.api("GET", f"/jobs/{second['id']}")["phase"] != "elevator_ride"

    stack.start_agent(rider)  # restarted in the car: it gets out, then lets the car go
    done = stack.wait_for(lambda: job_done(stack, second["id"]), timeout=400)
    assert done["status"] == "completed", done
    lost = stack.wait_for(lambda: job_done(stack, first["id"]), timeout=120)
    assert lost["status"] == "failed" and lost["reason"] == "lost", lost
    assert max_occupants(stack) == 1, "two robots were in the car at once"


def test_a_lease_survives_a_server_crash_mid_ride(stack: Stack) -> None:
    stack.start_fleet(["1A", "2B"], speed=25, batteries=[95, 90])
    stack.wait_for(lambda: robots_ready(stack, ["1A", "2B"]), timeout=60)
    first = stack.api("POST", "/jobs", UP)
    stack.wait_for(lambda: phase(stack, first["id"]) == "elevator_ride", timeout=300)
    rider = stack.api("GET", f"/jobs/{first['id']}")["robot_id"]
    second = stack.api("POST", "/jobs", {"source": "st_liquid_handler", "destination": "st_pcr"})

    stack.kill("server", signal.SIGKILL)
    assert stored_leases(stack) == {"E1": rider}, "the lease was not durable"
    stack.start_server()

    for job in (first, second):
        done = stack.wait_for(lambda j=job: job_done(stack, j["id"]), timeout=400)
        assert done["status"] == "completed", done
        seqs = [e["seq"] for e in done["events"]]
        assert seqs == list(range(1, len(seqs) + 1)), "an event was lost or stored twice"
    stack.wait_for(lambda: car(stack)["holder"] is None, timeout=60)
    assert max_occupants(stack) == 1, "two robots were in the car at once"


def test_a_plate_left_on_a_robot_goes_back_before_its_next_job(stack: Stack) -> None:
    stack.start_fleet(["1A"], speed=25, batteries=[95])
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    job = stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_sealer"})
    stack.wait_for(lambda: phase(stack, job["id"]) == "to_destination", timeout=300)
    stack.wait_for(lambda: stack.api("GET", "/robots/1A")["payload"], timeout=30)

    stack.kill("agent-1A", signal.SIGKILL)
    stack.start_agent("1A")

    def returned() -> dict | None:
        found = stack.api("GET", f"/jobs/{job['id']}")
        return found if "returned" in [e["kind"] for e in found["events"]] else None

    found = stack.wait_for(returned, timeout=300)
    assert (found["status"], found["reason"]) == ("failed", "lost")
    details = " | ".join(e["detail"] for e in found["events"])
    assert "st_sample_prep" in details, details  # the timeline says where the plate went
    stack.wait_for(lambda: stack.api("GET", "/robots/1A")["payload"] is None, timeout=60)

    again = stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_sealer"})
    done = stack.wait_for(lambda: job_done(stack, again["id"]), timeout=300)
    assert done["status"] == "completed", done
