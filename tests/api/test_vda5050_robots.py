"""Registering VDA 5050 vehicles as robots (kind vda5050), and the master control's routes."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.main import create_app
from tests.factories import login

VEHICLE = {"manufacturer": "Acme", "serial_number": "AGV-7"}


def register(client: TestClient, robot_id: str, vda5050: dict) -> object:
    body = {"id": robot_id, "charger": "ch_2b", "vda5050": vda5050}
    return client.post("/api/v1/robots", json=body, headers=login(client))


def test_a_vehicle_is_one_robot_of_kind_vda5050_and_stays_one_after_a_restart(
    client: TestClient, server_settings
) -> None:
    response = register(client, "V7", VEHICLE)
    assert response.status_code == 201, response.text
    robot = response.json()["robot"]
    assert robot["kind"] == "vda5050"
    assert robot["vda5050"] == {**VEHICLE, "interface_name": "uagv"}  # the server's default
    assert robot["factsheet"] is None
    labfleet = client.post("/api/v1/robots", json={"id": "1A"}, headers=login(client)).json()
    assert (labfleet["robot"]["kind"], labfleet["robot"]["vda5050"]) == ("labfleet", None)

    # One vehicle, one robot: the same robot again is a new token, another robot a conflict.
    assert register(client, "V7", VEHICLE).status_code == 201
    taken = register(client, "V8", VEHICLE)
    assert taken.status_code == 409 and "V7" in taken.json()["detail"]
    assert register(client, "V8", {**VEHICLE, "interface_name": "uagv2"}).status_code == 201

    # Topic levels: no MQTT wildcards or separators; unknown fields named.
    for serial in ("a/b", "+", "#", "", "x" * 65):
        response = register(client, "V9", {**VEHICLE, "serial_number": serial})
        assert response.status_code == 422 and "serial_number" in response.text, serial
    response = register(client, "V9", {**VEHICLE, "colour": "red"})
    assert response.status_code == 422 and "colour" in response.text

    # Without a broker the master control is off, and says so.
    status = client.get("/api/v1/vda5050", headers=login(client))
    assert status.status_code == 200 and status.json()["enabled"] is False
    pause = client.post(
        "/api/v1/vda5050/vehicles/V7/pause", json={"paused": True}, headers=login(client)
    )
    assert pause.status_code == 409 and "master control is off" in pause.json()["detail"]

    client.__exit__(None, None, None)  # the server stops; a new one loads the fleet
    with TestClient(create_app(server_settings)) as again:
        robot = again.get("/api/v1/robots/V7", headers=login(again)).json()
        assert robot["kind"] == "vda5050" and robot["vda5050"]["serial_number"] == "AGV-7"
