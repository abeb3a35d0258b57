"""`picked_up` and `delivered`: read from the robot's phases, stored on the job, published."""

from __future__ import annotations

from datetime import datetime

from fastapi.testclient import TestClient

from backend.main import create_app
from tests.factories import FakeRobot, create_robot, events_of, login

JOB = {"source": "st_sample_prep", "destination": "st_centrifuge"}


def start_job(client, robot_id: str = "1A") -> tuple[FakeRobot, int]:
    robot = FakeRobot(client, robot_id, create_robot(client, robot_id))
    robot.connect()
    job = client.post("/api/v1/jobs", json=JOB, headers=login(client)).json()
    assert robot.take_job().job_id == job["id"]
    return robot, job["id"]


def phases(robot: FakeRobot, job_id: int, first_seq: int, *names: str) -> int:
    """Report each phase in turn; the next free robot event seq."""
    for seq, name in enumerate(names, first_seq):
        robot.event(job_id, seq, "phase", phase=name)
    return first_seq + len(names)


def get(client, job_id: int) -> dict:
    return client.get(f"/api/v1/jobs/{job_id}", headers=login(client)).json()


def test_a_job_is_picked_up_then_delivered_before_it_completes(client) -> None:
    robot, job_id = start_job(client)
    robot.event(job_id, 1, "accepted")
    robot.event(job_id, 2, "started")
    seq = phases(robot, job_id, 3, "to_source", "grasping")
    assert get(client, job_id)["picked_up_at"] is None  # still grasping
    seq = phases(robot, job_id, seq, "to_destination")
    job = get(client, job_id)
    assert job["picked_up_station"] == "st_sample_prep" and job["picked_up_at"]
    assert job["delivered_at"] is None
    seq = phases(robot, job_id, seq, "placing")
    assert get(client, job_id)["delivered_at"] is None  # the place may still fail
    seq = phases(robot, job_id, seq, "to_charger")
    job = get(client, job_id)
    assert job["status"] == "running"
    assert job["delivered_station"] == "st_centrifuge"
    delivered = datetime.fromisoformat(job["delivered_at"])
    assert delivered >= datetime.fromisoformat(job["picked_up_at"])
    seq = phases(robot, job_id, seq, "docking")
    robot.event(job_id, seq, "finished")
    job = get(client, job_id)
    assert job["status"] == "completed"
    assert datetime.fromisoformat(job["delivered_at"]) == delivered  # reached once
    kinds = [e["kind"] for e in job["events"]]
    assert kinds.index("picked_up") < kinds.index("delivered") < kinds.index("finished")
    assert kinds.count("picked_up") == kinds.count("delivered") == 1
    delivered_event = next(e for e in job["events"] if e["kind"] == "delivered")
    assert delivered_event["detail"] == "at st_centrifuge"
    listed = client.get("/api/v1/jobs", headers=login(client)).json()[0]
    assert listed["delivered_station"] == "st_centrifuge" and listed["picked_up_at"]
    robot.close()


def test_a_failed_grasp_is_no_pickup_and_a_plate_put_back_is_no_delivery(client) -> None:
    robot, job_id = start_job(client)
    seq = phases(robot, job_id, 1, "to_source", "grasping")
    robot.event(job_id, seq, "problem", phase="grasping", reason="arm_failure", detail="jam")
    seq = phases(robot, job_id, seq + 1, "to_charger", "docking")
    robot.event(job_id, seq, "failed", reason="arm_failure")
    job = get(client, job_id)
    assert job["status"] == "failed"
    assert (job["picked_up_at"], job["delivered_at"]) == (None, None)

    # Picked up, then cancelled on the way: the plate goes back to the source, not delivered.
    robot.state("idle")
    job_id = client.post("/api/v1/jobs", json=JOB, headers=login(client)).json()["id"]
    assert robot.take_job().job_id == job_id
    seq = phases(robot, job_id, 1, "to_source", "grasping", "to_destination", "to_source")
    seq = phases(robot, job_id, seq, "placing", "to_charger", "docking")
    robot.event(job_id, seq, "cancelled", reason="cancelled")
    job = get(client, job_id)
    assert job["status"] == "cancelled"
    assert job["picked_up_station"] == "st_sample_prep"
    assert job["delivered_at"] is None
    robot.close()


def test_a_pickup_before_a_charging_stop_counts_at_once(client) -> None:
    robot, job_id = start_job(client)
    seq = phases(robot, job_id, 1, "to_source", "grasping")
    robot.event(job_id, seq, "problem", phase="grasping", reason="battery_low")
    assert get(client, job_id)["picked_up_at"] is not None
    robot.close()


def test_milestones_are_on_the_events_stream_and_survive_a_restart(server_settings) -> None:
    with TestClient(create_app(server_settings)) as client:
        headers = login(client)
        robot, job_id = start_job(client)
        ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
        with client.websocket_connect(f"/api/v1/events?ticket={ticket}") as events:
            assert events.receive_json()["type"] == "snapshot"
            seq = phases(robot, job_id, 1, "to_source", "grasping", "to_destination")
            phases(robot, job_id, seq, "placing", "to_charger")
            while True:
                jobs = [e["job"] for e in events_of(events.receive_json()) if e["type"] == "job"]
                if jobs and jobs[-1]["delivered_at"]:
                    break
        assert jobs[-1]["delivered_station"] == "st_centrifuge"
        assert jobs[-1]["status"] == "running"
        before = get(client, job_id)
        robot.close()
    with TestClient(create_app(server_settings)) as client:
        after = get(client, job_id)
    for field in ("picked_up_at", "picked_up_station", "delivered_at", "delivered_station"):
        assert after[field] == before[field], field
