"""Robot commands and elevator service over REST: roles, what is refused and why, what is
kept across a restart, and what a robot is sent (over its real websocket)."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.main import create_app
from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, login, user_headers


def test_roles_and_refusals_name_the_problem(client) -> None:
    viewer = user_headers(client, "viewer")
    operator = user_headers(client, "operator")
    create_robot(client, "1A")
    assert client.post("/api/v1/robots/1A/pause", headers=viewer).status_code == 403
    assert client.post("/api/v1/robots/nope/pause", headers=operator).status_code == 404
    empty = client.post("/api/v1/robots/1A/out-of-service", json={"reason": ""}, headers=operator)
    assert empty.status_code == 422 and empty.json()["detail"][0]["loc"] == ["body", "reason"]
    away = client.post("/api/v1/robots/1A/go-charge", headers=operator)
    assert away.status_code == 409 and "not connected" in away.json()["detail"]
    # The car: the admin's, not the operator's.
    car = client.post(
        "/api/v1/elevators/E1/out-of-service", json={"reason": "repair"}, headers=operator
    )
    assert car.status_code == 403
    unknown = client.post(
        "/api/v1/elevators/E9/out-of-service", json={"reason": "x"}, headers=login(client)
    )
    assert unknown.status_code == 404 and "E9" in unknown.json()["detail"]


def test_a_paused_robot_is_told_again_after_a_reconnect_and_gets_no_job(client) -> None:
    operator = user_headers(client, "operator")
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    answer = client.post("/api/v1/robots/1A/pause", json={"reason": "spill"}, headers=operator)
    assert answer.status_code == 200 and answer.json()["paused"] is True
    command = robot.recv_until(p.RobotCommand)
    assert (command.command, command.reason) == ("pause", "spill")
    robot.ack(command)
    job = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=operator,
    ).json()
    robot.close()
    robot.connect()
    assert robot.recv_until(p.RobotCommand).command == "pause"  # the agent may have restarted
    assert client.get(f"/api/v1/jobs/{job['id']}", headers=operator).json()["status"] == "queued"
    client.post("/api/v1/robots/1A/resume", headers=operator)
    assert robot.recv_until(p.RobotCommand).command == "resume"
    assert robot.take_job().job_id == job["id"]  # in service and moving: dispatched
    robot.close()


def test_out_of_service_is_kept_across_a_restart(server_settings) -> None:
    with TestClient(create_app(server_settings)) as client:
        admin = login(client)
        create_robot(client, "1A")
        client.post("/api/v1/robots/1A/out-of-service", json={"reason": "wheel"}, headers=admin)
        client.post("/api/v1/elevators/E1/out-of-service", json={"reason": "door"}, headers=admin)
    with TestClient(create_app(server_settings)) as client:
        admin = login(client)
        robot = client.get("/api/v1/robots/1A", headers=admin).json()
        assert (robot["out_of_service"], robot["service_reason"], robot["service_by"]) == (
            True,
            "wheel",
            "admin",
        )
        cars = {e["id"]: e for e in client.get("/api/v1/elevators", headers=admin).json()}
        assert (cars["E1"]["out_of_service"], cars["E1"]["service_reason"]) == (True, "door")
        assert cars["E1"]["controller"] in ("none", "unknown")  # the sample map has none
        job = client.post(
            "/api/v1/jobs",
            json={"source": "st_sample_prep", "destination": "st_plate_reader"},
            headers=admin,
        ).json()
        assert job["waiting_for"] == "elevator E1 is out of service: door"
        listed = client.get("/api/v1/jobs", params={"status": "queued"}, headers=admin).json()
        assert listed[0]["waiting_for"] == job["waiting_for"]
