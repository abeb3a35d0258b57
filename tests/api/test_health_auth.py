"""Health, login, credentials and roles."""

from __future__ import annotations

from tests.conftest import ADMIN_PASSWORD
from tests.factories import api_key_headers, login, user_headers


def test_health_needs_no_credential(client) -> None:
    body = client.get("/api/v1/health").json()
    assert body["status"] == "ok"
    assert body["map_version"] == 1


def test_routes_without_credential_are_401(client) -> None:
    for path in [
        "/api/v1/robots",
        "/api/v1/jobs",
        "/api/v1/map",
        "/api/v1/stations",
        "/api/v1/alerts",
    ]:
        assert client.get(path).status_code == 401, path
    assert client.post("/api/v1/jobs", json={}).status_code == 401


def test_bad_token_is_401(client) -> None:
    headers = {"Authorization": "Bearer not-a-token"}
    assert client.get("/api/v1/robots", headers=headers).status_code == 401
    forged = login(client)["Authorization"][:-4] + "AAAA"
    assert client.get("/api/v1/robots", headers={"Authorization": forged}).status_code == 401


def test_login_wrong_password_is_401(client) -> None:
    response = client.post("/api/v1/auth/token", json={"username": "admin", "password": "nope"})
    assert response.status_code == 401


def test_login_accepts_form(client) -> None:
    response = client.post(
        "/api/v1/auth/token", data={"username": "admin", "password": ADMIN_PASSWORD}
    )
    assert response.status_code == 200
    assert response.json()["role"] == "admin"


def test_me(client) -> None:
    assert client.get("/api/v1/auth/me", headers=login(client)).json()["role"] == "admin"


def test_viewer_cannot_post_jobs(client) -> None:
    viewer = user_headers(client, "viewer")
    assert client.get("/api/v1/jobs", headers=viewer).status_code == 200
    response = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=viewer,
    )
    assert response.status_code == 403


def test_operator_cannot_put_map(client) -> None:
    operator = user_headers(client, "operator")
    building = client.get("/api/v1/map", headers=operator).json()["building"]
    response = client.put("/api/v1/map", json={"building": building}, headers=operator)
    assert response.status_code == 403


def test_api_key_acts_as_operator(client) -> None:
    lims = api_key_headers(client)
    me = client.get("/api/v1/auth/me", headers=lims).json()
    assert me == {"username": "api-key:lims", "role": "operator", "kind": "api_key"}
    response = client.post(
        "/api/v1/jobs",
        json={"source": "st_sample_prep", "destination": "st_centrifuge"},
        headers=lims,
    )
    assert response.status_code == 201
    assert client.get("/api/v1/users", headers=lims).status_code == 403


def test_revoked_api_key_is_401(client) -> None:
    admin = login(client)
    created = client.post("/api/v1/api-keys", json={"name": "old"}, headers=admin).json()
    assert client.delete(f"/api/v1/api-keys/{created['id']}", headers=admin).status_code == 204
    headers = {"Authorization": f"Bearer {created['key']}"}
    assert client.get("/api/v1/jobs", headers=headers).status_code == 401
    listed = client.get("/api/v1/api-keys", headers=admin).json()
    assert listed[0]["revoked_at"] is not None and "key" not in listed[0]


def test_deleted_user_token_stops_working(client) -> None:
    viewer = user_headers(client, "viewer", "temp")
    assert client.delete("/api/v1/users/temp", headers=login(client)).status_code == 204
    assert client.get("/api/v1/jobs", headers=viewer).status_code == 401


def test_an_admin_changes_a_role_and_it_holds_from_the_next_request(client) -> None:
    viewer = user_headers(client, "viewer", "vik")
    job = {"source": "st_sample_prep", "destination": "st_centrifuge"}
    assert client.post("/api/v1/jobs", json=job, headers=viewer).status_code == 403
    changed = client.patch("/api/v1/users/vik", json={"role": "operator"}, headers=login(client))
    assert changed.status_code == 200 and changed.json()["role"] == "operator"
    # The same login, not a new one: the role is read with the session.
    assert client.post("/api/v1/jobs", json=job, headers=viewer).status_code == 201
    assert client.get("/api/v1/auth/me", headers=viewer).json()["role"] == "operator"


def test_role_changes_refused_for_oneself_unknown_users_and_unknown_roles(client) -> None:
    admin = login(client)
    own = client.patch("/api/v1/users/admin", json={"role": "viewer"}, headers=admin)
    assert own.status_code == 409 and "your own role" in own.json()["detail"]
    assert (
        client.patch("/api/v1/users/nobody", json={"role": "viewer"}, headers=admin).status_code
        == 404
    )
    user_headers(client, "viewer", "vik")
    bad = client.patch("/api/v1/users/vik", json={"role": "root"}, headers=admin)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "role"]
    operator = user_headers(client, "operator", "olli")
    assert (
        client.patch("/api/v1/users/vik", json={"role": "admin"}, headers=operator).status_code
        == 403
    )
