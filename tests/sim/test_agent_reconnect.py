"""The agent's side of a reconnect: what its Hello lists and what it resends."""

from __future__ import annotations

import asyncio
import json

from robot_agent import protocol as p
from robot_agent.agent import RobotAgent
from robot_agent.settings import AgentSettings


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
