"""After a demo-like run no token, key, ticket or password is in a log, the data folder,
or a command line, and every file the system wrote is its user's alone.

The whole system runs as processes (server with its access log on, simulator, an agent);
a login, a refresh, an API key submitting jobs, the events stream and the live view opened
the way the web app opens them, a logout; then every byte under the data folder (logs,
database and its journal, secret key) is searched for every secret used.
"""

from __future__ import annotations

import http.client
import json
import stat
from pathlib import Path

from websockets.sync.client import connect

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready

PASSWORD = "violet-harbour-passphrase"


def test_no_secret_is_left_in_logs_files_or_command_lines(stack: Stack) -> None:
    stack.env["LABFLEET_ACCESS_LOG"] = "true"  # every URL logged: the worst case
    stack.start_fleet(["1A"], speed=25)
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    used = [stack.admin_password, PASSWORD, stack.admin_token(), *stack.robot_tokens.values()]

    stack.api("POST", "/users", {"username": "lena", "password": PASSWORD, "role": "operator"})
    tokens = stack.api(
        "POST", "/auth/token", {"username": "lena", "password": PASSWORD}, auth=False
    )
    renewed = stack.api(
        "POST", "/auth/refresh", {"refresh_token": tokens["refresh_token"]}, auth=False
    )
    lena = renewed["access_token"]
    used += [tokens["access_token"], tokens["refresh_token"], lena, renewed["refresh_token"]]
    key = stack.api("POST", "/api-keys", {"name": "lims"})["key"]
    used.append(key)

    ticket = stack.api("POST", "/auth/ws-ticket", token=lena)["ticket"]
    used.append(ticket)
    with connect(f"ws://127.0.0.1:{stack.port}/api/v1/events?ticket={ticket}") as events:
        assert json.loads(events.recv(timeout=10))["type"] == "snapshot"
    used.append(open_live_view(stack, lena, used))

    trips = [("st_sample_prep", "st_centrifuge"), ("st_centrifuge", "st_sample_prep")]
    jobs = [
        stack.api("POST", "/jobs", {"source": a, "destination": b}, token=key)["id"]
        for a, b in trips
    ]
    for job_id in jobs:
        done = stack.wait_for(lambda job_id=job_id: job_done(stack, job_id), timeout=180)
        assert done["status"] == "completed", done
    stack.api("POST", "/auth/logout", token=lena)

    command_lines = {
        name: Path(f"/proc/{proc.pid}/cmdline").read_bytes()
        for name, proc in stack.processes.items()
    }
    stack.stop_all()  # logs complete, the database's journal checkpointed

    found = [
        f"{name}'s command line has {secret[:8]}..."
        for name, line in command_lines.items()
        for secret in used
        if secret.encode() in line
    ]
    files = [p for p in stack.run_dir.rglob("*") if p.is_file()]
    assert {"server.log", "agent-1A.log", "secret_key"} <= {p.name for p in files}
    for path in files:
        data = path.read_bytes()
        found += [f"{path.name} has {s[:8]}..." for s in used if s.encode() in data]
    assert found == []
    assert stat.S_IMODE(stack.run_dir.stat().st_mode) == 0o700
    modes = {p.name: oct(stat.S_IMODE(p.stat().st_mode)) for p in files}
    assert modes == dict.fromkeys(modes, "0o600")
    log = (stack.run_dir / "server.log").read_text()
    assert "/api/v1/events?ticket=***" in log  # the access log was on, and redacted


def open_live_view(stack: Stack, token: str, used: list[str]) -> str:
    """What the Live page does: a ticket traded for the view's cookie; the cookie."""
    ticket = stack.api("POST", "/auth/ws-ticket", token=token)["ticket"]
    used.append(ticket)
    connection = http.client.HTTPConnection("127.0.0.1", stack.port, timeout=30)
    connection.request("GET", f"/live/?ticket={ticket}")
    answer = connection.getresponse()
    assert answer.status == 303, answer.read()
    answer.read()
    cookie = answer.getheader("set-cookie", "").split(";")[0]
    connection.request("GET", "/live/", headers={"Cookie": cookie})
    page = connection.getresponse()
    assert page.status == 200 and "Viser" in page.read().decode()
    connection.close()
    return cookie.partition("=")[2]
