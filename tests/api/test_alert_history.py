"""Alert history: acknowledged alerts are kept, with severity, filters and pages."""

from __future__ import annotations

from tests.factories import FakeRobot, create_robot, eventually, login


def _offline_alert_for(client, headers, robot_id: str) -> None:
    """A robot that connects and leaves raises a robot_offline alert (a warning)."""
    robot = FakeRobot(client, robot_id, create_robot(client, robot_id))
    robot.connect()
    robot.close()
    eventually(
        lambda: any(
            a["robot_id"] == robot_id
            for a in client.get("/api/v1/alerts?active=true", headers=headers).json()
        )
    )


def test_acknowledged_alerts_stay_in_the_history_with_their_severity(client) -> None:
    headers = login(client)
    for robot_id in ("1A", "2B", "3C"):
        _offline_alert_for(client, headers, robot_id)
    alerts = client.get("/api/v1/alerts", headers=headers).json()
    assert [a["robot_id"] for a in alerts] == ["3C", "2B", "1A"]  # newest first
    assert {a["severity"] for a in alerts} == {"warning"}
    first = alerts[-1]
    acked = client.post(f"/api/v1/alerts/{first['id']}/ack", headers=headers).json()
    assert acked["acknowledged_by"] == "admin"

    active = client.get("/api/v1/alerts?active=true", headers=headers).json()
    assert [a["robot_id"] for a in active] == ["3C", "2B"]
    history = client.get("/api/v1/alerts", headers=headers).json()
    assert [a["robot_id"] for a in history] == ["3C", "2B", "1A"]  # kept, not gone
    assert history[-1]["acknowledged_at"] is not None

    by_robot = client.get("/api/v1/alerts?robot_id=2B", headers=headers).json()
    assert [a["robot_id"] for a in by_robot] == ["2B"]
    warnings = client.get("/api/v1/alerts?severity=warning&kind=robot_offline", headers=headers)
    assert len(warnings.json()) == 3
    assert client.get("/api/v1/alerts?severity=critical", headers=headers).json() == []

    page = client.get("/api/v1/alerts?limit=2", headers=headers).json()
    assert [a["robot_id"] for a in page] == ["3C", "2B"]
    rest = client.get(f"/api/v1/alerts?limit=2&before_id={page[-1]['id']}", headers=headers)
    assert [a["robot_id"] for a in rest.json()] == ["1A"]


def test_an_unknown_severity_is_named(client) -> None:
    response = client.get("/api/v1/alerts?severity=urgent", headers=login(client))
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["query", "severity"]
    assert "urgent" in response.json()["detail"][0]["msg"]
