"""Oversized ids and over-deep or oversized bodies are 4xx naming the problem, never 500."""

from __future__ import annotations

import pytest

from tests.factories import login

BIG = "99999999999999999999"  # > 2^63 - 1


@pytest.mark.parametrize(
    ("method", "url", "where"),
    [
        ("POST", "/jobs/8540320435626238535758071066265649152/cancel", ["path", "job_id"]),
        ("GET", "/jobs/3449021884065787318108160", ["path", "job_id"]),
        ("POST", "/alerts/23404996034447761408/ack", ["path", "alert_id"]),
        ("GET", "/jobs?offset=1732175693114970104439767040", ["query", "offset"]),
        ("GET", f"/map/versions/{BIG}", ["path", "version"]),
        ("DELETE", f"/api-keys/{BIG}", ["path", "key_id"]),
        ("DELETE", f"/map/floors/{BIG}", ["path", "number"]),
        ("DELETE", f"/map/floors/2/landmarks/{BIG}", ["path", "landmark_id"]),
        ("GET", f"/stations?floor={BIG}", ["query", "floor"]),
    ],
)
def test_integer_over_64_bits_is_422_naming_the_parameter(
    client, method: str, url: str, where: list[str]
) -> None:
    response = client.request(method, "/api/v1" + url, headers=login(client))
    assert response.status_code == 422, response.text
    (error,) = response.json()["detail"]
    assert error["loc"] == where
    assert error["type"] == "less_than_equal"


def test_largest_64_bit_id_is_a_plain_404(client) -> None:
    response = client.get(f"/api/v1/jobs/{2**63 - 1}", headers=login(client))
    assert response.status_code == 404


def deep(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.mark.parametrize(
    ("method", "url", "auth"),
    [
        ("POST", "/auth/token", False),
        ("POST", "/jobs", True),
        ("PUT", "/map", True),
        ("POST", "/users", True),
    ],
)
def test_json_nested_1500_deep_is_422_everywhere(client, method: str, url: str, auth: bool) -> None:
    headers = {"Content-Type": "application/json", **(login(client) if auth else {})}
    body = '{"username": ' + deep(1500) + ', "password": "x"}'
    response = client.request(method, "/api/v1" + url, content=body, headers=headers)
    assert response.status_code == 422, response.text
    assert response.json() == {
        "detail": [
            {"loc": ["body"], "msg": "JSON nested deeper than 64 levels", "type": "json_too_deep"}
        ]
    }


def test_json_nested_64_deep_passes_the_guard(client) -> None:
    body = '{"username": ' + deep(63) + ', "password": "x"}'
    response = client.post(
        "/api/v1/auth/token", content=body, headers={"Content-Type": "application/json"}
    )
    assert response.status_code == 422  # the login's own answer: a list is no username
    assert response.json()["detail"] == "expected {username, password}"


def test_brackets_inside_strings_do_not_count(client) -> None:
    body = '{"username": "' + "[" * 5000 + '", "password": "x"}'
    response = client.post(
        "/api/v1/auth/token", content=body, headers={"Content-Type": "application/json"}
    )
    assert response.status_code == 401


def test_body_over_the_cap_is_413(client) -> None:
    body = b'{"building": "' + b"x" * (6 * 1024 * 1024) + b'"}'
    response = client.put(
        "/api/v1/map", content=body, headers={**login(client), "Content-Type": "application/json"}
    )
    assert response.status_code == 413
    assert response.json() == {"detail": {"message": "the request body is larger than 6 MB"}}
