"""The SiLA 2 server (`labfleet sila`) driven by the `sila2` package's own client.

One running stack for the module: the real server, two simulated robots with their
agents, and the SiLA server in front of it as a process with its own API key; the client
is the dynamic `SilaClient` a lab scheduler would use (it knows the feature only from the
server's Feature Definition).
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import sqlite3
import subprocess
import time
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from sila2.client import SilaClient
from sila2.framework import (
    CommandExecutionStatus,
    DefinedExecutionError,
    SilaConnectionError,
    ValidationError,
)

from labfleet_cli.main import main
from labfleet_cli.stack import LABFLEET, SILA_KEY_NAME, Stack, free_ports
from maps.index import BuildingIndex
from tests.databases import sqlite_url
from tests.integration.conftest import robots_ready

pytestmark = pytest.mark.integration
ROBOTS = ["1A", "2B"]
ERRORS = "org.labfleet/transport/TransportService/v1/DefinedExecutionError/"


@pytest.fixture(scope="module")
def sila_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    run_dir = tmp_path_factory.mktemp("sila") / "run"
    env = {"LABFLEET_SILA_POLL_INTERVAL_S": "0.25"}  # to see more of each job's phases
    with Stack(run_dir, database_url=sqlite_url(run_dir), env=env) as stack:
        stack.start_fleet(ROBOTS, speed=25, batteries=[95, 85])
        stack.start_sila()
        stack.wait_for(lambda: robots_ready(stack, ROBOTS), timeout=90)
        yield stack


@pytest.fixture
def client(sila_stack: Stack) -> Iterator[Any]:
    with SilaClient("127.0.0.1", sila_stack.sila_port, insecure=True) as sila:
        yield sila


def wait_done(instance: Any, timeout: float) -> None:
    """Poll the execution's status (the client follows it by a subscription)."""
    deadline = time.monotonic() + timeout
    while not instance.done:
        assert time.monotonic() < deadline, f"still {instance.status} after {timeout} s"
        time.sleep(0.2)


def defined_error(instance: Any) -> DefinedExecutionError:
    with pytest.raises(DefinedExecutionError) as raised:
        instance.get_responses()
    return raised.value


def test_the_stations_property_lists_the_maps_stations(
    client: Any, sila_stack: Stack, building_index: BuildingIndex
) -> None:
    stations = client.TransportService.Stations.get()
    by_id = {s.Id: s for s in stations}
    expected = {
        station.id: (station.name, floor.number, station.kind)
        for floor in building_index.building.floors
        for station in floor.stations
    }
    assert {i: (s.Name, s.Floor, s.Kind) for i, s in by_id.items()} == expected
    assert "st_sample_prep" in by_id and "st_plate_reader" in by_id


def test_the_robots_property_shows_the_fleet(client: Any) -> None:
    with client.TransportService.Robots.subscribe() as updates:
        robots = next(updates)  # the current list first
    assert sorted(r.Id for r in robots) == ROBOTS
    assert all(r.Connected and r.Status in ("idle", "charging") for r in robots)
    assert all(r.Floor and r.Batteries for r in robots)
    assert {r.Id: round(r.Batteries[0].Percent) for r in robots}["1A"] >= 90


def test_an_unknown_station_is_a_defined_execution_error(client: Any, sila_stack: Stack) -> None:
    instance = client.TransportService.Transport("st_nowhere", "st_centrifuge", 5, "SILA-BAD")
    wait_done(instance, timeout=30)
    assert instance.status == CommandExecutionStatus.finishedWithError
    error = defined_error(instance)
    assert error.fully_qualified_identifier == ERRORS + "UnknownStation"
    assert "source" in error.message and "st_nowhere" in error.message
    assert sila_stack.api("GET", "/jobs?external_ref=SILA-BAD") == []  # nothing queued


def test_parameters_outside_the_feature_are_refused_before_the_fleet(
    client: Any, sila_stack: Stack
) -> None:
    for source, priority, ref in (("st_sample_prep", 11, "SILA-V"), ("", 5, "SILA-V")):
        with pytest.raises(ValidationError):
            client.TransportService.Transport(source, "st_centrifuge", priority, ref)
    assert sila_stack.api("GET", "/jobs?external_ref=SILA-V") == []


def test_a_refused_transport_says_why(client: Any) -> None:
    instance = client.TransportService.Transport("st_sample_prep", "st_sample_prep", 5, "")
    wait_done(instance, timeout=30)
    error = defined_error(instance)
    assert error.fully_qualified_identifier == ERRORS + "TransportRefused"
    assert "destination must differ from source" in error.message


def test_a_transport_is_observed_until_delivered(client: Any, sila_stack: Stack) -> None:
    """Across floors: up the elevator from floor 2 to floor 3."""
    instance = client.TransportService.Transport(
        "st_sample_prep", "st_plate_reader", 7, "SILA-ORDER-1"
    )
    seen: list[Any] = []
    fleet: list[Any] = []  # the Robots property's updates meanwhile
    with (
        instance.subscribe_to_intermediate_responses() as updates,
        client.TransportService.Robots.subscribe() as robots,
    ):
        updates.add_callback(seen.append)
        robots.add_callback(fleet.append)
        wait_done(instance, timeout=240)
    result = instance.get_responses()
    assert instance.status == CommandExecutionStatus.finishedSuccessfully
    assert len(fleet) >= 2, "Robots sent the list, then its changes"
    assert any(r.CurrentJob == [result.JobId] for update in fleet for r in update)

    job = sila_stack.api("GET", f"/jobs/{result.JobId}")
    assert job["external_ref"] == "SILA-ORDER-1" and job["priority"] == 7
    assert job["created_by"] == f"api-key:{SILA_KEY_NAME}"  # the SiLA server's own key
    with sqlite3.connect(sila_stack.run_dir / "labfleet.db") as db:  # a retry finds this job
        (key,) = db.execute("SELECT idempotency_key FROM jobs WHERE id = ?", (result.JobId,))
    assert key == (f"sila-{instance.execution_uuid}",)
    assert result.DeliveredStation == "st_plate_reader" == job["delivered_station"]
    delivered = datetime.fromisoformat(job["delivered_at"])
    assert abs((result.DeliveredAt - delivered).total_seconds()) < 0.001  # SiLA: milliseconds

    assert seen, "no intermediate response"
    assert {r.JobId for r in seen} == {result.JobId}
    statuses = [r.Status for r in seen]
    assert statuses[-1] == "running" and set(statuses) <= {"queued", "assigned", "running"}
    assert seen[-1].RobotId == job["robot_id"]
    assert all(a != b for a, b in itertools.pairwise(seen)), "a response only on a change"
    if "eta_delivery" in job:  # a server that estimates (issue 20 item 3): passed on
        assert any(r.EstimatedDelivery for r in seen), "no estimated delivery was sent"
        assert not seen[-1].EstimatedPickup, "the pickup is a fact by now, not an estimate"
    # Polled (0.25 s here), so not every phase is seen; the ride is (seconds long), the
    # pickup is seen before it, and the result comes before the robot drives home.
    phases = [r.Phase for r in seen]
    assert "elevator_ride" in phases and "to_charger" not in phases
    picked = next(k for k, r in enumerate(seen) if r.PickedUpAt)
    assert picked <= phases.index("elevator_ride")
    picked_up_at = datetime.fromisoformat(job["picked_up_at"])
    assert abs((seen[picked].PickedUpAt[0] - picked_up_at).total_seconds()) < 0.001


def test_a_cancelled_transport_ends_with_job_cancelled(client: Any, sila_stack: Stack) -> None:
    instance = client.TransportService.Transport("st_liquid_handler", "st_storage", 5, "SILA-C")
    with instance.subscribe_to_intermediate_responses() as updates:
        job_id = next(updates).JobId
    client.TransportService.CancelTransport(job_id)
    wait_done(instance, timeout=120)
    error = defined_error(instance)
    assert error.fully_qualified_identifier == ERRORS + "JobCancelled"
    assert str(job_id) in error.message
    assert sila_stack.api("GET", f"/jobs/{job_id}")["status"] == "cancelled"

    with pytest.raises(DefinedExecutionError) as ended:
        client.TransportService.CancelTransport(job_id)
    assert ended.value.fully_qualified_identifier == ERRORS + "JobEnded"
    with pytest.raises(DefinedExecutionError) as unknown:
        client.TransportService.CancelTransport(999999)
    assert unknown.value.fully_qualified_identifier == ERRORS + "UnknownJob"


def test_a_job_that_fails_ends_the_transport_with_job_failed(
    client: Any, sila_stack: Stack
) -> None:
    instance = client.TransportService.Transport("st_incubator", "st_sealer", 5, "SILA-F")
    with instance.subscribe_to_intermediate_responses() as updates:
        running = next(r for r in updates if r.Phase == "to_source")
    # The robot's agent restarts without the job: the server fails it as `lost`.
    sila_stack.kill(f"agent-{running.RobotId}", signal.SIGKILL)
    sila_stack.start_agent(running.RobotId)
    wait_done(instance, timeout=120)
    error = defined_error(instance)
    assert error.fully_qualified_identifier == ERRORS + "JobFailed"
    assert f"job {running.JobId} failed: lost" in error.message


def test_a_transport_goes_on_across_a_restart_of_the_labfleet_server(
    client: Any, sila_stack: Stack
) -> None:
    sila_stack.wait_for(lambda: robots_ready(sila_stack, ROBOTS), timeout=120)
    instance = client.TransportService.Transport("st_centrifuge", "st_storage", 5, "SILA-R")
    with instance.subscribe_to_intermediate_responses() as updates:
        first = next(updates)
    sila_stack.kill("server")  # SIGTERM; the SiLA server's calls wait for it (patience)
    sila_stack.start_server()
    wait_done(instance, timeout=240)
    result = instance.get_responses()
    assert result.JobId == first.JobId and result.DeliveredStation == "st_storage"
    assert [j["id"] for j in sila_stack.api("GET", "/jobs?external_ref=SILA-R")] == [first.JobId]


def test_tls_by_default_and_an_unreachable_fleet_is_a_defined_error(tmp_path: Path) -> None:
    """No LabFleet server behind it: the SiLA server still serves (TLS, its self-signed
    certificate written for the clients), and every call that needs the fleet ends with
    FleetUnreachable once its patience is over."""
    rrc_port, sila_port = free_ports(2)
    cert = tmp_path / "sila-cert.pem"
    env = {
        **os.environ,
        "LABFLEET_SILA_API_KEY": "lf_not_checked_here",
        "LABFLEET_SILA_PATIENCE_S": "1",
        "LABFLEET_SILA_GENERATED_CERT_FILE": str(cert),
    }
    command = [*LABFLEET, "sila", "--rrc", f"http://127.0.0.1:{rrc_port}"]
    command += ["--port", str(sila_port)]
    with subprocess.Popen(command, env=env, cwd=tmp_path, stderr=subprocess.PIPE) as process:
        try:
            deadline = time.monotonic() + 60
            while not cert.exists():
                assert process.poll() is None, process.stderr.read() if process.stderr else ""
                assert time.monotonic() < deadline, "no certificate written"
                time.sleep(0.2)
            with pytest.raises(SilaConnectionError):  # plain gRPC is not served
                SilaClient("127.0.0.1", sila_port, insecure=True)
            with SilaClient("127.0.0.1", sila_port, root_certs=cert.read_bytes()) as sila:
                assert sila.SiLAService.ServerName.get() == "LabFleet"
                with pytest.raises(DefinedExecutionError) as unreachable:
                    sila.TransportService.Stations.get()
                assert unreachable.value.fully_qualified_identifier == ERRORS + "FleetUnreachable"
                assert f"127.0.0.1:{rrc_port}" in unreachable.value.message
                instance = sila.TransportService.Transport("st_a", "st_b", 5, "")
                wait_done(instance, timeout=30)
                error = defined_error(instance)
                assert error.fully_qualified_identifier == ERRORS + "FleetUnreachable"
        finally:
            process.send_signal(signal.SIGTERM)
            assert process.wait(30) == 0


def test_the_sila_server_needs_an_api_key(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("LABFLEET_SILA_API_KEY", raising=False)
    monkeypatch.delenv("LABFLEET_SILA_API_KEY_FILE", raising=False)
    assert main(["sila", "--insecure"]) == 2
    problem = capsys.readouterr().err
    assert "no API key" in problem and "LABFLEET_SILA_API_KEY" in problem
    assert main(["sila", "--api-key-file", "/nonexistent/key"]) == 2
    assert "cannot read the API key file /nonexistent/key" in capsys.readouterr().err


def test_a_port_in_use_is_said(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("LABFLEET_SILA_API_KEY", "lf_not_used")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["sila", "--insecure", "--port", str(port)]) == 1
    assert f"cannot serve on 127.0.0.1:{port}" in capsys.readouterr().err
