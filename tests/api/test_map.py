"""The versioned map: validation saves nothing on failure; new versions reach robots."""

from __future__ import annotations

from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, eventually, login, user_headers


def current(client, headers) -> dict:
    return client.get("/api/v1/map", headers=headers).json()


def test_invalid_map_is_422_with_problems_and_no_new_version(client) -> None:
    editor = user_headers(client, "map_editor")
    building = current(client, editor)["building"]
    floor = building["floors"][0]
    floor["landmarks"].append(dict(floor["landmarks"][0]))  # landmark ID used twice
    floor["stations"].append({"id": "st_ghost", "name": "Ghost", "kind": "lab", "node": "nowhere"})
    response = client.put("/api/v1/map", json={"building": building}, headers=editor)
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert len(problems) >= 2
    assert all(set(problem) == {"element", "message"} for problem in problems)
    assert any(
        "st_ghost" in problem["element"] or "nowhere" in problem["message"] for problem in problems
    )
    assert [v["version"] for v in client.get("/api/v1/map/versions", headers=editor).json()] == [1]


def test_structurally_broken_map_is_422_with_problems(client) -> None:
    editor = user_headers(client, "map_editor")
    response = client.put(
        "/api/v1/map", json={"building": {"name": "x", "floors": "no"}}, headers=editor
    )
    assert response.status_code == 422
    assert response.json()["detail"]["problems"][0]["element"] == "floors"


def test_new_version_pushed_to_robots_and_ack_recorded(client) -> None:
    admin = login(client)
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    job = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=admin,
    ).json()
    robot.take_job()
    building = current(client, admin)["building"]
    building["name"] = "CELISCA renamed"
    response = client.put(
        "/api/v1/map", json={"building": building, "note": "rename"}, headers=admin
    )
    assert response.status_code == 201, response.text
    assert response.json()["version"] == 2
    update = robot.recv_until(p.MapUpdate)
    assert update.map_version == 2 and update.building["name"] == "CELISCA renamed"
    robot.send(p.MapAck(seq=0, map_version=2))
    eventually(lambda: client.get("/api/v1/robots/1A", headers=admin).json()["map_version"] == 2)
    assert client.get(f"/api/v1/jobs/{job['id']}", headers=admin).json()["map_version"] == 1
    versions = client.get("/api/v1/map/versions", headers=admin).json()
    newest = versions[0]
    assert (newest["version"], newest["created_by"], newest["note"]) == (2, "admin", "rename")
    assert (
        client.get("/api/v1/map/versions/1", headers=admin).json()["building"]["name"]
        != "CELISCA renamed"
    )
    assert client.get("/api/v1/health").json()["map_version"] == 2
    robot.close()


def test_saving_the_current_building_again_makes_no_version(client) -> None:
    admin = login(client)
    building = current(client, admin)["building"]
    again = client.put("/api/v1/map", json={"building": building, "note": "same"}, headers=admin)
    assert again.status_code == 200, again.text
    assert again.json()["version"] == 1 and again.json()["note"] != "same"
    yaml = client.get("/api/v1/map/export.yaml", headers=admin)
    imported = client.post(
        "/api/v1/map/import",
        content=yaml.content,
        headers={**admin, "Content-Type": "application/yaml"},
    )
    assert (imported.status_code, imported.json()["version"]) == (200, 1)
    assert [v["version"] for v in client.get("/api/v1/map/versions", headers=admin).json()] == [1]
    building["name"] = "renamed"
    changed = client.put("/api/v1/map", json={"building": building}, headers=admin)
    assert (changed.status_code, changed.json()["version"]) == (201, 2)


def test_schema_is_served(client) -> None:
    schema = client.get("/api/v1/map/schema", headers=login(client)).json()
    assert schema["title"] == "Building" and "floors" in schema["properties"]
