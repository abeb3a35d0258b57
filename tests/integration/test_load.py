"""Hostile load on the real server: it keeps answering and loses nothing.

Every attack of benchmarks/hostile_load.py at once (job clients flat out, password
guessers, events websockets that never read, robot sockets with bad tokens) at its full
size (64 job clients, 32 guessers, 500 + 500 sockets), for 15 s while three simulated
robots run urgent jobs. Whatever the timing on the machine at hand (the benchmark runs the full
mix and reports /health latency against its aim), this must hold: every /health probe is
answered, nothing fails with a 500, every acknowledged job is stored exactly once, the
robots' jobs complete, and right after the load the server is as before.
"""

from __future__ import annotations

import asyncio
import sqlite3
import sys
import time

import pytest

from labfleet_cli.stack import Stack
from tests.conftest import REPO
from tests.integration.conftest import job_done, robots_ready

sys.path.insert(0, str(REPO / "benchmarks"))  # the load generator is the benchmark's
import hostile_load as hostile

pytestmark = pytest.mark.alone  # see Makefile: run with nothing beside it


def test_hostile_load_freezes_nothing_and_loses_nothing(stack: Stack) -> None:
    stack.start_fleet(hostile.ROBOTS, speed=25, batteries=[95, 90, 85])
    stack.wait_for(lambda: robots_ready(stack, hostile.ROBOTS), timeout=60)
    urgent = [stack.api("POST", "/jobs", hostile.URGENT) for _ in range(3)]

    tally = asyncio.run(hostile.hostile_load(stack, stack.admin_token(), mix=hostile.FULL))

    assert tally.health_ms and tally.health_failures == 0, "the server stopped answering"
    assert tally.events_open >= 450, tally.events_open  # the stream took them all
    assert tally.refused_robots > 100  # bad tokens were refused, again and again
    assert tally.answers.get(201, 0) > 100, tally.answers
    assert tally.answers.get(500, 0) == 0, tally.answers

    # Right after the load the server is as before: quick answers, robots connected.
    deadline = time.monotonic() + 5
    stack.wait_for(lambda: all(r["connected"] for r in stack.api("GET", "/robots")), timeout=5)
    started = time.monotonic()
    stack.api("GET", "/health", auth=False)
    assert time.monotonic() - started < 1.0 and time.monotonic() < deadline + 1
    for job in urgent:
        done = stack.wait_for(lambda j=job: job_done(stack, j["id"]), timeout=300)
        assert done["status"] == "completed", done

    # Every acknowledged job is stored, once.
    with sqlite3.connect(stack.run_dir / "labfleet.db") as db:
        rows = db.execute("SELECT external_ref FROM jobs WHERE external_ref IS NOT NULL").fetchall()
    stored = [ref for (ref,) in rows]
    assert len(stored) == len(set(stored)), "a job was stored twice"
    assert tally.acknowledged <= set(stored), "an acknowledged job was lost"
