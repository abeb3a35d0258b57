"""Failover on PostgreSQL with the real processes: the active server killed mid-ride, or
cut off from its lock.

Two servers on one database, agents given both URLs. The standby must take over within
10 s of the SIGKILL, the agents reconnect to it, and the jobs complete with every event
once, the car never holding two robots. An active whose lock session ends exits.
"""

from __future__ import annotations

import signal
import time

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.pool import NullPool

from backend.failover import EXIT_LOST
from labfleet_cli.stack import Stack
from tests.backend.test_failover import cut_the_lock_holder
from tests.integration.conftest import job_done, robots_ready
from tests.integration.test_faults import car, phase
from tests.integration.test_multifloor import UP, max_occupants

pytestmark = pytest.mark.alone  # see Makefile: run with nothing beside it

TAKEOVER_S = 10.0  # the bound, from the kill to the standby serving as active


def query(stack: Stack, sql: str, **params: object) -> list[tuple]:
    """Rows from the servers' PostgreSQL database."""
    assert stack.database_url is not None
    engine = create_engine(stack.database_url, poolclass=NullPool)
    try:
        with engine.connect() as connection:
            return [tuple(row) for row in connection.execute(text(sql), params)]
    finally:
        engine.dispose()


def robot_event_seqs(stack: Stack, job_id: int) -> list[int]:
    return [
        seq
        for (seq,) in query(
            stack,
            "SELECT robot_event_seq FROM job_events WHERE job_id = :job "
            "AND robot_event_seq IS NOT NULL ORDER BY robot_event_seq",
            job=job_id,
        )
    ]


@pytest.mark.parametrize("stack", ["postgresql"], indirect=True)
def test_the_standby_takes_over_when_the_active_is_killed_mid_ride(stack: Stack) -> None:
    stack.start_server()
    stack.start_server(name="server2", status="standby")
    stack.start_fleet(["1A", "2B"], speed=25, batteries=[95, 90])  # agents get both URLs
    stack.wait_for(lambda: robots_ready(stack, ["1A", "2B"]), timeout=60)
    first = stack.api("POST", "/jobs", UP)
    stack.wait_for(lambda: phase(stack, first["id"]) == "elevator_ride", timeout=300)
    rider = stack.api("GET", f"/jobs/{first['id']}")["robot_id"]
    second = stack.api("POST", "/jobs", {"source": "st_liquid_handler", "destination": "st_pcr"})
    assert stack.health("server2")["status"] == "standby"

    killed = time.monotonic()
    stack.kill("server", signal.SIGKILL)
    assert query(stack, "SELECT elevator_id, holder FROM elevator_leases") == [("E1", rider)]
    stack.wait_healthy(TAKEOVER_S + 5, name="server2")
    takeover = time.monotonic() - killed
    print(f"takeover {takeover:.1f} s after the SIGKILL")
    assert takeover < TAKEOVER_S, f"the standby took {takeover:.1f} s to take over"
    stack.use("server2")
    stack.wait_for(lambda: all(r["connected"] for r in stack.api("GET", "/robots")), timeout=60)
    print(f"both agents back {time.monotonic() - killed:.1f} s after the SIGKILL")

    for job in (first, second):
        done = stack.wait_for(lambda j=job: job_done(stack, j["id"]), timeout=400)
        assert done["status"] == "completed", done
        seqs = [e["seq"] for e in done["events"]]
        assert seqs == list(range(1, len(seqs) + 1)), "an event was lost or stored twice"
        robot_seqs = robot_event_seqs(stack, job["id"])
        assert robot_seqs == list(range(1, len(robot_seqs) + 1)), "a robot event was lost"
        kinds = [e["kind"] for e in done["events"]]
        assert kinds.count("accepted") == kinds.count("finished") == 1, kinds
    assert "reconnected" in [e["kind"] for e in stack.api("GET", f"/jobs/{first['id']}")["events"]]
    assert [j["id"] for j in stack.api("GET", "/jobs")] == [second["id"], first["id"]]
    stack.wait_for(lambda: car(stack)["holder"] is None, timeout=60)
    assert query(stack, "SELECT elevator_id, holder FROM elevator_leases") == []
    assert max_occupants(stack) == 1, "two robots were in the car at once"


@pytest.mark.parametrize("stack", ["postgresql"], indirect=True)
def test_an_active_that_loses_its_lock_exits_and_the_standby_takes_over(stack: Stack) -> None:
    stack.start_server()
    stack.start_server(name="server2", status="standby")
    assert stack.database_url is not None
    cut_the_lock_holder(stack.database_url)
    assert stack.processes["server"].wait(10) == EXIT_LOST  # it stopped acting at once
    stack.wait_healthy(TAKEOVER_S, name="server2")
