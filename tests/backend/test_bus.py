"""The events bus: latest change per entity, frames shared, slow subscribers never dropped."""

from __future__ import annotations

import asyncio
import json

import pytest

from backend.fleet.bus import EventBus, Gap


def robot(robot_id: str, x: float):
    return lambda: json.dumps({"type": "robot", "robot": {"id": robot_id, "x": x}})


def events(text: str) -> list[dict]:
    frame = json.loads(text)
    assert frame["type"] == "events"
    return frame["events"]


def test_a_frame_holds_the_newest_change_of_each_entity() -> None:
    async def scenario() -> None:
        bus = EventBus()
        start = bus.position
        bus.changed(("robot", "1A"), robot("1A", 1.0))
        bus.changed(("robot", "2B"), robot("2B", 5.0))
        bus.changed(("robot", "1A"), robot("1A", 2.0))
        bus.flush()
        text, position = await bus.next_frame(start)
        assert [(e["robot"]["id"], e["robot"]["x"]) for e in events(text)] == [
            ("1A", 2.0),
            ("2B", 5.0),
        ]
        assert position == start + 1

    asyncio.run(scenario())


def test_a_subscriber_behind_gets_the_frames_it_missed_merged() -> None:
    async def scenario() -> None:
        bus = EventBus()
        start = bus.position
        for x in range(5):
            bus.changed(("robot", "1A"), robot("1A", float(x)))
            bus.changed(("robot", f"R{x}"), robot(f"R{x}", 0.0))
            bus.flush()
        text, position = await bus.next_frame(start)
        got = {e["robot"]["id"]: e["robot"]["x"] for e in events(text)}
        assert got == {"1A": 4.0, "R0": 0.0, "R1": 0.0, "R2": 0.0, "R3": 0.0, "R4": 0.0}
        assert position == bus.position

    asyncio.run(scenario())


def test_a_subscriber_far_behind_is_told_to_take_a_snapshot() -> None:
    async def scenario() -> None:
        bus = EventBus(keep_frames=3)
        start = bus.position
        for x in range(5):
            bus.changed(("robot", "1A"), robot("1A", float(x)))
            bus.flush()
        with pytest.raises(Gap):
            await bus.next_frame(start)
        text, _ = await bus.next_frame(bus.position - 1)
        assert events(text)[0]["robot"]["x"] == 4.0

    asyncio.run(scenario())


def test_waiting_subscribers_wake_on_the_next_frame_and_on_close() -> None:
    async def scenario() -> None:
        bus = EventBus(interval_s=0.01)
        bus.start()
        waiting = [asyncio.create_task(bus.next_frame(bus.position)) for _ in range(3)]
        await asyncio.sleep(0.05)
        assert not any(task.done() for task in waiting)  # nothing changed yet
        bus.changed(("job", 1), lambda: '{"type":"job","job":{"id":1}}')
        texts = await asyncio.wait_for(asyncio.gather(*waiting), 1.0)
        assert len({text for text, _ in texts}) == 1  # one text, shared
        closing = asyncio.create_task(bus.next_frame(bus.position))
        await asyncio.sleep(0.02)
        await bus.close()
        with pytest.raises(EOFError):
            await asyncio.wait_for(closing, 1.0)

    asyncio.run(scenario())
