"""The viser live view: scene namespace, live robot poses, same-origin proxy under /live/."""

from __future__ import annotations

import viser
from fastapi.testclient import TestClient

from backend.main import create_app
from tests.factories import FakeRobot, create_robot, eventually


def test_live_view_scene_and_proxy(server_settings) -> None:
    server_settings.live_view_enabled = True
    server_settings.live_view_port = 0
    with TestClient(create_app(server_settings)) as client:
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

        page = client.get("/live/")
        assert page.status_code == 200 and "Viser" in page.text
        assert client.get("/live", follow_redirects=False).status_code in (302, 307)
        protocol = f"viser-v{viser.__version__}"
        with client.websocket_connect("/live", subprotocols=[protocol]) as ws:
            assert ws.accepted_subprotocol == protocol
            assert ws.receive_bytes()  # scene state arrives from viser through the proxy
        robot.close()
