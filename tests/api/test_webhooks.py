"""Webhooks: subscriptions (admin), Standard Webhooks signing, the outbox and its sender.

A real HTTP receiver (tests/webhook_receiver.py) verifies each delivery with the
`standardwebhooks` library; fake robots drive the jobs over the robot websocket.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterator

import pytest
from fastapi.testclient import TestClient

from backend.main import create_app
from tests.factories import FakeRobot, create_robot, eventually, login, user_headers
from tests.webhook_receiver import Behaviour, Receiver

JOB = {"source": "st_sample_prep", "destination": "st_centrifuge"}
JOB_TYPES = [
    "job.created",
    "job.assigned",
    "job.picked_up",
    "job.delivered",
    "job.completed",
    "job.failed",
    "job.cancelled",
]


def make_client(server_settings, **settings) -> TestClient:
    fast = {
        "webhook_allow_private": True,  # the receiver is on 127.0.0.1
        "webhook_retry_base_s": 0.05,
        "webhook_retry_max_s": 0.2,
        "webhook_poll_s": 0.05,
        "webhook_timeout_s": 2.0,
        **settings,
    }
    return TestClient(create_app(server_settings.model_copy(update=fast)))


@pytest.fixture
def hooks_client(server_settings) -> Iterator[TestClient]:
    with make_client(server_settings) as client:
        yield client


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    running = Receiver().start()
    yield running
    running.stop()


def subscribe(client, url: str, events: list[str] | None = None, **more) -> dict:
    answer = client.post(
        "/api/v1/webhooks",
        json={"url": url, "events": events or JOB_TYPES, **more},
        headers=login(client),
    )
    assert answer.status_code == 201, answer.text
    return answer.json()


def run_job(client, robot: FakeRobot, body: dict | None = None) -> int:
    """Submit a job, and let `robot` carry it through to `finished`."""
    job_id = client.post("/api/v1/jobs", json=body or JOB, headers=login(client)).json()["id"]
    assert robot.take_job().job_id == job_id
    phases = ["to_source", "grasping", "to_destination", "placing", "to_charger", "docking"]
    robot.event(job_id, 1, "accepted")
    for seq, phase in enumerate(phases, 2):
        robot.event(job_id, seq, "phase", phase=phase)
    robot.event(job_id, len(phases) + 2, "finished")
    robot.state("idle")
    return job_id


def deliveries(client, webhook_id: int) -> list[dict]:
    answer = client.get(f"/api/v1/webhooks/{webhook_id}/deliveries", headers=login(client))
    assert answer.status_code == 200, answer.text
    return answer.json()


def test_the_secret_is_shown_once_and_only_admins_manage_webhooks(hooks_client) -> None:
    client = hooks_client
    created = subscribe(client, "https://lims.example.org/hooks", ["job.delivered"])
    assert created["secret"].startswith("whsec_") and len(created["secret"]) > 30
    listed = client.get("/api/v1/webhooks", headers=login(client)).json()
    assert [w["id"] for w in listed] == [created["id"]]
    assert "secret" not in listed[0]
    one = client.get(f"/api/v1/webhooks/{created['id']}", headers=login(client)).json()
    assert "secret" not in one and one["events"] == ["job.delivered"]
    operator = user_headers(client, "operator")
    assert client.get("/api/v1/webhooks", headers=operator).status_code == 403
    changed = client.patch(
        f"/api/v1/webhooks/{created['id']}",
        json={"events": ["job.failed"], "enabled": False},
        headers=login(client),
    ).json()
    assert (changed["events"], changed["enabled"]) == (["job.failed"], False)
    assert client.delete(f"/api/v1/webhooks/{created['id']}", headers=login(client)).status_code
    assert client.get("/api/v1/webhooks", headers=login(client)).json() == []
    assert client.get(f"/api/v1/webhooks/{created['id']}", headers=login(client)).status_code == 404


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"url": "ftp://lims.example.org/x"}, "url", "http or https"),
        ({"url": "file:///etc/passwd"}, "url", "http or https"),
        ({"url": "https://"}, "url", "no host"),
        ({"url": "https://user:pw@lims.example.org/"}, "url", "password"),
        ({"url": "http://10.1.2.3/hook"}, "url", "private-network"),
        ({"url": "http://127.0.0.1:9/hook"}, "url", "private-network"),
        ({"url": "http://[::1]/hook"}, "url", "private-network"),
        ({"url": "http://169.254.169.254/latest/meta-data"}, "url", "private-network"),
        ({"url": "http://localhost/hook"}, "url", "private-network"),
        ({"events": ["job.teleported"]}, "events", "job.created"),
        ({"events": []}, "events", "at least 1"),
    ],
    ids=lambda v: str(v)[:40] if isinstance(v, dict) else None,
)
def test_bad_webhooks_are_422_naming_the_field(client, body: dict, field: str, words: str) -> None:
    full = {"url": "https://lims.example.org/hook", "events": ["job.created"], **body}
    answer = client.post("/api/v1/webhooks", json=full, headers=login(client))
    assert answer.status_code == 422, answer.text
    detail = answer.json()["detail"]
    assert any(d["loc"][:2] == ["body", field] and words in d["msg"] for d in detail), detail
    assert client.get("/api/v1/webhooks", headers=login(client)).json() == []


def test_a_job_is_delivered_signed_and_in_order(hooks_client, receiver: Receiver) -> None:
    client = hooks_client
    hook = subscribe(client, receiver.url)
    receiver.secret = hook["secret"]
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    job_id = run_job(client, robot)
    want = ["job.created", "job.assigned", "job.picked_up", "job.delivered", "job.completed"]
    eventually(lambda: len(receiver.unique()) >= 5, timeout=10)
    assert receiver.types() == want
    assert all(item.verified for item in receiver.received)
    payloads = [item.payload for item in receiver.unique()]
    assert {p["data"]["id"] for p in payloads} == {job_id}
    assert payloads[3]["data"]["delivered_station"] == "st_centrifuge"
    assert payloads[4]["data"]["status"] == "completed"
    log = eventually(
        lambda: (
            (d := deliveries(client, hook["id"]))
            and all(x["status"] == "delivered" for x in d)
            and d
        )
    )
    assert [d["event_type"] for d in reversed(log)] == want
    assert all(d["attempts"] == 1 and d["last_status_code"] == 200 for d in log)
    assert {d["message_id"] for d in log} == {item.message_id for item in receiver.unique()}
    robot.close()


def test_a_failing_receiver_is_retried_in_order_marked_failing_and_alerted(
    server_settings, receiver: Receiver
) -> None:
    receiver.behaviour = Behaviour(status=503)
    with make_client(server_settings, webhook_failing_after=3) as client:
        hook = subscribe(client, receiver.url, ["job.created", "job.cancelled"])
        receiver.secret = hook["secret"]
        headers = login(client)
        job_id = client.post("/api/v1/jobs", json=JOB, headers=headers).json()["id"]
        client.post(f"/api/v1/jobs/{job_id}/cancel", headers=headers)
        eventually(lambda: len(receiver.received) >= 4, timeout=10)
        # In order per job: the cancel waits while `job.created` is being retried.
        assert {r.payload["type"] for r in receiver.received} == {"job.created"}
        failing = eventually(
            lambda: client.get(f"/api/v1/webhooks/{hook['id']}", headers=headers).json()["failing"]
        )
        assert failing
        # The sender marks it failing, then asks the hub to raise the alert.
        alert = eventually(
            lambda: next(
                (
                    a
                    for a in client.get("/api/v1/alerts?active=true", headers=headers).json()
                    if a["kind"] == "webhook_failing"
                ),
                None,
            )
        )
        assert f"webhook {hook['id']}" in alert["message"] and "HTTP 503" in alert["message"]
        pending = deliveries(client, hook["id"])[-1]
        assert pending["status"] == "pending" and pending["attempts"] >= 3
        assert pending["last_status_code"] == 503 and pending["next_attempt_at"]

        receiver.behaviour = Behaviour(status=204)
        eventually(lambda: receiver.types() == ["job.created", "job.cancelled"], timeout=10)
        assert all(r.verified for r in receiver.received)
        eventually(
            lambda: (
                not client.get(f"/api/v1/webhooks/{hook['id']}", headers=headers).json()["failing"]
            )
        )
        kinds = [a["kind"] for a in client.get("/api/v1/alerts", headers=headers).json()]
        assert kinds.count("webhook_failing") == 1  # raised once, not per attempt


def test_a_slow_receiver_times_out_and_a_huge_answer_fails_without_sticking(
    server_settings, receiver: Receiver
) -> None:
    receiver.behaviour = Behaviour(delay_s=3.0)
    with make_client(server_settings, webhook_timeout_s=0.3) as client:
        hook = subscribe(client, receiver.url, ["job.created"])
        headers = login(client)
        client.post("/api/v1/jobs", json=JOB, headers=headers)
        slow = eventually(lambda: [d for d in deliveries(client, hook["id"]) if d["attempts"]])
        assert "no complete answer within 0.3 s" in slow[0]["last_error"]
        receiver.behaviour = Behaviour(body_bytes=5_000_000)
        huge = eventually(
            lambda: [d for d in deliveries(client, hook["id"]) if "larger than" in d["last_error"]],
            timeout=10,
        )
        assert huge[0]["status"] == "pending" and huge[0]["last_status_code"] == 200
        receiver.behaviour = Behaviour()
        eventually(lambda: deliveries(client, hook["id"])[0]["status"] == "delivered", timeout=10)
        # The fleet was never held up: jobs are still taken at once.
        assert client.post("/api/v1/jobs", json=JOB, headers=headers).status_code == 201


def test_a_private_receiver_is_refused_at_send_time_too(server_settings) -> None:
    with make_client(server_settings, webhook_allow_private=False) as client:
        hook = subscribe(client, "https://lims.example.org/hook", ["job.created"])
        # The name now resolves to a private address (DNS changed after it was saved).
        client.app.state.hub.outbox.subscriptions[hook["id"]].url = "http://127.0.0.1:9/hook"
        client.post("/api/v1/jobs", json=JOB, headers=login(client))
        tried = eventually(lambda: [d for d in deliveries(client, hook["id"]) if d["attempts"]])
        assert "refused" in tried[0]["last_error"] and "private-network" in tried[0]["last_error"]


def test_send_test_event_and_redeliver(hooks_client, receiver: Receiver) -> None:
    client = hooks_client
    hook = subscribe(client, receiver.url, ["job.completed"])
    receiver.secret = hook["secret"]
    answer = client.post(f"/api/v1/webhooks/{hook['id']}/test", headers=login(client))
    assert answer.status_code == 202, answer.text
    test = answer.json()
    assert test["event_type"] == "webhook.test" and test["status"] == "pending"
    eventually(lambda: receiver.types() == ["webhook.test"])
    assert receiver.received[0].verified
    assert receiver.received[0].payload["data"] == {"webhook_id": hook["id"], "sent_by": "admin"}
    eventually(lambda: deliveries(client, hook["id"])[0]["status"] == "delivered")

    again = client.post(
        f"/api/v1/webhooks/{hook['id']}/deliveries/{test['id']}/redeliver", headers=login(client)
    )
    assert again.status_code == 202, again.text
    eventually(lambda: len(receiver.received) == 2)
    assert receiver.received[1].message_id == receiver.received[0].message_id  # same webhook-id
    assert len(receiver.unique()) == 1
    done = eventually(
        lambda: (d := deliveries(client, hook["id"])[0])["status"] == "delivered" and d
    )
    assert done["attempts"] == 2
    missing = f"/api/v1/webhooks/{hook['id']}/deliveries/999/redeliver"
    assert client.post(missing, headers=login(client)).status_code == 404
    assert client.post("/api/v1/webhooks/999/test", headers=login(client)).status_code == 404


def test_the_external_ref_prefix_filters_jobs(hooks_client, receiver: Receiver) -> None:
    client = hooks_client
    subscribe(client, receiver.url, ["job.created"], external_ref_prefix="LIMS-A/")
    headers = login(client)
    for ref in ("LIMS-B/1", "LIMS-A/7", None):
        client.post("/api/v1/jobs", json={**JOB, "external_ref": ref}, headers=headers)
    eventually(lambda: receiver.received)
    client.post("/api/v1/webhooks", json={}, headers=headers)  # a round trip of time
    assert [r.payload["data"]["external_ref"] for r in receiver.unique()] == ["LIMS-A/7"]


def test_pending_deliveries_survive_a_restart(server_settings, receiver: Receiver) -> None:
    receiver.behaviour = Behaviour(status=500)
    with make_client(server_settings) as client:
        hook = subscribe(client, receiver.url, ["job.created"])
        client.post("/api/v1/jobs", json=JOB, headers=login(client))
        eventually(lambda: receiver.received)
    receiver.behaviour = Behaviour()
    with make_client(server_settings) as client:
        done = eventually(lambda: deliveries(client, hook["id"])[0]["status"] == "delivered")
        assert done
    assert receiver.types() == ["job.created"]


@pytest.mark.alone
def test_dispatch_is_not_slowed_while_1000_deliveries_retry(server_settings) -> None:
    """The receiver is down (nothing listens on its port) and 1,000 deliveries keep
    retrying; jobs are dispatched as fast as before (median from submit to assignment)."""
    from datetime import UTC, datetime, timedelta

    from backend.db.models import WebhookDeliveryRow
    from robot_agent import protocol as p

    with make_client(server_settings, webhook_retry_base_s=1.0, webhook_retry_max_s=5.0) as client:
        headers = login(client)
        robot = FakeRobot(client, "1A", create_robot(client, "1A"))
        robot.connect()
        hook = subscribe(client, "http://127.0.0.1:9/hook", ["job.failed"])

        def dispatch_ms(count: int, until: Callable[[], bool] = lambda: True) -> float:
            """The median of `count` or more dispatches: more while `until()` is false."""
            times: list[float] = []
            while len(times) < count or (not until() and len(times) < 20 * count):
                start = time.perf_counter()
                client.post("/api/v1/jobs", json=JOB, headers=headers)
                assign = robot.recv_until(p.AssignJob)
                times.append((time.perf_counter() - start) * 1000)
                robot.ack(assign)
                robot.event(assign.job_id, 1, "accepted")
                robot.event(assign.job_id, 2, "finished")
                robot.state("idle")
            return statistics.median(times)

        dispatch_ms(5)
        before = dispatch_ms(40)
        now = datetime.now(UTC)
        with client.app.state.sessions() as session:
            session.execute(
                WebhookDeliveryRow.__table__.insert(),
                [
                    {
                        "webhook_id": hook["id"],
                        "message_id": f"msg_load_{n}",
                        "event_type": "job.failed",
                        "job_id": 10_000 + n,
                        "body": "{}",
                        "status": "pending",
                        "attempts": 0,
                        "next_attempt_at": now,
                        "retry_until": now + timedelta(hours=25),
                        "last_error": "",
                        "created_at": now,
                    }
                    for n in range(1000)
                ],
            )
            session.commit()
        sender = client.app.state.webhooks
        eventually(lambda: sender.pending() == 1000 and sender.attempts_made > 100, timeout=20)
        attempts = sender.attempts_made
        # Dispatches go on until the sender has made 40 attempts meanwhile (the retries
        # are spread over their 1-5 s backoff, the 40 dispatches may take less).
        during = dispatch_ms(40, until=lambda: sender.attempts_made - attempts >= 40)
        assert sender.attempts_made - attempts >= 40, "the deliveries were not retrying"
        assert sender.pending() == 1000
        robot.close()
    assert during <= before * 1.5 + 10, (before, during)


def test_robot_disconnects_and_alerts_are_sent_too(hooks_client, receiver: Receiver) -> None:
    client = hooks_client
    hook = subscribe(
        client, receiver.url, ["robot.disconnected", "alert.raised"], external_ref_prefix="X/"
    )
    receiver.secret = hook["secret"]
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    robot.state("idle", battery=10)  # below the minimum: a battery_low alert
    eventually(lambda: "alert.raised" in receiver.types())
    robot.close()
    eventually(lambda: "robot.disconnected" in receiver.types())
    by_type = {item.payload["type"]: item.payload["data"] for item in receiver.unique()}

    def raised() -> list[dict]:
        return [i.payload["data"] for i in receiver.unique() if i.payload["type"] == "alert.raised"]

    # The low battery, then (after the close) the robot going offline.
    eventually(lambda: len(raised()) >= 2)
    alerts = raised()
    assert [a["kind"] for a in alerts][:2] == ["battery_low", "robot_offline"]
    assert {a["robot_id"] for a in alerts} == {"1A"}
    assert by_type["robot.disconnected"]["id"] == "1A"
    assert by_type["robot.disconnected"]["connected"] is False
    assert all(item.verified for item in receiver.received)
