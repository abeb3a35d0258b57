"""Jobs between floors through the elevator (paper 3.3-3.4), on the real processes."""

from __future__ import annotations

import asyncio
import math

from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from robot_agent.rmc import ElevatorControllerClient
from tests.integration.conftest import job_done, robots_ready

UP = {"source": "st_sample_prep", "destination": "st_plate_reader"}  # floor 2 -> 3
DOWN = {"source": "st_lc_ms", "destination": "st_centrifuge"}  # floor 3 -> 2


def max_occupants(stack: Stack, elevator_id: str = "E1") -> int:
    async def ask() -> int:
        client = ElevatorControllerClient()
        await client.connect("127.0.0.1", stack.sim_controllers[elevator_id])
        try:
            return (await client.occupants()).max_ever
        finally:
            await client.close()

    return asyncio.run(ask())


def on_charger(stack: Stack, index: BuildingIndex, robot_id: str) -> bool:
    robot = stack.api("GET", f"/robots/{robot_id}")
    charger = index.station_node(robot["charger"] or stack.sim_robots[robot_id].charger)
    pose = robot["pose"]
    return bool(
        charger
        and pose
        and pose["floor"] == charger.floor
        and math.dist((pose["x"], pose["y"]), (charger.x, charger.y)) < 0.08
    )


def details(job: dict) -> str:
    return " | ".join(e["detail"] for e in job["events"])


def test_three_robots_cross_floors_both_ways_one_car_at_a_time(stack: Stack) -> None:
    robots = ["1A", "2B", "3C"]
    stack.start_fleet(robots, speed=25, batteries=[95, 90, 85])
    stack.wait_for(lambda: robots_ready(stack, robots), timeout=60)
    jobs = [
        stack.api("POST", "/jobs", body)
        for body in (UP, DOWN, {"source": "st_incubator", "destination": "st_pcr"})
    ]
    done = [stack.wait_for(lambda j=j: job_done(stack, j["id"]), timeout=400) for j in jobs]

    assert [d["status"] for d in done] == ["completed"] * 3, [d["reason"] for d in done]
    assert {d["robot_id"] for d in done} == set(robots)  # all three ran at once
    for d in done:
        assert 3 in d["floors"] and 2 in d["floors"]
        assert "elevator_ride" in [e["phase"] for e in d["events"]]
    assert max_occupants(stack) == 1, "two robots were in the car at once"
    assert all(e["holder"] is None for e in stack.api("GET", "/elevators"))


def test_failed_presses_fall_back_to_the_elevator_controller(
    stack: Stack, building_index: BuildingIndex
) -> None:
    stack.start_fleet(["1A"], speed=25, sim_extra=["--fail-press", "1.0"])
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    job = stack.api("POST", "/jobs", UP)
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=300)
    assert done["status"] == "completed", done["reason"]
    assert "elevator controller (AEC)" in details(done)
    # The pose arrives as soft state, shortly after the `finished` event.
    stack.wait_for(lambda: on_charger(stack, building_index, "1A"), timeout=30)


def test_no_presses_and_no_controller_is_elevator_failure_and_robot_goes_home(
    stack: Stack, building_index: BuildingIndex
) -> None:
    stack.start_fleet(["1A"], speed=25, sim_extra=["--fail-press", "1.0", "--controller-offline"])
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    job = stack.api("POST", "/jobs", UP)
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=300)
    assert done["status"] == "failed"
    assert done["reason"] == "elevator_failure"
    stack.wait_for(lambda: on_charger(stack, building_index, "1A"), timeout=60)
    assert all(e["holder"] is None for e in stack.api("GET", "/elevators"))


def test_cancel_during_the_ride_releases_the_lease(
    stack: Stack, building_index: BuildingIndex
) -> None:
    stack.start_fleet(["1A"], speed=30)
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    job = stack.api("POST", "/jobs", UP)
    stack.wait_for(
        lambda: stack.api("GET", f"/jobs/{job['id']}")["phase"] == "elevator_ride", timeout=300
    )
    assert stack.api("GET", "/elevators")[0]["holder"] == "1A"
    stack.api("POST", f"/jobs/{job['id']}/cancel")
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=300)
    assert done["status"] == "cancelled"
    assert all(e["holder"] is None for e in stack.api("GET", "/elevators"))
    stack.wait_for(lambda: on_charger(stack, building_index, "1A"), timeout=60)
    assert max_occupants(stack) == 1


def test_a_job_the_battery_cannot_finish_waits_for_a_charge_and_is_not_lost(stack: Stack) -> None:
    stack.env["LABFLEET_MIN_BATTERY_PERCENT"] = "5"
    stack.start_fleet(["1A"], speed=25, batteries=[11])
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    job = stack.api("POST", "/jobs", UP)
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=400)
    assert done["status"] == "completed", done["reason"]
    low = [e for e in done["events"] if e["reason"] == "battery_low"]
    assert low and low[0]["kind"] == "problem"
    phases = [e["phase"] for e in done["events"] if e["kind"] == "phase"]
    assert phases.index("charging") < phases.index("to_source")
