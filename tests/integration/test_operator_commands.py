"""Operators' commands on a real simulated robot (issue 19): pause and resume, send to the
charger, out of service; and an elevator out of service holding back the jobs that ride it.

One stack for the module. Robot 1A starts on charger 2A, but its home charger is 2B: "send
to charger" has somewhere to drive to. The tests run in file order, each leaving the robot
idle on its home charger.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest

from labfleet_cli.stack import ApiError, SimRobot, Stack
from maps.index import BuildingIndex
from tests.integration.conftest import job_done, robots_ready
from tests.integration.test_multifloor import on_charger

LOCAL = {"source": "st_sample_prep", "destination": "st_centrifuge"}  # floor 2
UP = {"source": "st_sample_prep", "destination": "st_plate_reader"}  # floor 2 -> 3
HOME = "ch_2b"


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("commands") / "run") as running:
        running.start_sim(["1A"], speed=25)
        running.watch_sim_controllers()
        running.start_server()
        started_on = running.sim_robots["1A"]
        assert started_on.charger == "ch_2a"
        running.sim_robots["1A"] = SimRobot("1A", started_on.port, HOME)
        running.start_agent("1A")
        running.wait_for(lambda: robots_ready(running, ["1A"]), timeout=60)
        yield running


def robot(stack: Stack) -> dict:
    return stack.api("GET", "/robots/1A")


def near(pose: dict, node) -> float:
    return (
        math.dist((pose["x"], pose["y"]), (node.x, node.y)) if pose["floor"] == node.floor else 1e9
    )


def test_send_to_charger_drives_home_and_docks(stack: Stack, building_index: BuildingIndex) -> None:
    assert near(robot(stack)["pose"], building_index.station_node("ch_2a")) < 0.2
    answer = stack.api("POST", "/robots/1A/go-charge")
    assert answer["id"] == "1A"
    stack.wait_for(lambda: robot(stack)["phase"] in ("to_charger", "docking"), timeout=30)
    assert robot(stack)["status"] == "executing"  # busy: dispatch gives it nothing meanwhile
    stack.wait_for(lambda: on_charger(stack, building_index, "1A"), timeout=60)
    stack.wait_for(lambda: robot(stack)["phase"] is None, timeout=30)
    docked = robot(stack)
    assert all(b["charging"] for b in docked["batteries"]), docked["batteries"]
    assert near(docked["pose"], building_index.station_node(HOME)) < 0.1


def test_out_of_service_robot_gets_no_jobs_until_back(stack: Stack) -> None:
    with pytest.raises(ApiError) as refused:
        stack.api("POST", "/robots/1A/out-of-service", {"reason": ""})
    assert refused.value.status == 422 and "reason" in str(refused.value)
    taken = stack.api("POST", "/robots/1A/out-of-service", {"reason": "gripper repair"})
    assert (taken["out_of_service"], taken["service_reason"], taken["service_by"]) == (
        True,
        "gripper repair",
        "admin",
    )
    job = stack.api("POST", "/jobs", LOCAL)
    # Several dispatch passes (every second or sooner) go by with the robot idle.
    deadline = time.monotonic() + 4
    while time.monotonic() < deadline:
        assert stack.api("GET", f"/jobs/{job['id']}")["status"] == "queued"
        time.sleep(0.5)
    assert robot(stack)["status"] in ("idle", "charging")
    back = stack.api("POST", "/robots/1A/in-service")
    assert (back["out_of_service"], back["service_reason"]) == (False, None)
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=120)
    assert (done["status"], done["robot_id"]) == ("completed", "1A")
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)


def test_pause_stops_the_robot_and_resume_finishes_the_job(stack: Stack) -> None:
    job = stack.api("POST", "/jobs", LOCAL)
    stack.wait_for(
        lambda: stack.api("GET", f"/jobs/{job['id']}")["phase"] in ("to_source", "to_destination"),
        timeout=60,
    )
    paused = stack.api("POST", "/robots/1A/pause", {"reason": "spill on the floor"})
    assert paused["paused"] is True
    # It finishes the step it is in, then stands: the pose stops changing.
    still = stack.wait_for(lambda: _standing(stack), timeout=30)
    time.sleep(3)  # world seconds x25: it would have crossed the lab by now
    after = robot(stack)
    assert math.dist((after["pose"]["x"], after["pose"]["y"]), still) < 0.01
    held = stack.api("GET", f"/jobs/{job['id']}")
    assert held["status"] == "running"
    assert any(
        e["kind"] == "paused" and "spill on the floor" in e["detail"] for e in held["events"]
    )
    assert stack.api("POST", "/robots/1A/resume")["paused"] is False
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=120)
    assert done["status"] == "completed", done["reason"]
    assert [e["kind"] for e in done["events"]].count("resumed") == 1
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)


def _standing(stack: Stack) -> tuple[float, float] | None:
    """The robot's position if it has not moved over a second."""
    first = robot(stack)["pose"]
    time.sleep(1.0)
    second = robot(stack)["pose"]
    here = (second["x"], second["y"])
    return here if math.dist((first["x"], first["y"]), here) < 0.005 else None


def test_a_job_riding_an_elevator_out_of_service_waits_and_runs_once_it_is_back(
    stack: Stack,
) -> None:
    car = stack.api("POST", "/elevators/E1/out-of-service", {"reason": "door sensor repair"})
    assert (car["out_of_service"], car["service_reason"], car["service_by"]) == (
        True,
        "door sensor repair",
        "admin",
    )
    upstairs = stack.api("POST", "/jobs", UP)
    local = stack.api("POST", "/jobs", LOCAL)  # submitted later, but needs no elevator
    held = stack.api("GET", f"/jobs/{upstairs['id']}")
    assert held["waiting_for"] == "elevator E1 is out of service: door sensor repair"
    assert held["events"][-1]["kind"] == "held"
    # The job that needs no elevator is dispatched past the one that waits.
    done = stack.wait_for(lambda: job_done(stack, local["id"]), timeout=120)
    assert done["status"] == "completed"
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    time.sleep(2)  # dispatch passes with the robot idle
    still = stack.api("GET", f"/jobs/{upstairs['id']}")
    assert (still["status"], still["waiting_for"]) == ("queued", held["waiting_for"])
    # Kept in the database: the panel's list says so too.
    listed = {e["id"]: e for e in stack.api("GET", "/elevators")}
    assert listed["E1"]["out_of_service"] is True
    # The panel's view of the car, from its controller.
    assert listed["E1"]["controller"] == "ok", listed["E1"]
    assert listed["E1"]["car_floor"] in (2, 3) and listed["E1"]["door"] in ("open", "closed")
    back = stack.api("POST", "/elevators/E1/in-service")
    assert back["out_of_service"] is False
    finished = stack.wait_for(lambda: job_done(stack, upstairs["id"]), timeout=300)
    assert finished["status"] == "completed", finished["reason"]
    assert finished["waiting_for"] is None
    kinds = [e["kind"] for e in finished["events"]]
    assert kinds.index("held") < kinds.index("released") < kinds.index("assigned")
    assert "elevator_ride" in [e["phase"] for e in finished["events"]]
