"""Fine-grained map edits and YAML import/export: each save is one validated new version."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
import yaml

from maps.model import Building
from robot_agent import protocol as p
from tests.factories import FakeRobot, create_robot, login, user_headers

BuildingData = dict[str, Any]


def versions(client, headers) -> list[int]:
    return [v["version"] for v in client.get("/api/v1/map/versions", headers=headers).json()]


def building(client, headers) -> BuildingData:
    return client.get("/api/v1/map", headers=headers).json()["building"]


def floor(b: BuildingData, number: int) -> dict[str, Any]:
    return next(f for f in b["floors"] if f["number"] == number)


def by_id(items: list[dict[str, Any]], element_id: Any) -> dict[str, Any] | None:
    return next((item for item in items if item["id"] == element_id), None)


@pytest.fixture
def editor(client) -> dict[str, str]:
    return user_headers(client, "map_editor")


# One edit per route: (method, path, body, check of the new building).
EDITS: list[tuple[str, str, Any, Callable[[BuildingData], bool]]] = [
    (
        "PUT",
        "/floors/2/landmarks/2199",
        {"id": 2199, "x": 3.0, "y": 0.75, "orientation": 45.0},
        lambda b: by_id(floor(b, 2)["landmarks"], 2199)["orientation"] == 45.0,
    ),
    (
        "PUT",
        "/floors/2/landmarks/2102",
        {"id": 2102, "x": 1.5, "y": 0.0, "orientation": -90.0, "height": 2.6},
        lambda b: by_id(floor(b, 2)["landmarks"], 2102)["height"] == 2.6,
    ),
    (
        "PUT",
        "/floors/2/stations/st_sealer",
        {"id": "st_sealer", "name": "Heat sealer", "kind": "place", "node": "st_sealer"},
        lambda b: by_id(floor(b, 2)["stations"], "st_sealer")["name"] == "Heat sealer",
    ),
    (
        "DELETE",
        "/floors/2/stations/st_storage",
        None,
        lambda b: by_id(floor(b, 2)["stations"], "st_storage") is None,
    ),
    (
        "PUT",
        "/floors/2/nodes/f2_k1",
        {"id": "f2_k1", "x": 3.0, "y": 0.1, "kind": "key"},
        lambda b: by_id(floor(b, 2)["nodes"], "f2_k1")["y"] == 0.1,
    ),
    (
        "PUT",
        "/floors/3/paths/f3_sub_reader",
        {
            "id": "f3_sub_reader",
            "kind": "subpath",
            "nodes": ["st_lc_ms", "f3_k1", "st_plate_reader"],
        },
        lambda b: by_id(floor(b, 3)["paths"], "f3_sub_reader")["nodes"][0] == "st_lc_ms",
    ),
    (
        "PUT",
        "/floors/3/measurements",
        [{"from_id": 3101, "to_id": 3102, "dx": 2.0, "dy": 0.0}],
        lambda b: len(floor(b, 3)["measurements"]) == 1,
    ),
    (
        "PUT",
        "/floors/4",
        {"number": 4, "name": "4th floor (planned)", "elevation": 8.0},
        lambda b: floor(b, 4)["name"] == "4th floor (planned)",
    ),
    (
        "PUT",
        "/elevators/E1",
        {
            "id": "E1",
            "name": "Goods lift",
            "entries": {"2": "f2_lift", "3": "f3_lift"},
            "cabins": {"2": "f2_cabin", "3": "f3_cabin"},
            "cabin_landmark": 1001,
        },
        lambda b: b["elevators"][0]["name"] == "Goods lift",
    ),
    (
        "PUT",
        "/floors/2/doors/D2",
        {"id": "D2", "path": "f2_backbone", "a": "f2_k2", "b": "f2_k3", "controller": "10.0.0.9:7"},
        lambda b: by_id(floor(b, 2)["doors"], "D2")["controller"] == "10.0.0.9:7",
    ),
    (
        "DELETE",
        "/floors/2/doors/D2",
        None,
        lambda b: floor(b, 2)["doors"] == [],
    ),
]


@pytest.mark.parametrize(
    ("method", "path", "body", "check"), EDITS, ids=[f"{m} {p}" for m, p, _, _ in EDITS]
)
def test_each_edit_route_makes_exactly_one_new_version(
    client, editor, method: str, path: str, body: Any, check: Callable[[BuildingData], bool]
) -> None:
    response = client.request(
        method, f"/api/v1/map{path}", json=body, params={"note": "edit"}, headers=editor
    )
    assert response.status_code == (201 if method == "PUT" else 200), response.text
    saved = response.json()
    assert (saved["version"], saved["created_by"], saved["note"]) == (2, "map_editor-user", "edit")
    assert check(saved["building"])
    assert check(building(client, editor))
    assert versions(client, editor) == [2, 1]


def test_added_elements_can_be_deleted_again(client, editor) -> None:
    steps = [
        ("PUT", "/floors/2/nodes/f2_spare", {"id": "f2_spare", "x": 3.0, "y": 0.5}),
        (
            "PUT",
            "/floors/2/paths/f2_spur",
            {"id": "f2_spur", "kind": "subpath", "nodes": ["f2_k1", "f2_spare"]},
        ),
        ("DELETE", "/floors/2/paths/f2_spur", None),
        ("DELETE", "/floors/2/nodes/f2_spare", None),
        ("PUT", "/floors/2/landmarks/2199", {"id": 2199, "x": 3.0, "y": 0.75}),
        ("DELETE", "/floors/2/landmarks/2199", None),
        ("PUT", "/floors/4", {"number": 4}),
        ("DELETE", "/floors/4", None),
    ]
    for method, path, body in steps:
        response = client.request(method, f"/api/v1/map{path}", json=body, headers=editor)
        assert response.status_code in (200, 201), (path, response.text)
    assert versions(client, editor)[0] == 1 + len(steps)
    final = building(client, editor)
    assert by_id(floor(final, 2)["nodes"], "f2_spare") is None
    assert by_id(floor(final, 2)["landmarks"], 2199) is None
    assert [f["number"] for f in final["floors"]] == [2, 3]


def test_duplicate_landmark_id_is_422_naming_it_and_saves_nothing(client, editor) -> None:
    response = client.put(
        "/api/v1/map/floors/2/landmarks/3101",
        json={"id": 3101, "x": 1.0, "y": 1.0},
        headers=editor,
    )
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert any(
        "landmark 3101" in p["element"] and "is also used on floor" in p["message"]
        for p in problems
    ), problems
    assert versions(client, editor) == [1]
    assert by_id(floor(building(client, editor), 2)["landmarks"], 3101) is None


@pytest.mark.parametrize(
    ("method", "path", "body", "needle"),
    [
        # a station on a node the floor lacks
        (
            "PUT",
            "/floors/2/stations/st_new",
            {"id": "st_new", "name": "New", "node": "nowhere"},
            "nowhere",
        ),
        # deleting the node a backbone, a station and the door stand on
        ("DELETE", "/floors/2/nodes/f2_k2", None, "f2_k2"),
        # deleting a landmark the measurements still name
        ("DELETE", "/floors/2/landmarks/2125", None, "2125"),
        # deleting a subpath strands its stations
        ("DELETE", "/floors/2/paths/f2_sub_prep", None, "not reachable"),
        # an elevator still serves floor 3
        ("DELETE", "/floors/3", None, "floor 3"),
        # the body's id must be the path's
        ("PUT", "/floors/2/nodes/f2_k1", {"id": "other", "x": 0, "y": 0}, "differs"),
        # an elevator entry on an unknown node
        (
            "PUT",
            "/elevators/E1",
            {
                "id": "E1",
                "entries": {"2": "ghost", "3": "f3_lift"},
                "cabins": {"2": "f2_cabin", "3": "f3_cabin"},
                "cabin_landmark": 1001,
            },
            "ghost",
        ),
        # a door between nodes that are not neighbours on its path
        (
            "PUT",
            "/floors/2/doors/D2",
            {"id": "D2", "path": "f2_backbone", "a": "f2_k0", "b": "f2_k3"},
            "neighbours",
        ),
    ],
)
def test_bad_edit_is_422_with_the_problem_and_saves_nothing(
    client, editor, method: str, path: str, body: Any, needle: str
) -> None:
    before = building(client, editor)
    response = client.request(method, f"/api/v1/map{path}", json=body, headers=editor)
    assert response.status_code == 422, response.text
    problems = response.json()["detail"]["problems"]
    assert any(needle in p["element"] + " " + p["message"] for p in problems), problems
    assert versions(client, editor) == [1]
    assert building(client, editor) == before


def test_structurally_bad_element_is_fastapi_422(client, editor) -> None:
    response = client.put(
        "/api/v1/map/floors/2/landmarks/2101",
        json={"id": 2101, "x": 0, "y": 0, "height": -1},
        headers=editor,
    )
    assert response.status_code == 422
    assert versions(client, editor) == [1]


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("PUT", "/floors/9/landmarks/9101"),
        ("DELETE", "/floors/2/landmarks/9999"),
        ("DELETE", "/floors/2/stations/st_missing"),
        ("DELETE", "/floors/9"),
        ("DELETE", "/elevators/E9"),
    ],
)
def test_edit_of_unknown_floor_or_element_is_404(client, editor, method: str, path: str) -> None:
    body = {"id": 9101, "x": 0, "y": 0} if method == "PUT" else None
    response = client.request(method, f"/api/v1/map{path}", json=body, headers=editor)
    assert response.status_code == 404, response.text
    assert versions(client, editor) == [1]


def test_measurements_with_solve_set_landmark_positions(client, editor) -> None:
    measurements = floor(building(client, editor), 3)["measurements"]
    measurements[0]["dx"] = 2.1  # 3102 and everything beyond it move 10 cm
    response = client.put(
        "/api/v1/map/floors/3/measurements",
        params={"solve": "true"},
        json=measurements,
        headers=editor,
    )
    assert response.status_code == 201, response.text
    landmarks = {lm["id"]: lm for lm in floor(response.json()["building"], 3)["landmarks"]}
    assert landmarks[3101]["x"] == 0.0
    assert landmarks[3102]["x"] == pytest.approx(2.1)
    assert landmarks[3113]["x"] == pytest.approx(23.1)


def test_operator_may_not_edit_the_map(client) -> None:
    operator = user_headers(client, "operator")
    for method, path, body in [
        ("PUT", "/floors/2/landmarks/2199", {"id": 2199, "x": 3.0, "y": 0.75}),
        ("DELETE", "/floors/2/stations/st_storage", None),
        ("PUT", "/floors/3/measurements", []),
        ("PUT", "/elevators/E1", {"id": "E1", "entries": {}, "cabin_landmark": 1001}),
        ("DELETE", "/floors/3", None),
    ]:
        response = client.request(method, f"/api/v1/map{path}", json=body, headers=operator)
        assert response.status_code == 403, path
    response = client.post(
        "/api/v1/map/import",
        content="name: x\n",
        headers={**operator, "Content-Type": "application/yaml"},
    )
    assert response.status_code == 403
    assert versions(client, operator) == [1]


def test_edit_is_pushed_to_connected_robots(client, editor) -> None:
    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    response = client.put(
        "/api/v1/map/floors/2/stations/st_sealer",
        json={"id": "st_sealer", "name": "Heat sealer", "node": "st_sealer"},
        headers=editor,
    )
    assert response.status_code == 201
    update = robot.recv_until(p.MapUpdate)
    assert update.map_version == 2
    assert by_id(floor(update.building, 2)["stations"], "st_sealer")["name"] == "Heat sealer"
    robot.close()


# ------------------------------------------------------------ YAML


def test_yaml_export_is_the_current_building(client) -> None:
    viewer = user_headers(client, "viewer")
    response = client.get("/api/v1/map/export.yaml", headers=viewer)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("application/yaml")
    exported = Building.model_validate(yaml.safe_load(response.text))
    assert exported.model_dump(mode="json") == building(client, viewer)


def test_yaml_import_as_body_and_as_file_makes_new_versions(client, editor) -> None:
    text = client.get("/api/v1/map/export.yaml", headers=editor).text
    renamed = text.replace("name: CELISCA (sample)", "name: CELISCA west wing")
    response = client.post(
        "/api/v1/map/import",
        content=renamed,
        params={"note": "from file"},
        headers={**editor, "Content-Type": "application/yaml"},
    )
    assert response.status_code == 201, response.text
    assert (response.json()["version"], response.json()["note"]) == (2, "from file")
    assert building(client, editor)["name"] == "CELISCA west wing"

    response = client.post(
        "/api/v1/map/import",
        files={"file": ("celisca.yaml", text.encode(), "application/yaml")},
        headers=editor,
    )
    assert response.status_code == 201, response.text
    assert response.json()["created_by"] == "map_editor-user"
    assert building(client, editor)["name"] == "CELISCA (sample)"
    assert versions(client, editor) == [3, 2, 1]


def test_yaml_import_that_fails_validation_is_422_and_saves_nothing(client, editor) -> None:
    data = building(client, editor)
    floor(data, 3)["landmarks"].append({"id": 2101, "x": 0.0, "y": 0.0})
    response = client.post(
        "/api/v1/map/import",
        content=yaml.safe_dump(data),
        headers={**editor, "Content-Type": "application/yaml"},
    )
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert any("2101" in p["element"] and "also used" in p["message"] for p in problems)
    assert versions(client, editor) == [1]


@pytest.mark.parametrize(
    ("text", "element"),
    [
        ("name: [unclosed\n", "line 2"),
        ("- just a list\n", "file"),
        ("name: x\nfloors: 3\n", "floors"),
    ],
)
def test_broken_yaml_import_is_422_naming_where(client, editor, text: str, element: str) -> None:
    response = client.post(
        "/api/v1/map/import", content=text, headers={**editor, "Content-Type": "application/yaml"}
    )
    assert response.status_code == 422
    assert response.json()["detail"]["problems"][0]["element"] == element
    assert versions(client, editor) == [1]


def test_yaml_import_over_5_mb_is_413(client, editor) -> None:
    response = client.post(
        "/api/v1/map/import",
        content=b"#" * (5 * 1024 * 1024 + 10_000),
        headers={**editor, "Content-Type": "application/yaml"},
    )
    assert response.status_code == 413
    assert versions(client, login(client)) == [1]
