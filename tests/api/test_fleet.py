"""Dispatch, durable queue, disconnects, leases and the events websocket, through fake robots."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.main import create_app
from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, eventually, login

JOB = {"source": "st_sample_prep", "destination": "st_centrifuge"}


def connect_fleet(client, batteries: dict[str, float]) -> dict[str, FakeRobot]:
    robots = {}
    for rid, battery in batteries.items():
        robots[rid] = FakeRobot(client, rid, create_robot(client, rid))
        robots[rid].connect(battery=battery)
    headers = login(client)
    eventually(
        lambda: all(
            r["batteries"] and r["batteries"][0]["percent"] == batteries[r["id"]]
            for r in client.get("/api/v1/robots", headers=headers).json()
        )
    )
    return robots


def test_job_goes_to_highest_battery(client) -> None:
    robots = connect_fleet(client, {"1A": 55, "2B": 93, "3C": 71})
    job = client.post("/api/v1/jobs", json=JOB, headers=login(client)).json()
    assign = robots["2B"].take_job()
    assert assign.job_id == job["id"]
    job = client.get(f"/api/v1/jobs/{job['id']}", headers=login(client)).json()
    assert (job["status"], job["robot_id"], job["map_version"]) == ("assigned", "2B", 1)
    assert client.get("/api/v1/robots/2B", headers=login(client)).json()["current_job"] == job["id"]
    for robot in robots.values():
        robot.close()


def test_tie_goes_to_lowest_id_and_low_battery_waits(client) -> None:
    robots = connect_fleet(client, {"3C": 80, "1A": 80, "2B": 10})
    headers = login(client)
    first = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
    assert robots["1A"].take_job().job_id == first["id"]
    second = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
    assert robots["3C"].take_job().job_id == second["id"]
    third = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
    assert client.get(f"/api/v1/jobs/{third['id']}", headers=headers).json()["status"] == "queued"
    robots["2B"].state("idle", battery=60)  # charged: now it is available
    assert robots["2B"].take_job().job_id == third["id"]
    for robot in robots.values():
        robot.close()


def test_queued_job_placed_when_robot_becomes_idle(client) -> None:
    robots = connect_fleet(client, {"1A": 90})
    headers = login(client)
    a = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
    b = client.post("/api/v1/jobs", json={**JOB, "priority": 5}, headers=headers).json()
    robot = robots["1A"]
    assert robot.take_job().job_id == a["id"]
    robot.event(a["id"], 1, "accepted")
    robot.state("executing", job_id=a["id"])
    robot.event(a["id"], 2, "finished")
    robot.state("idle")
    assert robot.take_job().job_id == b["id"]
    robot.close()


def test_queue_survives_restart(server_settings) -> None:
    with TestClient(create_app(server_settings)) as client:
        headers = login(client)
        token = create_robot(client, "1A")
        robot = FakeRobot(client, "1A", token)
        robot.connect()
        running = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
        robot.take_job()
        robot.event(running["id"], 1, "accepted")
        queued = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
        robot.close()
    with TestClient(create_app(server_settings)) as client:
        headers = login(client)
        jobs = {j["id"]: j for j in client.get("/api/v1/jobs", headers=headers).json()}
        assert jobs[running["id"]]["status"] == "running"
        assert jobs[queued["id"]]["status"] == "queued"
        robot = FakeRobot(client, "1A", token)
        robot.connect(active_jobs=[running["id"]])
        robot.event(running["id"], 1, "accepted")  # retransmitted: not stored twice
        robot.event(running["id"], 2, "finished")
        robot.state("idle")
        assert robot.take_job().job_id == queued["id"]
        history = client.get(f"/api/v1/jobs/{running['id']}", headers=headers).json()["events"]
        assert [e["kind"] for e in history].count("accepted") == 1
        robot.close()


def test_disconnect_timeout_fails_job_with_alert(server_settings) -> None:
    server_settings.robot_disconnect_timeout_s = 0.3
    with TestClient(create_app(server_settings)) as client:
        headers = login(client)
        robot = FakeRobot(client, "1A", create_robot(client, "1A"))
        robot.connect()
        job = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
        robot.take_job()
        robot.event(job["id"], 1, "accepted")
        robot.close()
        failed = eventually(
            lambda: (
                (j := client.get(f"/api/v1/jobs/{job['id']}", headers=headers).json())["status"]
                == "failed"
                and j
            )
        )
        assert failed["reason"] == "robot_disconnected"
        alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
        assert any(a["kind"] == "robot_disconnected" and a["job_id"] == job["id"] for a in alerts)
        robot_view = client.get("/api/v1/robots/1A", headers=headers).json()
        assert robot_view["connected"] is False and robot_view["current_job"] is None


def test_elevator_lease_one_holder_fifo_release_on_disconnect(client) -> None:
    robots = connect_fleet(client, {"1A": 90, "2B": 80, "3C": 70})
    headers = login(client)
    request = {"elevator_id": "E1", "from_floor": 2, "to_floor": 3}
    robots["1A"].send(p.LeaseRequest(seq=0, **request))
    assert isinstance(robots["1A"].recv_until(p.LeaseGranted), p.LeaseGranted)
    robots["2B"].send(p.LeaseRequest(seq=0, **request))
    assert robots["2B"].recv_until(p.LeaseQueued).position == 1
    robots["3C"].send(p.LeaseRequest(seq=0, **request))
    assert robots["3C"].recv_until(p.LeaseQueued).position == 2
    elevators = client.get("/api/v1/elevators", headers=headers).json()
    assert elevators == [
        {
            "id": "E1",
            "holder": "1A",
            "job_id": None,
            "since": elevators[0]["since"],
            "queue": ["2B", "3C"],
        }
    ]
    assert client.get("/api/v1/robots/1A", headers=headers).json()["elevator_lease"] == "E1"
    robots["1A"].close()  # disconnect releases
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    robots["2B"].send(p.LeaseRelease(seq=0, elevator_id="E1"))
    assert robots["3C"].recv_until(p.LeaseGranted).elevator_id == "E1"
    eventually(lambda: client.get("/api/v1/elevators", headers=headers).json()[0]["holder"] == "3C")
    robots["2B"].close()
    robots["3C"].close()


def test_lease_released_when_job_ends(client) -> None:
    robots = connect_fleet(client, {"1A": 90, "2B": 80})
    headers = login(client)
    job = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_plate_reader"},
        headers=headers,
    ).json()
    a = robots["1A"]
    a.take_job()
    a.event(job["id"], 1, "accepted")
    a.send(p.LeaseRequest(seq=0, elevator_id="E1", job_id=job["id"], from_floor=2, to_floor=3))
    a.recv_until(p.LeaseGranted)
    robots["2B"].send(p.LeaseRequest(seq=0, elevator_id="E1", from_floor=3, to_floor=2))
    robots["2B"].recv_until(p.LeaseQueued)
    a.event(job["id"], 2, "failed", reason="elevator_failure")
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    for robot in robots.values():
        robot.close()


def test_events_websocket_snapshot_then_changes(client) -> None:
    headers = login(client)
    token = headers["Authorization"].split()[1]
    create_robot(client, "1A")
    with client.websocket_connect(f"/api/v1/events?token={token}") as events:
        snapshot = events.receive_json()
        assert snapshot["type"] == "snapshot"
        assert [r["id"] for r in snapshot["robots"]] == ["1A"]
        assert {"jobs", "alerts", "elevators"} <= snapshot.keys()
        job = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
        while True:
            event = events.receive_json()
            if event["type"] == "job":
                break
        assert event["job"]["id"] == job["id"] and event["job"]["status"] == "queued"


def test_events_websocket_needs_token(client) -> None:
    import pytest
    from starlette.websockets import WebSocketDisconnect

    with (
        client.websocket_connect("/api/v1/events") as events,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        events.receive_json()
    assert exc.value.code == 4401


def test_refused_assignment_goes_back_to_the_queue_and_to_another_robot(client) -> None:
    robots = connect_fleet(client, {"1A": 95, "2B": 60})
    headers = login(client)
    job = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
    assign = robots["1A"].recv_until(p.AssignJob)
    robots["1A"].send(
        p.ErrorReply(seq=0, code="busy", message="busy with another job", ref_seq=assign.seq)
    )
    assert robots["2B"].take_job().job_id == job["id"]
    job = client.get(f"/api/v1/jobs/{job['id']}", headers=headers).json()
    assert (job["status"], job["robot_id"]) == ("assigned", "2B")
    assert "withdrawn" in [e["kind"] for e in job["events"]]
    for robot in robots.values():
        robot.close()
