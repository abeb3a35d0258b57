"""Test helpers: log in, create users, keys and robots, and fake robot agents."""

from __future__ import annotations

import json
from typing import Any

from fastapi.testclient import TestClient

from robot_agent import protocol as p
from tests.conftest import ADMIN_PASSWORD

USER_PASSWORD = "correct-horse-battery-7"  # of every user the tests create


def login(
    client: TestClient, username: str = "admin", password: str = ADMIN_PASSWORD
) -> dict[str, str]:
    response = client.post("/api/v1/auth/token", json={"username": username, "password": password})
    assert response.status_code == 200, response.text
    return {"Authorization": f"Bearer {response.json()['access_token']}"}


def user_headers(client: TestClient, role: str, username: str | None = None) -> dict[str, str]:
    """Create a user with `role` (as admin) and return its auth headers."""
    username = username or f"{role}-user"
    password = USER_PASSWORD
    response = client.post(
        "/api/v1/users",
        json={"username": username, "password": password, "role": role},
        headers=login(client),
    )
    assert response.status_code == 201, response.text
    return login(client, username, password)


def api_key_headers(client: TestClient, name: str = "lims") -> dict[str, str]:
    response = client.post("/api/v1/api-keys", json={"name": name}, headers=login(client))
    assert response.status_code == 201, response.text
    return {"Authorization": f"Bearer {response.json()['key']}"}


def create_robot(client: TestClient, robot_id: str, charger: str = "ch_2a") -> str:
    response = client.post(
        "/api/v1/robots", json={"id": robot_id, "charger": charger}, headers=login(client)
    )
    assert response.status_code == 201, response.text
    return response.json()["token"]


class FakeRobot:
    """A robot agent reduced to the wire protocol, over a TestClient websocket.

    Close it with `close()`; a TestClient closes the ones still connected through it on
    exit (tests/conftest.py): it would wait for them."""

    def __init__(self, client: TestClient, robot_id: str, token: str) -> None:
        self.client = client
        self.robot_id = robot_id
        self.token = token
        self.seq = 0
        self.ws: Any = None
        self._cm: Any = None
        self.map_version: int | None = None

    def connect(
        self, active_jobs: list[int] | None = None, *, battery: float = 90.0, **hello: Any
    ) -> p.Welcome:
        """Connect and say hello (`hello`: more Hello fields: payload, elevator, leases)."""
        self._cm = self.client.websocket_connect(
            "/api/v1/robots/ws", headers={"Authorization": f"Bearer {self.token}"}
        )
        self.ws = self._cm.__enter__()
        robots = self.client.__dict__.setdefault("fake_robots", [])
        robots.append(self)  # closed on the client's exit (tests/conftest.py)
        self.send(p.Hello(seq=0, robot_id=self.robot_id, active_jobs=active_jobs or [], **hello))
        welcome = self.recv()
        assert isinstance(welcome, p.Welcome), welcome
        update = self.recv()
        assert isinstance(update, p.MapUpdate), update
        self.map_version = update.map_version
        self.send(p.MapAck(seq=0, map_version=update.map_version))
        self.state("idle", battery=battery)
        return welcome

    def close(self) -> None:
        if self._cm is not None:
            cm, self._cm = self._cm, None
            self.client.__dict__.get("fake_robots", []).remove(self)
            cm.__exit__(None, None, None)

    def send(self, message: p.Message) -> None:
        self.seq += 1
        message.seq = self.seq
        self.ws.send_text(p.dump(message))

    def send_raw(self, text: str) -> None:
        self.ws.send_text(text)

    def recv(self) -> Any:
        return p.parse_to_agent(self.ws.receive_text())

    def recv_until(self, kind: type, limit: int = 200) -> Any:
        """Read messages until one of class `kind` arrives (acking hard ones on the way)."""
        for _ in range(limit):
            message = self.recv()
            if isinstance(message, kind):
                return message
        raise AssertionError(f"no {kind.__name__} within {limit} messages")

    def ack(self, message: p.Message) -> None:
        self.send(p.Ack(seq=0, ack_seq=message.seq))

    def state(
        self,
        status: str = "idle",
        *,
        battery: float = 90.0,
        job_id: int | None = None,
        phase: str | None = None,
        x: float = 0.0,
        y: float = 0.0,
        floor: int = 2,
        **more: Any,
    ) -> None:
        """Send a state report (`more`: other State fields, e.g. payload, elevator)."""
        self.send(
            p.State(
                seq=0,
                status=status,
                pose=p.Pose(x=x, y=y, theta=0.0, floor=floor),
                batteries=[
                    p.Battery(name="main", percent=battery),
                    p.Battery(name="aux", percent=min(100.0, battery + 5)),
                ],
                job_id=job_id,
                phase=phase,
                map_version=self.map_version,
                **more,
            )
        )

    def event(self, job_id: int, event_seq: int, kind: str, **extra: Any) -> p.Ack:
        """Send a job event and wait for its ack."""
        self.send(p.JobEvent(seq=0, job_id=job_id, event_seq=event_seq, kind=kind, **extra))
        sent = self.seq
        ack = self.recv_until(p.Ack)
        assert ack.ack_seq == sent
        return ack

    def take_job(self) -> p.AssignJob:
        """Wait for an assignment and acknowledge it."""
        assign = self.recv_until(p.AssignJob)
        self.ack(assign)
        return assign


def job_body(
    source: str = "st_sample_prep", destination: str = "st_centrifuge", **extra: Any
) -> str:
    return json.dumps({"source": source, "destination": destination, **extra})


def eventually(check: Any, timeout: float = 15.0, interval: float = 0.02) -> Any:
    """Poll `check()` until it returns something truthy (the hub works asynchronously;
    the timeout is generous because a loaded CI machine is slow, and costs only on failure)."""
    import time

    deadline = time.monotonic() + timeout
    while True:
        result = check()
        if result:
            return result
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s: {check}")
        time.sleep(interval)


def post_job(
    client: Any,
    headers: dict[str, str],
    source: str = "st_sample_prep",
    destination: str = "st_centrifuge",
) -> int:
    """Submit a transport job; its id."""
    answer = client.post(
        "/api/v1/jobs", json={"source": source, "destination": destination}, headers=headers
    )
    assert answer.status_code == 201, answer.text
    return int(answer.json()["id"])


def events_of(frame: dict[str, Any]) -> list[dict[str, Any]]:
    """The events of one events-stream frame (a batch; a snapshot holds none)."""
    return frame["events"] if frame["type"] == "events" else []
