"""The robot websocket: authentication, hello, bad messages, job events, reconcile."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import pytest
from starlette.websockets import WebSocketDisconnect

from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, events_of, eventually, login, post_job


def test_no_token_closes_4401(client) -> None:
    with (
        client.websocket_connect("/api/v1/robots/ws") as ws,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        ws.receive_text()
    assert exc.value.code == 4401


def test_bad_token_closes_4401(client) -> None:
    with (
        client.websocket_connect(
            "/api/v1/robots/ws", headers={"Authorization": "Bearer lfr_nope"}
        ) as ws,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        ws.receive_text()
    assert exc.value.code == 4401


def test_a_robot_token_in_the_url_is_not_accepted(client) -> None:
    # URLs are logged (access logs, proxies): a credential there is refused, not used.
    token = create_robot(client, "1A")
    with (
        client.websocket_connect(f"/api/v1/robots/ws?token={token}") as ws,
        pytest.raises(WebSocketDisconnect) as exc,
    ):
        ws.receive_text()
    assert exc.value.code == 4401


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def test_robot_a_token_cannot_speak_as_b(client) -> None:
    token_a = create_robot(client, "1A")
    create_robot(client, "2B")
    with client.websocket_connect("/api/v1/robots/ws", headers=bearer(token_a)) as ws:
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
    with client.websocket_connect("/api/v1/robots/ws", headers=bearer(token)) as ws:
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
        # a pose the fleet could not draw or plan from: refused, never served as null
        (
            '{"type":"state","seq":5,"status":"idle","pose":{"x":NaN,"y":0,"theta":0,"floor":2}}',
            "invalid",
        ),
        (
            '{"type":"state","seq":6,"status":"idle","pose":{"x":1e999,"y":0,"theta":0,"floor":2}}',
            "invalid",
        ),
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
    job_id = post_job(client, headers)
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
    # `finished` also marks the milestones the phases did not (backend/fleet/milestones.py).
    assert kinds == [
        "created",
        "assigned",
        "accepted",
        "started",
        "phase",
        "picked_up",
        "delivered",
        "finished",
    ]
    assert [e["seq"] for e in job["events"]] == list(range(1, 9))
    robot.close()


def test_event_for_someone_elses_job_is_refused(client) -> None:
    headers = login(client)
    a = FakeRobot(client, "1A", create_robot(client, "1A"))
    a.connect()
    job_id = post_job(client, headers)
    a.take_job()
    b = FakeRobot(client, "2B", create_robot(client, "2B"))
    b.connect()
    b.send(p.JobEvent(seq=0, job_id=job_id, event_seq=1, kind="failed", reason="lost"))
    assert b.recv_until(p.ErrorReply).code == "unknown_job"
    assert client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["status"] == "assigned"
    a.close()
    b.close()


@pytest.fixture
def running_job(client) -> Iterator[tuple[dict, FakeRobot, int]]:
    """(admin headers, robot 1A, the job it runs); the robot is closed even when a test fails."""
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    try:
        job_id = client.post(
            "/api/v1/jobs",
            json={"source": "st_sample_prep", "destination": "st_centrifuge"},
            headers=headers,
        ).json()["id"]
        robot.take_job()
        robot.event(job_id, 1, "accepted")
        yield headers, robot, job_id
    finally:
        robot.close()


def _job_alerts(client, headers, job_id: int) -> list[dict]:
    alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
    return [a for a in alerts if a["job_id"] == job_id]


def test_failed_event_raises_one_alert(client, running_job) -> None:
    headers, robot, job_id = running_job
    # What the agent sends (robot_agent/itms.py): problem, the way home, failed.
    detail = "arm_failure: gripper fault"
    robot.event(job_id, 2, "problem", reason="arm_failure", detail=detail)
    assert client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["status"] == "running"
    [problem] = _job_alerts(client, headers, job_id)
    assert problem["kind"] == "job_problem"
    assert problem["message"] == f"job {job_id} problem (arm_failure): gripper fault"
    robot.event(job_id, 3, "phase", phase="to_charger")
    robot.event(job_id, 4, "failed", reason="arm_failure", detail=detail)
    job = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
    assert (job["status"], job["reason"]) == ("failed", "arm_failure")
    [alert] = _job_alerts(client, headers, job_id)
    assert alert["id"] == problem["id"]  # the problem alert became the failure alert
    assert alert["kind"] == "job_failed"
    assert alert["robot_id"] == "1A"
    assert alert["message"] == f"job {job_id} failed (arm_failure): gripper fault"
    acked = client.post(f"/api/v1/alerts/{alert['id']}/ack", headers=headers).json()
    assert acked["acknowledged_by"] == "admin"
    assert _job_alerts(client, headers, job_id) == []


def test_failure_without_detail_names_the_problem(client, running_job) -> None:
    headers, robot, job_id = running_job
    robot.event(job_id, 2, "problem", reason="arm_failure", detail="gripper")
    robot.event(job_id, 3, "failed", reason="arm_failure")
    [alert] = _job_alerts(client, headers, job_id)
    assert (alert["kind"], alert["message"]) == (
        "job_failed",
        f"job {job_id} failed (arm_failure): gripper",
    )


def test_failure_after_acknowledged_problem_is_a_new_alert(client, running_job) -> None:
    headers, robot, job_id = running_job
    robot.event(job_id, 2, "problem", reason="elevator_failure", detail="E1 did not open")
    [problem] = _job_alerts(client, headers, job_id)
    client.post(f"/api/v1/alerts/{problem['id']}/ack", headers=headers)
    robot.event(job_id, 3, "failed", reason="elevator_failure")
    [alert] = _job_alerts(client, headers, job_id)
    assert alert["id"] != problem["id"] and alert["kind"] == "job_failed"
    assert alert["message"] == f"job {job_id} failed (elevator_failure): E1 did not open"


def test_problem_alert_stays_when_the_job_carries_on(client, running_job) -> None:
    headers, robot, job_id = running_job
    robot.event(job_id, 2, "problem", reason="lost", detail="could not return home: blocked")
    robot.event(job_id, 3, "finished")
    assert client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()["status"] == "completed"
    [alert] = _job_alerts(client, headers, job_id)
    assert alert["kind"] == "job_problem"
    assert alert["message"] == f"job {job_id} problem (lost): could not return home: blocked"


def test_unacked_assignment_is_resent_after_reconnect(client) -> None:
    headers = login(client)
    token = create_robot(client, "1A")
    robot = FakeRobot(client, "1A", token)
    robot.connect()
    job_id = post_job(client, headers)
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
    job_id = post_job(client, headers)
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
    job_id = post_job(client, headers)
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
    job_id = post_job(client, headers)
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


def test_a_flooding_robot_is_rate_limited_and_subscribers_stay(client) -> None:
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
    with client.websocket_connect(f"/api/v1/events?ticket={ticket}") as events:
        assert events.receive_json()["type"] == "snapshot"
        for n in range(2000):  # states: the newest wins, however many come
            robot.send(p.State(seq=n, status="idle"))
        for n in range(400):  # other messages: more than 200/s are refused
            robot.send(p.MapAck(seq=10_000 + n, map_version=1))
        reply = robot.recv_until(p.ErrorReply, limit=1000)
        assert reply.code == "rate_limited" and "messages/s" in reply.message
        robot.state("idle", battery=42)
        while True:  # the subscriber was not dropped: it sees the robot's newest state
            robots = [e["robot"] for e in events_of(events.receive_json()) if e["type"] == "robot"]
            if any(r["batteries"] and r["batteries"][0]["percent"] == 42 for r in robots):
                break
    robot.close()


@pytest.fixture
def quick_heartbeat(server_settings):
    server_settings.robot_heartbeat_timeout_s = 1.0
    return server_settings


def test_a_silent_robot_is_disconnected_with_an_alert_cleared_on_return(
    quick_heartbeat, client
) -> None:
    # A frozen agent or a cut cable closes no TCP connection: silence is what tells.
    headers = login(client)
    token = create_robot(client, "1A")
    robot = FakeRobot(client, "1A", token)
    try:
        robot.connect()
        assert client.get("/api/v1/robots/1A", headers=headers).json()["connected"] is True
        # No job, nothing sent: within the timeout and a tick it is shown disconnected.
        eventually(
            lambda: not client.get("/api/v1/robots/1A", headers=headers).json()["connected"],
            timeout=15,
        )
        with pytest.raises(WebSocketDisconnect) as exc:
            for _ in range(10):
                robot.recv()
        assert exc.value.code == 4408
    finally:
        robot.close()
    alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
    [offline] = [a for a in alerts if a["kind"] == "robot_offline"]
    assert offline["robot_id"] == "1A"
    assert "while idle" in offline["message"] and "no message for 1 s" in offline["message"]

    robot = FakeRobot(client, "1A", token)
    try:
        robot.connect()
        # The hub clears it as the robot says hello; the list is read from the database,
        # which has it once the hub's next batch is committed.
        eventually(
            lambda: (
                not [
                    a
                    for a in client.get("/api/v1/alerts?active=true", headers=headers).json()
                    if a["kind"] == "robot_offline"
                ]
            ),
            timeout=5,
        )
    finally:
        robot.close()


def test_a_robot_that_keeps_reporting_stays_connected(server_settings, client) -> None:
    server_settings.robot_heartbeat_timeout_s = 3.0
    headers = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    try:
        robot.connect()
        for _ in range(28):  # 7 s, more than twice the timeout
            robot.state("idle")
            time.sleep(0.25)
        assert client.get("/api/v1/robots/1A", headers=headers).json()["connected"] is True
        alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
        assert [a for a in alerts if a["kind"] == "robot_offline"] == []
    finally:
        robot.close()
