"""Dispatch, durable queue, disconnects, leases and the events websocket, through fake robots."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.main import create_app
from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, events_of, eventually, login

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


E1 = {"elevator_id": "E1", "from_floor": 2, "to_floor": 3}


def elevator(client, headers) -> dict:
    return next(
        e for e in client.get("/api/v1/elevators", headers=headers).json() if e["id"] == "E1"
    )


def test_elevator_lease_one_holder_fifo(client) -> None:
    robots = connect_fleet(client, {"1A": 90, "2B": 80, "3C": 70})
    headers = login(client)
    robots["1A"].send(p.LeaseRequest(seq=0, **E1))
    assert isinstance(robots["1A"].recv_until(p.LeaseGranted), p.LeaseGranted)
    robots["2B"].send(p.LeaseRequest(seq=0, **E1))
    assert robots["2B"].recv_until(p.LeaseQueued).position == 1
    robots["3C"].send(p.LeaseRequest(seq=0, **E1))
    assert robots["3C"].recv_until(p.LeaseQueued).position == 2
    car = elevator(client, headers)
    assert (car["holder"], car["queue"], car["occupants"]) == ("1A", ["2B", "3C"], [])
    assert client.get("/api/v1/robots/1A", headers=headers).json()["elevator_lease"] == "E1"
    robots["1A"].send(p.LeaseRelease(seq=0, elevator_id="E1"))
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    robots["2B"].send(p.LeaseRelease(seq=0, elevator_id="E1"))
    assert robots["3C"].recv_until(p.LeaseGranted).elevator_id == "E1"
    eventually(lambda: elevator(client, headers)["holder"] == "3C")
    for robot in robots.values():
        robot.close()


def test_a_disconnected_holder_keeps_the_car_until_it_says_it_is_out(client) -> None:
    robots = connect_fleet(client, {"1A": 90, "2B": 80})
    headers = login(client)
    robots["1A"].send(p.LeaseRequest(seq=0, **E1))
    robots["1A"].recv_until(p.LeaseGranted)
    robots["2B"].send(p.LeaseRequest(seq=0, **E1))
    robots["2B"].recv_until(p.LeaseQueued)
    robots["1A"].close()  # its agent died: the robot may be in the car
    eventually(lambda: not client.get("/api/v1/robots/1A", headers=headers).json()["connected"])
    assert elevator(client, headers)["holder"] == "1A"
    robots["1A"].connect(elevator="E1")  # restarted inside the car: it keeps the lease
    assert robots["1A"].recv_until(p.LeaseGranted).elevator_id == "E1"
    assert elevator(client, headers)["holder"] == "1A"
    robots["1A"].close()
    robots["1A"].connect()  # a fresh agent, not in the car, holding nothing: it is out
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    assert elevator(client, headers)["holder"] == "2B"
    for robot in robots.values():
        robot.close()


def test_a_car_with_a_robot_inside_is_not_granted(client) -> None:
    robots = connect_fleet(client, {"1A": 90, "2B": 80, "3C": 70})
    headers = login(client)
    robots["1A"].send(p.LeaseRequest(seq=0, **E1))
    robots["1A"].recv_until(p.LeaseGranted)
    robots["2B"].send(p.LeaseRequest(seq=0, **E1))
    robots["2B"].recv_until(p.LeaseQueued)
    robots["3C"].state("error", elevator="E1")  # stuck in the car without a lease
    eventually(lambda: elevator(client, headers)["occupants"] == ["3C"])
    robots["1A"].send(p.LeaseRelease(seq=0, elevator_id="E1"))
    eventually(lambda: elevator(client, headers)["holder"] is None)
    assert elevator(client, headers)["queue"] == ["2B"]
    robots["3C"].state("idle")  # out again
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    for robot in robots.values():
        robot.close()


def test_a_lease_survives_a_server_restart(server_settings) -> None:
    with TestClient(create_app(server_settings)) as client:
        token = create_robot(client, "1A")
        robot = FakeRobot(client, "1A", token)
        robot.connect()
        robot.send(p.LeaseRequest(seq=0, **E1))
        robot.recv_until(p.LeaseGranted)
        robot.close()
    with TestClient(create_app(server_settings)) as client:
        headers = login(client)
        assert elevator(client, headers)["holder"] == "1A"
        other = FakeRobot(client, "2B", create_robot(client, "2B"))
        other.connect()
        other.send(p.LeaseRequest(seq=0, **E1))
        assert other.recv_until(p.LeaseQueued).position == 1
        robot = FakeRobot(client, "1A", token)
        robot.connect(leases=["E1"])  # mid-ride: it still holds the car
        assert robot.recv_until(p.LeaseGranted).elevator_id == "E1"
        robot.send(p.LeaseRelease(seq=0, elevator_id="E1"))
        assert other.recv_until(p.LeaseGranted).elevator_id == "E1"
        robot.close()
        other.close()


def test_a_lease_for_an_elevator_not_in_the_map_is_refused(client) -> None:
    robot = connect_fleet(client, {"1A": 90})["1A"]
    robot.send(p.LeaseRequest(seq=0, elevator_id="E99", from_floor=2, to_floor=3))
    error = robot.recv_until(p.ErrorReply)
    assert error.code == "unknown_elevator" and "E99" in error.message
    assert [e["id"] for e in client.get("/api/v1/elevators", headers=login(client)).json()] == [
        "E1"
    ]
    robot.close()


def test_an_ended_job_frees_its_queue_place_but_not_a_held_car(client) -> None:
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
    a.event(job["id"], 2, "failed", reason="elevator_failure")
    assert elevator(client, headers)["holder"] == "1A"  # it may still be in the car
    robots["2B"].send(p.LeaseRequest(seq=0, elevator_id="E1", from_floor=3, to_floor=2))
    robots["2B"].recv_until(p.LeaseQueued)
    a.send(p.LeaseRelease(seq=0, elevator_id="E1"))  # out of the car
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    for robot in robots.values():
        robot.close()


def test_an_operator_releases_the_car_of_a_dead_robot(client) -> None:
    robots = connect_fleet(client, {"1A": 90, "2B": 80})
    headers = login(client)
    robots["1A"].send(p.LeaseRequest(seq=0, **E1))
    robots["1A"].recv_until(p.LeaseGranted)
    robots["2B"].send(p.LeaseRequest(seq=0, **E1))
    robots["2B"].recv_until(p.LeaseQueued)
    robots["1A"].close()
    released = client.post("/api/v1/elevators/E1/release", headers=headers)
    assert released.status_code == 200, released.text
    assert robots["2B"].recv_until(p.LeaseGranted).elevator_id == "E1"
    alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
    assert any(a["kind"] == "lease_released" and "admin" in a["message"] for a in alerts)
    assert client.post("/api/v1/elevators/E9/release", headers=headers).status_code == 404
    robots["2B"].close()


def test_events_websocket_snapshot_then_changes(client) -> None:
    headers = login(client)
    create_robot(client, "1A")
    ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
    with client.websocket_connect(f"/api/v1/events?ticket={ticket}") as events:
        snapshot = events.receive_json()
        assert snapshot["type"] == "snapshot"
        assert [r["id"] for r in snapshot["robots"]] == ["1A"]
        assert {"jobs", "alerts", "elevators"} <= snapshot.keys()
        job = client.post("/api/v1/jobs", json=JOB, headers=headers).json()
        while True:
            jobs = [e for e in events_of(events.receive_json()) if e["type"] == "job"]
            if jobs:
                break
        assert jobs[0]["job"]["id"] == job["id"] and jobs[0]["job"]["status"] == "queued"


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


def test_the_serial_stargazer_link_a_robot_reports_is_shown_live_and_over_rest(client) -> None:
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    assert client.get("/api/v1/robots/1A", headers=headers).json()["stargazer"] is None
    ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
    with client.websocket_connect(f"/api/v1/events?ticket={ticket}") as events:
        assert events.receive_json()["type"] == "snapshot"
        robot.state("error", stargazer="disconnected")
        while True:
            seen = [
                e["robot"]
                for e in events_of(events.receive_json())
                if e["type"] == "robot" and e["robot"]["stargazer"] is not None
            ]
            if seen:
                break
        assert (seen[0]["stargazer"], seen[0]["status"]) == ("disconnected", "error")
    assert client.get("/api/v1/robots/1A", headers=headers).json()["stargazer"] == "disconnected"
    robot.state("idle", stargazer="connected")
    eventually(
        lambda: client.get("/api/v1/robots/1A", headers=headers).json()["stargazer"] == "connected"
    )
    robot.close()
