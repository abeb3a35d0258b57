"""The viser live view: scene namespace, live robot poses, same-origin proxy under /live/,
behind the web app's login, and websockets refusing other sites' pages (Origin)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import viser
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from backend.main import create_app
from tests.factories import FakeRobot, api_key_headers, create_robot, eventually, login

pytestmark = pytest.mark.timeout(90)
PROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture
def live_client(server_settings) -> Iterator[TestClient]:
    server_settings.live_view_enabled = True
    server_settings.live_view_port = 0
    with TestClient(create_app(server_settings)) as client:
        yield client


def open_view(client: TestClient, headers: dict[str, str]) -> str:
    """What the web app's Live page does: a ticket, traded for the view's cookie."""
    ticket = client.post("/api/v1/auth/ws-ticket", headers=headers).json()["ticket"]
    answer = client.get(f"/live/?ticket={ticket}", follow_redirects=False)
    assert answer.status_code == 303 and answer.headers["location"] == "/live/"
    set_cookie = answer.headers["set-cookie"]
    assert "HttpOnly" in set_cookie and "SameSite=strict" in set_cookie
    assert "Path=/live" in set_cookie
    return answer.cookies["labfleet_live"]


def closed_with(client: TestClient, url: str, **kwargs: object) -> int:
    # Refused at the door (connect raises) or closed after accepting (a receive raises).
    with (
        pytest.raises(WebSocketDisconnect) as closed,
        client.websocket_connect(url, **kwargs) as ws,
    ):
        for _ in range(1000):
            ws.receive_bytes() if url == "/live" else ws.receive_text()
    return closed.value.code


def test_live_view_scene_and_proxy(live_client) -> None:
    client = live_client
    live_view = client.app.state.live_view
    nodes = live_view.server.scene._handle_from_node_name
    assert "/floors/2/landmarks/2101" in nodes
    assert any(name.startswith("/floors/3/stations/") for name in nodes)
    assert any(name.startswith("/floors/2/paths/") for name in nodes)

    robot = FakeRobot(client, "1A", create_robot(client, "1A"))
    robot.connect()
    robot.state("idle", battery=66, x=12.5, y=5.0)
    eventually(lambda: "/robots/1A/label" in nodes)
    eventually(lambda: tuple(nodes["/robots/1A"].position)[:2] == (12.5, 5.0))
    assert "66 %" in nodes["/robots/1A/label"].text

    open_view(client, login(client))
    page = client.get("/live/")
    assert page.status_code == 200 and "Viser" in page.text
    assert client.get("/live", follow_redirects=False).status_code in (302, 307)
    with client.websocket_connect("/live", subprotocols=[PROTOCOL]) as ws:
        assert ws.accepted_subprotocol == PROTOCOL
        assert ws.receive_bytes()  # scene state arrives from viser through the proxy
    robot.close()


def test_the_live_view_needs_a_login(live_client) -> None:
    client = live_client
    assert client.get("/live/").status_code == 401
    assert client.get("/live/index.html").status_code == 401
    assert closed_with(client, "/live", subprotocols=[PROTOCOL]) == 4401
    client.cookies.set("labfleet_live", "forged.cookie", path="/live")
    assert client.get("/live/").status_code == 401
    # The app's bearer token is not the view's cookie (nor the other way round).
    client.cookies.set("labfleet_live", login(client)["Authorization"][7:], path="/live")
    assert client.get("/live/").status_code == 401
    client.cookies.clear()
    cookie = open_view(client, login(client))
    bearer = {"Authorization": f"Bearer {cookie}"}
    assert client.get("/api/v1/auth/me", headers=bearer).status_code == 401
    # A ticket works once; an API key's ticket opens no view (it is for people).
    client.cookies.clear()
    lims = client.post("/api/v1/auth/ws-ticket", headers=api_key_headers(client)).json()
    assert client.get(f"/live/?ticket={lims['ticket']}").status_code == 401


def test_logout_closes_the_live_view(live_client) -> None:
    client = live_client
    headers = login(client)
    open_view(client, headers)
    with client.websocket_connect("/live", subprotocols=[PROTOCOL]) as ws:
        assert ws.receive_bytes()
        assert client.post("/api/v1/auth/logout", headers=headers).status_code == 204
        with pytest.raises(WebSocketDisconnect) as closed:
            for _ in range(10_000):
                ws.receive_bytes()
        assert closed.value.code == 4401
    assert client.get("/live/").status_code == 401


def test_websockets_refuse_pages_of_other_sites(live_client) -> None:
    client = live_client
    headers = login(client)
    open_view(client, headers)
    evil = {"origin": "https://evil.example"}
    assert closed_with(client, "/live", subprotocols=[PROTOCOL], headers=evil) == 4403
    assert closed_with(client, "/api/v1/events", headers={**headers, **evil}) == 4403
    token = create_robot(client, "1A")
    robot = {"Authorization": f"Bearer {token}", **evil}
    assert closed_with(client, "/api/v1/robots/ws", headers=robot) == 4403
    # The server's own pages (Origin = the host asked) are welcome.
    own = {"origin": "http://testserver"}
    with client.websocket_connect("/api/v1/events", headers={**headers, **own}) as events:
        assert events.receive_json()["type"] == "snapshot"
    with client.websocket_connect("/live", subprotocols=[PROTOCOL], headers=own) as ws:
        assert ws.receive_bytes()


def _in_view(position, look_at, point, fov_deg: float) -> bool:
    """Whether `point` is inside the camera's view cone (half-angle fov/2)."""
    import numpy as np

    axis = np.subtract(look_at, position)
    ray = np.subtract(point, position)
    cos = float(np.dot(axis, ray) / (np.linalg.norm(axis) * np.linalg.norm(ray)))
    return cos >= np.cos(np.radians(fov_deg / 2))


@pytest.mark.parametrize("floor", [None, 2, 3])
def test_the_view_opens_framing_the_floor_or_the_building(floor) -> None:
    # It opened on an empty patch: the building appeared only after zooming out four steps.
    from backend.live_view import VIEW_FOV_DEG, framing
    from maps.io import load_building
    from tests.conftest import SAMPLE_MAP

    building = load_building(SAMPLE_MAP)
    position, look_at = framing(building, floor)
    shown = [f for f in building.floors if floor is None or f.number == floor]
    points = [
        (f.reference.x + p.x, f.reference.y + p.y, f.elevation)
        for f in shown
        for p in [*f.nodes, *f.landmarks]
    ]
    assert points and all(_in_view(position, look_at, p, VIEW_FOV_DEG) for p in points)
    # From above and at an angle, so stacked floors (and their labels) come apart.
    assert position[2] > look_at[2] and position[1] < look_at[1]
    others = [f for f in building.floors if f not in shown]
    if others:  # a floor is framed closer than the whole building
        whole, centre = framing(building)
        assert sum((a - b) ** 2 for a, b in zip(position, look_at, strict=True)) < sum(
            (a - b) ** 2 for a, b in zip(whole, centre, strict=True)
        )
