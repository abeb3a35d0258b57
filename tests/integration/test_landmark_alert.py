"""A ceiling landmark the server's map lacks (issue 21 item 1), through the real processes:
the simulator has landmark 2108, the server's map does not. Jobs under it complete, the
robot reports it, and the map editors get one alert for it, however often it is driven.
The same run checks the robot-assisted survey's path (item 8): the offsets the robots read
reach the server and `labfleet map refine` reads what it serves."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from labfleet_cli.stack import Stack
from maps.io import default_building_path, load_building, save_building
from tests.integration.conftest import job_done, robots_ready

MISSING = 2108  # floor 2, (22, 5): on the backbone between st_sample_prep and st_centrifuge


def map_without(landmark_id: int, path: Path) -> Path:
    building = load_building(default_building_path())
    for floor in building.floors:
        floor.landmarks = [lm for lm in floor.landmarks if lm.id != landmark_id]
        floor.measurements = [
            m for m in floor.measurements if landmark_id not in (m.from_id, m.to_id)
        ]
    save_building(building, path)
    return path


def test_a_landmark_missing_from_the_map_raises_one_alert_and_jobs_complete(
    stack: Stack, tmp_path: Path
) -> None:
    stack.map_file = map_without(MISSING, tmp_path / "server-map.yaml")
    robots = ["1A", "2B"]
    stack.start_fleet(
        robots, speed=25, batteries=[90, 80], sim_extra=["--map", str(default_building_path())]
    )
    stack.wait_for(lambda: robots_ready(stack, robots), timeout=60)

    # Two jobs at once: one for each robot, both drive under the missing landmark.
    jobs = [
        stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_centrifuge"})
        for _ in robots
    ]
    message = f"landmark {MISSING} seen but not in the map version 1"
    ran_by = set()
    for job in jobs:
        done = stack.wait_for(lambda job=job: job_done(stack, job["id"]), timeout=180)
        assert done["status"] == "completed", done
        seen = [e for e in done["events"] if e["kind"] == "landmark_unknown"]
        assert [e["detail"] for e in seen] == [message]  # once per robot and map version
        ran_by.add(done["robot_id"])
    assert ran_by == set(robots)

    alerts = [a for a in stack.api("GET", "/alerts?active=true") if a["kind"] == "landmark_unknown"]
    assert [a["message"] for a in alerts] == [message]  # one alert for the map editors

    def readings() -> dict | None:
        served = stack.api("GET", "/map/survey/readings")
        return served if {p["robot_id"] for p in served["pairs"]} == set(robots) else None

    served = stack.wait_for(readings, timeout=10)
    assert served["map_version"] == 1
    pairs = {(p["from_id"], p["to_id"]) for p in served["pairs"]}
    assert (2106, 2107) in pairs  # neighbours on the backbone both robots drove
    assert all(MISSING not in pair for pair in pairs)  # not in the map: not counted
    saved = tmp_path / "readings.json"
    saved.write_text(json.dumps(served))
    command = [sys.executable, "-m", "labfleet_cli.main", "map", "refine", str(stack.map_file)]
    from_file = subprocess.run([*command, str(saved)], capture_output=True, text=True, timeout=60)
    assert from_file.returncode in (0, 1), from_file.stderr
    assert from_file.stdout.splitlines()[0].endswith("readings (map version 1)")
    from_server = subprocess.run(
        [*command, "--server", stack.base_url],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "LABFLEET_TOKEN": stack.admin_token()},
    )
    assert from_server.returncode in (0, 1), from_server.stderr
    assert from_server.stdout == from_file.stdout  # the same readings, the same suggestions
