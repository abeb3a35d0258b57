"""Reads of what the hub writes wait for its batch: a client that has seen a change (a
message to a robot, an event) never reads the database from before it."""

from __future__ import annotations

import os
import signal
import threading
import time

from tests.factories import FakeRobot, create_robot, eventually, login


def _offline_alerts(client, headers) -> list[dict]:
    alerts = client.get("/api/v1/alerts?active=true", headers=headers).json()
    return [a for a in alerts if a["kind"] == "robot_offline"]


def test_an_alert_list_read_after_a_change_waits_for_its_commit(client) -> None:
    headers = login(client)
    token = create_robot(client, "1A")
    robot = FakeRobot(client, "1A", token)
    robot.connect()
    robot.close()
    eventually(lambda: _offline_alerts(client, headers))

    store = client.app.state.hub.store
    os.kill(store.writer_pid, signal.SIGSTOP)  # the next batch is sent and not committed
    try:
        robot = FakeRobot(client, "1A", token)
        robot.connect()  # welcomed: the hub has cleared the alert, in memory
        answer: list[list[dict]] = []
        reader = threading.Thread(target=lambda: answer.append(_offline_alerts(client, headers)))
        reader.start()
        time.sleep(0.5)
        assert reader.is_alive(), "the list was read before the hub's batch was committed"
    finally:
        os.kill(store.writer_pid, signal.SIGCONT)
    reader.join(timeout=10)
    robot.close()
    assert answer == [[]]
