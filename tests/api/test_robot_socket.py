"""The robot websocket: authentication, hello, bad messages, job events, reconcile."""

from __future__ import annotations

import json

import pytest
from starlette.websockets import WebSocketDisconnect

from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, eventually, login


def test_no_token_closes_4401(client) -> None:
    with (
        client.websocket_connect("/api/v1/robots/ws") as ws,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        ws.receive_text()
    assert exc.value.code == 4401


def test_bad_token_closes_4401(client) -> None:
    with (
        client.websocket_connect("/api/v1/robots/ws?token=lfr_nope") as ws,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        ws.receive_text()
    assert exc.value.code == 4401


def test_robot_a_token_cannot_speak_as_b(client) -> None:
    token_a = create_robot(client, "1A")
    create_robot(client, "2B")
    with client.websocket_connect(f"/api/v1/robots/ws?token={token_a}") as ws:
        ws.send_text(p.dump(p.Hello(seq=1, robot_id="2B")))
        reply = p.parse_to_agent(ws.receive_text())
        assert isinstance(reply, p.ErrorReply) and reply.code == "wrong_robot"
        with pytest.raises(WebSocketDisconnect) as exc:
            ws.receive_text()
        assert exc.value.code == 4403
    robot = client.get("/api/v1/robots/2B", headers=login(client)).json()
    assert robot["connected"] is False


def test_first_message_must_be_hello(client) -> None:
    token = create_robot(client, "1A")
    with client.websocket_connect(f"/api/v1/robots/ws?token={token}") as ws:
        ws.send_text(p.dump(p.MapAck(seq=1, map_version=1)))
        assert p.parse_to_agent(ws.receive_text()).code == "hello_expected"
        with pytest.raises(WebSocketDisconnect) as exc:
            ws.receive_text()
        assert exc.value.code == 4403


def test_hello_gets_welcome_and_map_and_robot_shows_connected(client) -> None:
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect(battery=77)
    robot.state("idle", battery=77)
    robot.ws.send_text(p.dump(p.State(seq=99, status="idle")))  # round trip via an error
    robot.send_raw("{}")
    robot.recv_until(p.ErrorReply)
    view = client.get("/api/v1/robots/1A", headers=login(client)).json()
    assert view["connected"] is True
    assert view["map_version"] == 1
    assert view["batteries"][0]["percent"] == 77
    assert view["ip"]
    robot.close()


@pytest.mark.parametrize(
    ("raw", "code"),
    [
        ("not json", "bad_json"),
        ("[1, 2]", "bad_message"),
        (json.dumps({"type": "teleport", "seq": 3}), "invalid"),
        (json.dumps({"type": "state", "seq": 4, "status": "flying"}), "invalid"),
        ("x" * (p.MAX_MESSAGE_BYTES + 1), "too_large"),
    ],
)
def test_malformed_message_gets_error_and_connection_stays(client, raw: str, code: str) -> None:
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    robot.send_raw(raw)
    reply = robot.recv_until(p.ErrorReply)
    assert reply.code == code
    robot.send(p.MapAck(seq=0, map_version=1))  # still served
    robot.send_raw("{}")
    assert robot.recv_until(p.ErrorReply).code == "invalid"
    assert client.get("/api/v1/health").status_code == 200
    robot.close()


def test_job_events_drive_status_and_are_idempotent(client) -> None:
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    assign = robot.take_job()
    assert assign.job_id == job_id and assign.map_version == 1
    robot.event(job_id, 1, "accepted")
    robot.event(job_id, 2, "started", phase="to_source")
    robot.event(job_id, 2, "started", phase="to_source")  # duplicate: acked again
    job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
    assert (job["status"], job["robot_id"], job["phase"]) == ("running", "1A", "to_source")
    robot.event(job_id, 3, "phase", phase="grasping")
    robot.event(job_id, 4, "finished")
    job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
    assert job["status"] == "completed"
    kinds = [e["kind"] for e in job["events"]]
    assert kinds == ["created", "assigned", "accepted", "started", "phase", "finished"]
    assert [e["seq"] for e in job["events"]] == list(range(1, 7))
    robot.close()


def test_event_for_someone_elses_job_is_refused(client) -> None:
    headers = login(client)
    a = FakeRobot(client, "1A", create_robot(client, "1A"))
    a.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    a.take_job()
    b = FakeRobot(client, "2B", create_robot(client, "2B"))
    b.connect()
    b.send(p.JobEvent(seq=0, job_id=job_id, event_seq=1, kind="failed", reason="lost"))
    assert b.recv_until(p.ErrorReply).code == "unknown_job"
    assert client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["status"] == "assigned"
    a.close()
    b.close()


def test_failed_event_raises_alert(client) -> None:
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    robot.take_job()
    robot.event(job_id, 1, "accepted")
    robot.event(job_id, 2, "problem", reason="arm_failure", detail="gripper")
    assert client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["status"] == "running"
    robot.event(job_id, 3, "failed", reason="arm_failure")
    job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
    assert (job["status"], job["reason"]) == ("failed", "arm_failure")
    alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
    assert {a["kind"] for a in alerts} >= {"job_failed", "job_problem"}
    acked = client.post(f"/api/v1/alerts/{alerts[0]['id']}/ack", headers=headers).json()
    assert acked["acknowledged_by"] == "admin"
    robot.close()


def test_unacked_assignment_is_resent_after_reconnect(client) -> None:
    headers = login(client)
    token = create_robot(client, "1A")
    robot = FakeRobot(client, "1A", token)
    robot.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    assert robot.recv_until(p.AssignJob).job_id == job_id  # not acked
    robot.close()
    robot = FakeRobot(client, "1A", token)
    robot.connect()
    assert robot.take_job().job_id == job_id
    robot.close()


def test_reconnect_without_the_job_fails_it_as_lost(client) -> None:
    headers = login(client)
    token = create_robot(client, "1A")
    robot = FakeRobot(client, "1A", token)
    robot.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    robot.take_job()
    robot.event(job_id, 1, "accepted")
    robot.close()
    eventually(
        lambda: (
            client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["events"][-1]["kind"]
            == "disconnected"
        )
    )
    robot = FakeRobot(client, "1A", token)
    robot.connect(active_jobs=[])
    robot.state("idle")
    job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
    assert (job["status"], job["reason"]) == ("failed", "lost")
    robot.close()


def test_reconnect_with_the_job_continues_it(client) -> None:
    headers = login(client)
    token = create_robot(client, "1A")
    robot = FakeRobot(client, "1A", token)
    robot.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    robot.take_job()
    robot.event(job_id, 1, "accepted")
    robot.close()
    robot = FakeRobot(client, "1A", token)
    robot.connect(active_jobs=[job_id])
    robot.event(job_id, 2, "finished")
    job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
    assert job["status"] == "completed"
    assert [e["kind"] for e in job["events"]].count("reconnected") == 1
    robot.close()


def test_cancel_running_job_sends_cancel_and_waits_for_robot(client) -> None:
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    job_id = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=headers,
    ).json()["id"]
    robot.take_job()
    robot.event(job_id, 1, "accepted")
    job = client.post(f"/api/v1/jobs/{job_id}/cancel", headers=headers).json()
    assert job["status"] == "running" and job["cancel_requested"] is True
    cancel = robot.recv_until(p.CancelJob)
    assert cancel.job_id == job_id
    robot.ack(cancel)
    robot.event(job_id, 2, "cancelled", reason="cancelled")
    assert client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["status"] == "cancelled"
    robot.close()
