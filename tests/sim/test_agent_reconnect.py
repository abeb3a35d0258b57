"""The agent's side of a reconnect: what its Hello lists and what it resends, and which
server it goes to when there are several (failover)."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator

import pytest
from pydantic import ValidationError
from websockets.asyncio.server import ServerConnection, serve

from labfleet_cli.main import main
from labfleet_cli.stack import free_ports
from robot_agent import protocol as p
from robot_agent.agent import RobotAgent
from robot_agent.settings import AgentSettings
from tests.sim.conftest import small_building
from tests.sim.fake_rrc import fake_rrc


class RecordingSocket:
    """A websocket that records what is sent and closes at once."""

    def __init__(self) -> None:
        self.sent: list[dict] = []

    async def send(self, raw: str) -> None:
        self.sent.append(json.loads(raw))

    def __aiter__(self) -> RecordingSocket:
        return self

    async def __anext__(self) -> str:
        raise StopAsyncIteration


def test_a_job_that_ended_while_the_rrc_was_down_is_listed_until_acknowledged() -> None:
    agent = RobotAgent(AgentSettings(robot_id="1A"))
    finished = p.JobEvent(seq=41, job_id=7, event_seq=9, kind="finished", phase="to_charger")
    agent.outbox[finished.seq] = finished
    agent.seq = 41
    socket = RecordingSocket()
    asyncio.run(agent._session(socket))  # type: ignore[arg-type]
    hello, resent = socket.sent
    assert hello["type"] == "hello" and hello["active_jobs"] == [7]
    assert (resent["job_id"], resent["kind"]) == (7, "finished")
    agent.outbox.clear()  # the RRC acknowledged the event: nothing left to report
    assert agent.open_jobs() == []


def test_an_event_the_rrc_refuses_for_an_unknown_job_is_not_resent() -> None:
    agent = RobotAgent(AgentSettings(robot_id="1A"))
    stale = p.JobEvent(seq=5, job_id=3, event_seq=2, kind="finished", phase="to_charger")
    kept = p.JobEvent(seq=6, job_id=4, event_seq=1, kind="accepted")
    agent.outbox = {stale.seq: stale, kept.seq: kept}
    refusal = p.ErrorReply(seq=1, code="unknown_job", message="job 3 is not assigned", ref_seq=5)
    asyncio.run(agent._on_error(refusal))
    assert list(agent.outbox) == [6]
    assert agent.open_jobs() == [4]


# ------------------------------------------------------------------ several servers (failover)


def test_server_urls_are_a_comma_separated_list_and_one_url_still_works() -> None:
    assert AgentSettings().server_urls == ["ws://127.0.0.1:8000/api/v1/robots/ws"]
    both = AgentSettings(server_url="ws://a:8000/api/v1/robots/ws, wss://b/api/v1/robots/ws")
    assert both.server_urls == ["ws://a:8000/api/v1/robots/ws", "wss://b/api/v1/robots/ws"]
    with pytest.raises(ValidationError, match="ws:// or wss://"):
        AgentSettings(server_url="ws://a/api/v1/robots/ws,")


def test_agent_cli_takes_repeated_and_comma_separated_servers(monkeypatch) -> None:
    ran: list[AgentSettings] = []
    monkeypatch.setattr("robot_agent.agent.run_agent", ran.append)
    main(["agent", "--token", "t", "--server", "ws://a/ws,ws://b/ws", "--server", "ws://c/ws"])
    assert ran[0].server_urls == ["ws://a/ws", "ws://b/ws", "ws://c/ws"]
    with pytest.raises(SystemExit, match="server_url"):
        main(["agent", "--token", "t", "--server", "http://a/ws"])


@contextlib.asynccontextmanager
async def standby_server() -> AsyncIterator[tuple[str, list[int]]]:
    """A server that closes every websocket with 1013, as a standby RRC does; its URL and
    the robots it turned away."""
    turned_away: list[int] = []

    async def handle(ws: ServerConnection) -> None:
        turned_away.append(1)
        await ws.close(1013, "standby")

    async with serve(handle, "127.0.0.1", 0) as server:
        port = next(iter(server.sockets)).getsockname()[1]
        yield f"ws://127.0.0.1:{port}/api/v1/robots/ws", turned_away


def test_the_agent_tries_the_next_server_when_one_stands_by_or_is_down() -> None:
    async def run() -> None:
        down = f"ws://127.0.0.1:{free_ports(1)[0]}/api/v1/robots/ws"
        async with standby_server() as (standby, turned_away), fake_rrc(small_building()) as rrc:
            settings = AgentSettings(
                robot_id="1A", server_url=f"{standby},{down},{rrc.url}", reconnect_max_s=0.5
            )
            agent = RobotAgent(settings)
            task = asyncio.create_task(agent._connection_loop())
            try:
                await rrc.wait_for(lambda m: isinstance(m, p.Hello), timeout=10)
                assert turned_away
                # The active goes away: the agent goes round the others and comes back.
                await rrc.drop()
                await rrc.wait_for(lambda _: len(rrc.of(p.Hello)) == 2, timeout=10)
                assert len(turned_away) >= 2
            finally:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task

    asyncio.run(run())
