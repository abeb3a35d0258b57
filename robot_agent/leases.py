"""The robot's elevator leases from the RRC (paper 3.4: one robot per car at a time).

The agent asks for a car with `lease_request` before driving into it and ends the lease
with `lease_release` once it is out. The RRC keeps leases across a lost connection, so after
every reconnect the agent claims again what it holds (the RRC answers `lease_granted` to the
holder) and repeats a release it could not send: a ride is never interrupted by a reconnect,
and a car is never left leased to a robot that is out of it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from robot_agent import protocol as p

log = logging.getLogger("labfleet.leases")


class LeaseTimeout(Exception):
    """The RRC did not grant the lease in time."""


@dataclass(frozen=True)
class Claim:
    """What the agent asked a car for (resent after a reconnect)."""

    elevator_id: str
    job_id: int | None
    from_floor: int
    to_floor: int


class Leases:
    """Requests, holds and releases elevator leases over the agent's websocket.

    `send` delivers a message when connected and returns whether it went out; `connected`
    is set while a session is up.
    """

    def __init__(
        self,
        send: Callable[[p.Message], Awaitable[bool]],
        next_seq: Callable[[], int],
        connected: asyncio.Event,
        resend_s: float = 5.0,
    ) -> None:
        self._send = send
        self._next_seq = next_seq
        self._connected = connected
        self.resend_s = resend_s
        self._granted: dict[str, asyncio.Event] = {}
        self._claims: dict[str, Claim] = {}  # held or asked for
        self._unsent_releases: set[str] = set()
        self.queue_position: dict[str, int] = {}
        self.held: str | None = None

    @property
    def holding(self) -> list[str]:
        """The cars whose lease this agent holds now (Hello.leases)."""
        return [self.held] if self.held else []

    # ------------------------------------------------------------- from the RRC

    async def on_granted(self, message: p.LeaseGranted) -> None:
        self._granted.setdefault(message.elevator_id, asyncio.Event()).set()

    async def on_queued(self, message: p.LeaseQueued) -> None:
        self.queue_position[message.elevator_id] = message.position
        if message.elevator_id == self.held:
            # The RRC lost track of the lease (it restarted without it). The robot is on its
            # way through the car already; stopping there would block it for everyone.
            log.warning(
                "the RRC queued a claim for %s, whose lease this robot holds (position %d)",
                message.elevator_id,
                message.position,
            )

    # ------------------------------------------------------------- the robot's side

    async def acquire(self, claim: Claim, wait_s: float) -> None:
        """Ask for `claim.elevator_id` and wait until the RRC grants it (LeaseTimeout)."""
        event = self._granted.setdefault(claim.elevator_id, asyncio.Event())
        event.clear()
        self._claims[claim.elevator_id] = claim
        self._unsent_releases.discard(claim.elevator_id)
        deadline = asyncio.get_running_loop().time() + wait_s
        while not event.is_set():
            await self._connected.wait()
            await self._send(self._request(claim))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(event.wait(), timeout=self.resend_s)
            if not event.is_set() and asyncio.get_running_loop().time() > deadline:
                self._claims.pop(claim.elevator_id, None)
                await self.release(claim.elevator_id)  # leave the queue
                raise LeaseTimeout(f"no lease for {claim.elevator_id} in time")
        self.held = claim.elevator_id
        log.info("lease for %s granted", claim.elevator_id)

    async def release(self, elevator_id: str) -> None:
        """The robot is out of the car: end the lease (again after a reconnect if unsent)."""
        if self.held == elevator_id:
            self.held = None
        self._claims.pop(elevator_id, None)
        sent = await self._send(p.LeaseRelease(seq=self._next_seq(), elevator_id=elevator_id))
        if sent:
            self._unsent_releases.discard(elevator_id)
        else:
            self._unsent_releases.add(elevator_id)

    async def resume(self) -> None:
        """After a reconnect: claim again what is held or asked for, repeat unsent releases."""
        for elevator_id in sorted(self._unsent_releases):
            await self.release(elevator_id)
        for claim in list(self._claims.values()):
            if claim.elevator_id == self.held:
                log.info("claiming the held lease for %s again", claim.elevator_id)
            await self._send(self._request(claim))

    def _request(self, claim: Claim) -> p.LeaseRequest:
        return p.LeaseRequest(
            seq=self._next_seq(),
            elevator_id=claim.elevator_id,
            job_id=claim.job_id,
            from_floor=claim.from_floor,
            to_floor=claim.to_floor,
        )
