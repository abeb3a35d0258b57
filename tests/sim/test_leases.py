"""The agent's elevator leases across reconnects (robot_agent/leases.py)."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from robot_agent import protocol as p
from robot_agent.leases import Claim, Leases, LeaseTimeout


class Link:
    """The agent's websocket as the leases see it: up or down, recording what went out."""

    def __init__(self) -> None:
        self.up = True
        self.sent: list[p.Message] = []
        self.connected = asyncio.Event()
        self.connected.set()
        self._seq = itertools.count(1)

    async def send(self, message: p.Message) -> bool:
        if self.up:
            self.sent.append(message)
        return self.up

    def next_seq(self) -> int:
        return next(self._seq)

    def taken(self) -> list[tuple[str, str]]:
        out = [(m.type, m.elevator_id) for m in self.sent]  # type: ignore[attr-defined]
        self.sent.clear()
        return out


def test_a_held_lease_is_claimed_again_and_an_unsent_release_repeated_after_a_reconnect():
    async def scenario() -> None:
        link = Link()
        leases = Leases(link.send, link.next_seq, link.connected)
        acquire = asyncio.create_task(leases.acquire(Claim("E1", 4, 2, 3), wait_s=5.0))
        await asyncio.sleep(0)
        assert link.taken() == [("lease_request", "E1")]
        await leases.on_granted(p.LeaseGranted(seq=1, elevator_id="E1"))
        await acquire
        assert leases.holding == ["E1"]

        await leases.resume()  # reconnected mid-ride: the RRC answers lease_granted to its holder
        (claim,) = link.sent
        assert isinstance(claim, p.LeaseRequest)
        assert (claim.elevator_id, claim.job_id, claim.from_floor, claim.to_floor) == (
            "E1",
            4,
            2,
            3,
        )
        link.sent.clear()
        # A queue position for the held car (an RRC that lost it) does not end the ride.
        await leases.on_queued(p.LeaseQueued(seq=2, elevator_id="E1", position=1))
        assert leases.holding == ["E1"]

        link.up = False  # out of the car while the connection is down
        await leases.release("E1")
        assert leases.holding == []
        link.up = True
        await leases.resume()
        assert link.taken() == [("lease_release", "E1")]
        await leases.resume()
        assert link.taken() == []  # sent once it went out; nothing is claimed any more

    asyncio.run(scenario())


def test_a_lease_not_granted_in_time_is_given_up_and_its_place_in_the_queue_left():
    async def scenario() -> None:
        link = Link()
        leases = Leases(link.send, link.next_seq, link.connected, resend_s=0.01)
        with pytest.raises(LeaseTimeout):
            await leases.acquire(Claim("E1", None, 2, 2), wait_s=0.03)
        kinds = link.taken()
        assert kinds[0] == ("lease_request", "E1") and kinds[-1] == ("lease_release", "E1")
        assert leases.holding == []
        await leases.resume()
        assert link.taken() == []

    asyncio.run(scenario())
