"""Logins: short access tokens, rotating refresh tokens, logout, password changes and policy."""

from __future__ import annotations

import base64
import json
import time

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from backend.main import create_app
from backend.security import issue_token
from tests.conftest import ADMIN_PASSWORD
from tests.factories import USER_PASSWORD, login

pytestmark = pytest.mark.timeout(60)


def log_in(client: TestClient, username: str = "admin", password: str = ADMIN_PASSWORD) -> dict:
    answer = client.post("/api/v1/auth/token", json={"username": username, "password": password})
    assert answer.status_code == 200, answer.text
    return answer.json()


def bearer(tokens: dict) -> dict[str, str]:
    return {"Authorization": f"Bearer {tokens['access_token']}"}


def refresh(client: TestClient, tokens: dict):
    return client.post("/api/v1/auth/refresh", json={"refresh_token": tokens["refresh_token"]})


def me(client: TestClient, tokens: dict) -> int:
    return client.get("/api/v1/auth/me", headers=bearer(tokens)).status_code


def add_user(
    client: TestClient, username: str, role: str = "viewer", password: str = USER_PASSWORD
):
    return client.post(
        "/api/v1/users",
        json={"username": username, "password": password, "role": role},
        headers=login(client),
    )


def test_access_tokens_are_short_lived_and_refresh_rotates(client) -> None:
    tokens = log_in(client)
    assert tokens["expires_in"] == 15 * 60
    assert tokens["refresh_expires_in"] > 11 * 3600
    assert tokens["refresh_token"].startswith("lfs_")
    renewed = refresh(client, tokens)
    assert renewed.status_code == 200, renewed.text
    renewed = renewed.json()
    assert renewed["refresh_token"] != tokens["refresh_token"]
    assert me(client, renewed) == 200
    # The next one works; the used one does not.
    assert refresh(client, renewed).status_code == 200


def test_a_refresh_token_used_twice_ends_the_login(client) -> None:
    tokens = log_in(client)
    renewed = refresh(client, tokens).json()
    assert refresh(client, tokens).status_code == 401  # copied: someone else has it
    assert me(client, renewed) == 401
    assert refresh(client, renewed).status_code == 401
    assert me(client, log_in(client)) == 200  # logging in again works


def test_an_expired_or_tampered_access_token_is_401(client) -> None:
    payload, _, signature = log_in(client)["access_token"].partition(".")
    assert me(client, {"access_token": payload[:-2] + "AA." + signature}) == 401
    claims = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    secret_key = client.app.state.secret_key
    expired = issue_token(
        secret_key, "admin", 60, time.time() - 3600, uid=claims["uid"], sid=claims["sid"]
    )
    assert me(client, {"access_token": expired}) == 401
    fresh = issue_token(secret_key, "admin", 60, uid=claims["uid"], sid=claims["sid"])
    assert me(client, {"access_token": fresh}) == 200  # the same claims, in time: valid


def test_logout_ends_the_login_and_closes_its_websockets(client) -> None:
    tokens, other = log_in(client), log_in(client)
    with (
        client.websocket_connect("/api/v1/events", headers=bearer(tokens)) as mine,
        client.websocket_connect("/api/v1/events", headers=bearer(other)) as theirs,
    ):
        assert mine.receive_json()["type"] == "snapshot"
        assert theirs.receive_json()["type"] == "snapshot"
        assert client.post("/api/v1/auth/logout", headers=bearer(tokens)).status_code == 204
        with pytest.raises(WebSocketDisconnect) as closed:
            for _ in range(1000):
                mine.receive_text()
        assert closed.value.code == 4401
    assert me(client, tokens) == 401
    assert refresh(client, tokens).status_code == 401
    assert me(client, other) == 200  # another login of the same user goes on


def test_an_api_key_cannot_log_out_or_change_a_password(client) -> None:
    key = client.post("/api/v1/api-keys", json={"name": "lims"}, headers=login(client)).json()
    headers = {"Authorization": f"Bearer {key['key']}"}
    assert client.post("/api/v1/auth/logout", headers=headers).status_code == 403
    change = {"current_password": ADMIN_PASSWORD, "new_password": "new-lab-secret-42"}
    assert client.post("/api/v1/auth/password", json=change, headers=headers).status_code == 403


def test_a_user_created_again_under_a_deleted_name_has_none_of_its_logins(client) -> None:
    assert add_user(client, "zed", "admin").status_code == 201
    old = log_in(client, "zed", USER_PASSWORD)
    assert client.delete("/api/v1/users/zed", headers=login(client)).status_code == 204
    assert add_user(client, "zed", "viewer").status_code == 201  # the last row again
    assert me(client, old) == 401
    assert refresh(client, old).status_code == 401
    forged = issue_token(client.app.state.secret_key, "zed", 600, None, uid=0, sid="x")
    assert me(client, {"access_token": forged}) == 401


def test_user_ids_are_never_reused(client) -> None:
    from sqlalchemy import select

    from backend.db.models import UserRow

    def id_of(name: str) -> int:
        with client.app.state.sessions() as session:
            return session.scalar(select(UserRow.id).where(UserRow.username == name))

    assert add_user(client, "last").status_code == 201
    first = id_of("last")
    assert client.delete("/api/v1/users/last", headers=login(client)).status_code == 204
    assert add_user(client, "last").status_code == 201
    assert id_of("last") > first


def test_changing_the_password_ends_the_other_logins(client) -> None:
    assert add_user(client, "pia", "operator").status_code == 201
    here, elsewhere = log_in(client, "pia", USER_PASSWORD), log_in(client, "pia", USER_PASSWORD)
    change = {"current_password": "not-my-password-1", "new_password": "new-lab-secret-42"}
    assert (
        client.post("/api/v1/auth/password", json=change, headers=bearer(here)).status_code == 403
    )
    change = {"current_password": USER_PASSWORD, "new_password": "password1234"}
    weak = client.post("/api/v1/auth/password", json=change, headers=bearer(here))
    assert weak.status_code == 422 and "common" in weak.text
    change["new_password"] = "new-lab-secret-42"
    with client.websocket_connect("/api/v1/events", headers=bearer(elsewhere)) as stream:
        assert stream.receive_json()["type"] == "snapshot"
        done = client.post("/api/v1/auth/password", json=change, headers=bearer(here))
        assert done.status_code == 204, done.text
        with pytest.raises(WebSocketDisconnect) as closed:
            for _ in range(1000):
                stream.receive_text()
        assert closed.value.code == 4401
    assert me(client, here) == 200 and me(client, elsewhere) == 401
    assert me(client, log_in(client, "pia", "new-lab-secret-42")) == 200


@pytest.mark.parametrize(
    ("username", "password", "rule"),
    [
        ("ann", "short-pw-1", "at least 12 characters"),
        ("ann", "        ", "at least 12 characters"),
        ("ann", " " * 12, "at least 5 different characters"),
        ("ann", "Password1234", "most common passwords"),
        ("ann", "qwerty123456", "most common passwords"),
        ("annabel", "my-name-is-Annabel", "must not contain the username"),
    ],
)
def test_the_password_policy_names_the_rule(client, username, password, rule) -> None:
    answer = add_user(client, username, password=password)
    assert answer.status_code == 422
    assert rule in str(answer.json()["detail"])
    assert password not in answer.text  # the refused password is not echoed back


def test_the_cli_applies_the_password_policy(server_settings, monkeypatch, capsys) -> None:
    from labfleet_cli.main import main

    monkeypatch.setenv("LABFLEET_DATABASE_URL", server_settings.database_url)
    assert main(["user", "create", "cli-user", "--password", "a"]) == 2
    assert "at least 12 characters" in capsys.readouterr().err
    assert main(["user", "create", "cli-user", "--password", "cli-user-pass-9"]) == 2
    assert "must not contain the username" in capsys.readouterr().err
    assert main(["user", "create", "cli-user", "--password", "lab-bench-river-9"]) == 0
    assert main(["user", "password", "cli-user", "--password", "password1234"]) == 2
    assert main(["user", "password", "cli-user", "--password", "lab-bench-lake-10"]) == 0


def test_a_weak_first_admin_password_is_refused_at_start(server_settings) -> None:
    settings = server_settings.model_copy(update={"admin_password": "admin"})
    with (
        pytest.raises(ValueError, match="LABFLEET_ADMIN_PASSWORD"),
        TestClient(create_app(settings)),
    ):
        pass
