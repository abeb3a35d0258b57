"""The auth matrix: every operation of the OpenAPI x every kind of credential.

What a route needs is read from its dependencies (the role checks of backend.api.deps),
not written down again here, and the operations are checked to be exactly the OpenAPI's:
a new route is in the matrix the day it is added. Expected: no, garbage, expired, tampered,
logged-out, robot and live-view credentials get 401 wherever a credential is needed; a
role below the route's gets 403; every other answer is neither 401/403 nor a 5xx. The
websockets get the same matrix with close codes.
"""

from __future__ import annotations

import base64
import json
import time
from dataclasses import dataclass
from typing import Any, get_args

import pytest
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from backend.api import deps
from backend.api.routes import ROUTERS, api_router
from backend.security import issue_token
from backend.states import Role
from tests.conftest import ADMIN_PASSWORD
from tests.factories import USER_PASSWORD, api_key_headers, create_robot, login, user_headers

pytestmark = pytest.mark.timeout(300)

ROLE_CHECKS = {
    get_args(alias)[1].dependency: role
    for alias, role in (
        (deps.CurrentUser, Role.viewer),
        (deps.Operator, Role.operator),
        (deps.MapEditor, Role.map_editor),
        (deps.Admin, Role.admin),
    )
}
# Operations that end the credential they are called with get a fresh login each time.
ENDS_ITS_LOGIN = {("POST", "/api/v1/auth/logout")}
# Only a user's login has a session: an API key is refused by the route itself (and by
# POST /auth/password too, after its body: tests/api/test_sessions.py).
FOR_LOGINS_ONLY = {("POST", "/api/v1/auth/logout")}


@dataclass(frozen=True)
class Credential:
    name: str
    header: str | None  # the Authorization value
    role: Role | None = None  # None: must be refused wherever a credential is needed
    kind: str = "user"


def _calls(dependant: Any) -> set[Any]:
    found = {dependant.call}
    for sub in dependant.dependencies:
        found |= _calls(sub)
    return found


def needed_role(route: APIRoute) -> Role | None:
    """The lowest role the route lets through; None for a public route."""
    calls = _calls(route.dependant)
    roles = [role for check, role in ROLE_CHECKS.items() if check in calls]
    if roles:
        return max(roles, key=lambda r: r.rank)
    return Role.viewer if deps.get_principal in calls else None


def operations(client: TestClient) -> list[tuple[str, str, Role | None]]:
    """(method, path with sample parameters, needed role) of every OpenAPI operation."""
    documented = {
        (method.upper(), path)
        for path, item in client.app.openapi()["paths"].items()
        for method in item
    }
    found = []
    for route in (r for router in ROUTERS for r in router.routes):
        if not isinstance(route, APIRoute) or not route.include_in_schema:
            continue
        for method in route.methods - {"HEAD"}:
            found.append((method, api_router.prefix + route.path_format, needed_role(route)))
    assert {(m, p) for m, p, _ in found} == documented
    return [(m, sample_path(p), role) for m, p, role in sorted(found)]


def sample_path(path: str) -> str:
    """A path with each `{parameter}` filled by a value every parameter type accepts."""
    while "{" in path:
        start, end = path.index("{"), path.index("}")
        path = path[:start] + "1" + path[end + 1 :]
    return path


def tampered(token: str) -> str:
    """`token` with another subject in its payload and the old signature."""
    payload, _, signature = token.partition(".")
    claims = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    claims["sub"], claims["uid"] = "somebody-else", claims["uid"] + 1
    forged = base64.urlsafe_b64encode(json.dumps(claims).encode()).rstrip(b"=").decode()
    return f"{forged}.{signature}"


def claims_of(token: str) -> dict[str, Any]:
    payload = token.partition(".")[0]
    return json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))


def credentials(client: TestClient) -> list[Credential]:
    admin = login(client)["Authorization"]
    claims = claims_of(admin[7:])
    key = client.app.state.secret_key
    expired = issue_token(
        key, "admin", 60, time.time() - 3600, uid=claims["uid"], sid=claims["sid"]
    )
    live = issue_token(key, "admin", 600, aud="live", uid=claims["uid"], sid=claims["sid"])
    logged_out = login(client)
    assert client.post("/api/v1/auth/logout", headers=logged_out).status_code == 204
    return [
        Credential("none", None),
        Credential("garbage", "Bearer garbage-garbage-garbage"),
        Credential("empty bearer", "Bearer "),
        Credential("basic", "Basic YWRtaW46YWRtaW4="),
        Credential("alg none", "Bearer eyJhbGciOiJub25lIn0.eyJzdWIiOiJhZG1pbiJ9."),
        Credential("expired", f"Bearer {expired}"),
        Credential("tampered", f"Bearer {tampered(admin[7:])}"),
        Credential("logged out", logged_out["Authorization"]),
        Credential("live-view cookie", f"Bearer {live}"),
        Credential("robot token", f"Bearer {create_robot(client, '9R')}"),
        Credential("revoked key", revoked_key(client)),
        *[
            Credential(role.value, user_headers(client, role.value)["Authorization"], role)
            for role in (Role.viewer, Role.operator, Role.map_editor)
        ],
        Credential("admin", admin, Role.admin),
        Credential("api key", api_key_headers(client)["Authorization"], Role.operator, "api_key"),
    ]


def revoked_key(client: TestClient) -> str:
    header = api_key_headers(client, "soon-revoked")["Authorization"]
    keys = client.get("/api/v1/api-keys", headers=login(client)).json()
    key_id = next(k["id"] for k in keys if k["name"] == "soon-revoked")
    assert client.delete(f"/api/v1/api-keys/{key_id}", headers=login(client)).status_code == 204
    return header


def expected(credential: Credential, method: str, path: str, needed: Role | None) -> str:
    """'401', '403' or 'ok' (anything else but a 5xx)."""
    if needed is None:
        return "ok"
    if credential.role is None:
        return "401"
    if not credential.role.includes(needed):
        return "403"
    if (method, path) in FOR_LOGINS_ONLY and credential.kind != "user":
        return "403"
    return "ok"


def fresh(client: TestClient, credential: Credential) -> str | None:
    """A new login of the same user for operations that end theirs."""
    if credential.kind != "user" or credential.role is None:
        return credential.header
    username = "admin" if credential.role == Role.admin else f"{credential.role.value}-user"
    password = None if credential.role == Role.admin else USER_PASSWORD
    return login(client, username, password or ADMIN_PASSWORD)["Authorization"]


def test_every_operation_with_every_credential(client) -> None:
    ops = operations(client)
    assert len(ops) >= 45
    wrong: list[str] = []
    for credential in credentials(client):
        for method, path, needed in ops:
            header = credential.header
            if (method, path) in ENDS_ITS_LOGIN:
                header = fresh(client, credential)
            answer = client.request(
                method, path, headers={"Authorization": header} if header else {}
            )
            want, got = expected(credential, method, path, needed), answer.status_code
            ok = {"401": got == 401, "403": got == 403}.get(want, got not in (401, 403))
            if not ok or got >= 500:
                wrong.append(f"{credential.name}: {method} {path} -> {got} (expected {want})")
    assert wrong == []


def socket_outcome(client: TestClient, url: str, header: str | None) -> str:
    """'open' if the server sent a frame, else the close code."""
    headers = {"Authorization": header} if header else {}
    try:
        with client.websocket_connect(url, headers=headers) as ws:
            if "robots" in url:
                ws.send_text(json.dumps({"type": "hello", "seq": 1, "robot_id": "9R"}))
            ws.receive_text()
            return "open"
    except WebSocketDisconnect as exc:
        return str(exc.code)


def test_every_websocket_with_every_credential(client) -> None:
    wrong = []
    for credential in credentials(client):
        is_robot = credential.name == "robot token"
        for url, opens in (
            ("/api/v1/events", credential.role is not None),
            ("/api/v1/robots/ws", is_robot),
        ):
            got = socket_outcome(client, url, credential.header)
            if got != ("open" if opens else "4401"):
                wrong.append(f"{credential.name}: {url} -> {got}")
    assert wrong == []
