"""No secret in a URL, a log line, a command line or a file other users can read."""

from __future__ import annotations

import logging
import stat
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from backend.logs import RedactSecrets, redact
from backend.main import create_app
from tests.factories import api_key_headers, login

pytestmark = pytest.mark.timeout(60)


def ticket(client: TestClient, headers: dict[str, str]) -> str:
    answer = client.post("/api/v1/auth/ws-ticket", headers=headers)
    assert answer.status_code == 200, answer.text
    assert answer.json()["expires_in"] <= 60
    return answer.json()["ticket"]


def refused(client: TestClient, url: str, **kwargs: object) -> int:
    """The close code of a websocket the server closes before sending anything."""
    with client.websocket_connect(url, **kwargs) as ws, pytest.raises(WebSocketDisconnect) as exc:
        ws.receive_text()
    return exc.value.code


def test_a_ticket_opens_the_events_stream_once(client) -> None:
    once = ticket(client, login(client))
    with client.websocket_connect(f"/api/v1/events?ticket={once}") as events:
        assert events.receive_json()["type"] == "snapshot"
    assert refused(client, f"/api/v1/events?ticket={once}") == 4401


def test_a_late_ticket_is_refused(client) -> None:
    tickets = client.app.state.tickets
    late = ticket(client, login(client))
    tickets.clock = lambda: 1e12  # long after
    assert refused(client, f"/api/v1/events?ticket={late}") == 4401


def test_a_ticket_of_a_key_revoked_before_use_is_refused(client) -> None:
    key = api_key_headers(client)
    early = ticket(client, key)
    key_id = client.get("/api/v1/api-keys", headers=login(client)).json()[0]["id"]
    assert client.delete(f"/api/v1/api-keys/{key_id}", headers=login(client)).is_success
    assert refused(client, f"/api/v1/events?ticket={early}") == 4401


def test_tickets_need_a_credential(client) -> None:
    assert client.post("/api/v1/auth/ws-ticket").status_code == 401
    assert refused(client, "/api/v1/events?ticket=lft_made-up-ticket-000000") == 4401


def test_a_bearer_token_in_the_events_url_is_not_accepted(client) -> None:
    token = login(client)["Authorization"].split()[1]
    assert refused(client, f"/api/v1/events?token={token}") == 4401
    # Programs (LIMS) put it in the header instead.
    with client.websocket_connect("/api/v1/events", headers=login(client)) as events:
        assert events.receive_json()["type"] == "snapshot"


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_the_server_keeps_its_files_private(server_settings, tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir(mode=0o755)
    (data / "server.log").write_text("an old, world-readable log\n")
    (data / "server.log").chmod(0o644)
    settings = server_settings.model_copy(
        update={"data_dir": data, "secret_key": None, "database_url": f"sqlite:///{data}/lf.db"}
    )
    with TestClient(create_app(settings)) as client:
        login(client)
        assert mode(data) == 0o700
        files = sorted(p.name for p in data.iterdir())
        assert {"lf.db", "secret_key", "server.log"} <= set(files)
        assert {p.name: mode(p) for p in data.iterdir()} == dict.fromkeys(files, 0o600)


def test_a_backup_is_private(client, server_settings, tmp_path: Path) -> None:
    from backend.db.backup import backup

    if not server_settings.database_url.startswith("sqlite"):
        pytest.skip("labfleet db backup is for SQLite")
    done = backup(server_settings.database_url, tmp_path / "copy.db")
    assert mode(done.path) == 0o600


@pytest.mark.parametrize(
    "line",
    [
        'GET /api/v1/events?ticket=lft_Abc123secret456789 HTTP/1.1" 101',
        "GET /api/v1/robots/ws?token=lfr_1A_s3cr3tS3cr3tS3cr3t HTTP/1.1",
        "POST /x?api_key=lf_abcdefghijklmnop&key=zzz HTTP/1.1",
        "refresh with lfs_someSessionId_someSecretPart0123 failed",
        "Authorization: Bearer eyJzdWIiOiJhZG1pbiIsImV4cCI6MX0.c2lnbmF0dXJlc2lnbmF0dXJlMTI",
    ],
)
def test_log_lines_lose_their_secrets(line: str) -> None:
    secrets = ["Abc123secret456789", "s3cr3tS3cr3tS3cr3t", "abcdefghijklmnop", "zzz"]
    secrets += ["someSecretPart0123", "c2lnbmF0dXJlc2lnbmF0dXJlMTI"]
    redacted = redact(line)
    assert "***" in redacted
    assert not [s for s in secrets if s in redacted], redacted
    record = logging.LogRecord("uvicorn.access", logging.INFO, "", 0, "%s", (line,), None)
    RedactSecrets().filter(record)
    assert record.getMessage() == redacted


def test_the_agent_reads_its_token_from_a_file_or_the_environment(tmp_path, monkeypatch) -> None:
    from robot_agent.settings import AgentSettings, read_token

    token_file = tmp_path / "token"
    token_file.write_text("lfr_1A_from-a-file\n")
    assert read_token(AgentSettings(token_file=token_file)) == "lfr_1A_from-a-file"
    monkeypatch.setenv("LABFLEET_AGENT_TOKEN_FILE", str(token_file))
    assert read_token(AgentSettings()) == "lfr_1A_from-a-file"
    monkeypatch.setenv("LABFLEET_AGENT_TOKEN", "lfr_1A_from-the-environment")
    assert read_token(AgentSettings()) == "lfr_1A_from-the-environment"
    monkeypatch.delenv("LABFLEET_AGENT_TOKEN")
    monkeypatch.delenv("LABFLEET_AGENT_TOKEN_FILE")
    with pytest.raises(ValueError, match="LABFLEET_AGENT_TOKEN or pass --token-file"):
        read_token(AgentSettings())


def test_the_stack_gives_agents_their_token_outside_the_command_line(tmp_path) -> None:
    from labfleet_cli.stack import SimRobot, Stack

    stack = Stack(tmp_path / "run")
    stack.sim_robots["1A"] = SimRobot("1A", 1, "ch_2a")
    stack.robot_tokens["1A"] = "lfr_1A_the-token-itself"
    spawned: dict[str, object] = {}
    stack._spawn = lambda name, args, env=None, stdout_pipe=False: spawned.update(  # type: ignore[method-assign]
        args=args, env=env
    )
    stack.start_agent("1A")
    assert "lfr_1A_the-token-itself" not in " ".join(spawned["args"])  # type: ignore[arg-type]
    assert spawned["env"]["LABFLEET_AGENT_TOKEN"] == "lfr_1A_the-token-itself"  # type: ignore[index]
    assert mode(tmp_path / "run") == 0o700
