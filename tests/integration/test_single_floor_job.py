"""A job from a LIMS (API key over REST) through the real server, agents and simulator."""

from __future__ import annotations

import math

from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from tests.integration.conftest import ON_EVERY_DATABASE, job_done, robots_ready

TRAVEL_ORDER = ["to_source", "grasping", "to_destination", "placing", "to_charger", "docking"]


@ON_EVERY_DATABASE
def test_job_goes_to_highest_battery_and_ends_on_charger(
    stack: Stack, building_index: BuildingIndex
) -> None:
    robots = ["1A", "2B", "3C"]
    stack.start_fleet(robots, speed=25, batteries=[70, 92, 81])
    stack.wait_for(lambda: robots_ready(stack, robots), timeout=60)
    key = stack.api("POST", "/api-keys", {"name": "lims"})["key"]

    job = stack.api(
        "POST",
        "/jobs",
        {"source": "st_sample_prep", "destination": "st_centrifuge", "external_ref": "LIMS-1"},
        token=key,
    )
    assert job["status"] in ("queued", "assigned")
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=180)

    assert done["status"] == "completed", done
    assert done["robot_id"] == "2B"  # the highest battery
    phases = [e["phase"] for e in done["events"] if e["kind"] == "phase"]
    assert [ph for ph in phases if ph in TRAVEL_ORDER] == TRAVEL_ORDER
    kinds = [e["kind"] for e in done["events"]]
    assert kinds[:3] == ["created", "assigned", "accepted"] and kinds[-1] == "finished"
    seqs = [e["seq"] for e in done["events"]]
    assert seqs == sorted(set(seqs))

    charger = building_index.station_node(stack.sim_robots["2B"].charger)
    assert charger is not None

    def home() -> dict | None:
        # The pose arrives as soft state, shortly after the `finished` event.
        robot = stack.api("GET", "/robots/2B")
        pose = robot["pose"]
        at_charger = (
            pose["floor"] == charger.floor
            and math.dist((pose["x"], pose["y"]), (charger.x, charger.y)) < 0.08
        )
        return robot if at_charger else None

    robot = stack.wait_for(home, timeout=30)
    assert robot["current_job"] is None
