"""Revoking a credential closes the websockets it opened at once, with 4401."""

from __future__ import annotations

from typing import Any

import pytest
from starlette.websockets import WebSocketDisconnect

from robot_agent import protocol as p
from tests.factories import FakeRobot, api_key_headers, create_robot, login, user_headers

pytestmark = pytest.mark.timeout(30)  # the old server never closed them: fail, do not hang


def close_code(ws: Any, limit: int = 1000) -> int:
    """Read frames until the server closes the socket; its close code."""
    with pytest.raises(WebSocketDisconnect) as closed:
        for _ in range(limit):
            ws.receive_text()
    return closed.value.code


def test_revoking_an_api_key_closes_its_events_stream(client) -> None:
    key = api_key_headers(client)
    with client.websocket_connect("/api/v1/events", headers=key) as events:
        assert events.receive_json()["type"] == "snapshot"
        key_id = client.get("/api/v1/api-keys", headers=login(client)).json()[0]["id"]
        assert client.delete(f"/api/v1/api-keys/{key_id}", headers=login(client)).is_success
        assert close_code(events) == 4401


def test_deleting_a_user_closes_their_events_stream(client) -> None:
    viewer = user_headers(client, "viewer", "vic")
    other = user_headers(client, "viewer", "olly")
    with (
        client.websocket_connect("/api/v1/events", headers=viewer) as events,
        client.websocket_connect("/api/v1/events", headers=other) as bystander,
    ):
        assert events.receive_json()["type"] == "snapshot"
        assert bystander.receive_json()["type"] == "snapshot"
        assert client.delete("/api/v1/users/vic", headers=login(client)).status_code == 204
        assert close_code(events) == 4401
        # Another user's stream stays: a job still reaches it.
        create_robot(client, "9Z")
        frame = bystander.receive_json()
        assert frame["type"] in ("events", "snapshot")


def test_rotating_a_robot_token_closes_its_socket(client) -> None:
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    create_robot(client, "1A")  # rotates the token
    with pytest.raises(WebSocketDisconnect) as closed:
        for _ in range(100):
            robot.recv()
    assert closed.value.code == 4401
    robot.close()


def test_an_old_robot_token_is_refused_after_rotation(client) -> None:
    old = create_robot(client, "1A")
    new = create_robot(client, "1A")
    with (
        client.websocket_connect(
            "/api/v1/robots/ws", headers={"Authorization": f"Bearer {old}"}
        ) as ws,
        pytest.raises(WebSocketDisconnect) as closed,
    ):
        ws.receive_text()
    assert closed.value.code == 4401
    robot = FakeRobot(client, "1A", new)
    assert isinstance(robot.connect(), p.Welcome)
    robot.close()
