"""Map-file bombs over REST (security issue item 5): a clear 422, fast, and nothing saved."""

from __future__ import annotations

import time

import pytest

from tests.bombs import xlsx_far_cell, xlsx_zip_bomb, yaml_anchor_bomb
from tests.factories import login, user_headers

YAML = {"Content-Type": "application/yaml"}


@pytest.fixture
def editor(client) -> dict[str, str]:
    return user_headers(client, "map_editor")


def versions(client) -> list[int]:
    return [v["version"] for v in client.get("/api/v1/map/versions", headers=login(client)).json()]


def problems(response) -> list[dict[str, str]]:
    assert response.status_code == 422, response.text
    return response.json()["detail"]["problems"]


def test_yaml_anchor_bomb_is_422_naming_aliases_and_saves_nothing(client, editor) -> None:
    start = time.monotonic()
    response = client.post(
        "/api/v1/map/import", content=yaml_anchor_bomb(), headers={**editor, **YAML}
    )
    assert time.monotonic() - start < 10
    (problem,) = problems(response)
    assert problem["element"] == "line 4"
    assert problem["message"].startswith("YAML aliases are not allowed (*L)")
    assert versions(client) == [1]


def test_deeply_nested_yaml_is_422_naming_the_line(client, editor) -> None:
    nested: object = {}
    for _ in range(40):
        nested = {"a": nested}
    text = "name: deep\nfloors: []\nx: " + str(nested).replace("'", "") + "\n"
    (problem,) = problems(
        client.post("/api/v1/map/import", content=text, headers={**editor, **YAML})
    )
    assert problem == {"element": "line 3", "message": "YAML nested deeper than 32 levels"}


@pytest.mark.parametrize("apply", ["false", "true"])
def test_xlsx_with_a_cell_at_xfd5000_is_422_naming_its_size(client, editor, apply: str) -> None:
    start = time.monotonic()
    response = client.post(
        "/api/v1/map/sheet",
        params={"apply": apply},
        files={"file": ("survey.xlsx", xlsx_far_cell(), "application/octet-stream")},
        headers=editor,
    )
    assert time.monotonic() - start < 10
    (problem,) = problems(response)
    assert problem["row"] == 0 and problem["element"] == "file"
    assert problem["message"].startswith(
        "sheet 'Floor 2' is 5000 rows x 16384 columns; at most 20000 rows x 64 columns"
    )
    assert versions(client) == [1]


def test_xlsx_zip_bomb_is_422_before_it_is_unpacked(client, editor) -> None:
    bomb = xlsx_zip_bomb()
    assert len(bomb) < 400_000
    start = time.monotonic()
    response = client.post(
        "/api/v1/map/sheet",
        params={"apply": "true"},
        files={"file": ("survey.xlsx", bomb, "application/octet-stream")},
        headers=editor,
    )
    assert time.monotonic() - start < 10
    (problem,) = problems(response)
    assert problem["message"] == "the workbook unpacks to 86 MB; at most 32 MB"
    assert versions(client) == [1]


def test_csv_with_too_many_columns_is_422(client, editor) -> None:
    sheet = ("floor,from,to,dx,dy,orientation" + ",x" * 100 + "\n").encode()
    response = client.post(
        "/api/v1/map/sheet",
        files={"file": ("survey.csv", sheet, "text/csv")},
        headers=editor,
    )
    (problem,) = problems(response)
    assert problem["message"].startswith("sheet 'CSV' is at least 1 rows x 106 columns")


def many_landmarks(count: int = 20_000) -> dict[str, object]:
    """A building of one floor with `count` landmarks (about 40 bytes of YAML each)."""
    landmarks = [{"id": k, "x": k * 0.5, "y": 0.0} for k in range(count)]
    return {"name": "big", "floors": [{"number": 1, "landmarks": landmarks}]}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("map_time_limit_s", 0.001, "reading the file took longer than 0.001 s"),
        ("map_memory_limit_mb", 1, "reading the file needs more than 1 MB of memory"),
    ],
)
def test_worker_over_its_time_or_memory_limit_is_422(
    server_settings, field: str, value: float, message: str
) -> None:
    import yaml
    from fastapi.testclient import TestClient

    from backend.main import create_app

    with TestClient(create_app(server_settings)):
        pass  # migrate and import map version 1 under the normal limits
    big = many_landmarks()
    with TestClient(create_app(server_settings.model_copy(update={field: value}))) as client:
        editor = user_headers(client, "map_editor")
        response = client.post(
            "/api/v1/map/import", content=yaml.safe_dump(big), headers={**editor, **YAML}
        )
        assert problems(response) == [{"element": "file", "message": message}]
        response = client.put("/api/v1/map", json={"building": big}, headers=editor)
        assert problems(response) == [{"element": "file", "message": message}]
        assert versions(client) == [1]
