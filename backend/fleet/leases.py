"""Elevator leases (paper 3.4): one robot per car at a time, the others wait in FIFO order.

`LeaseScheduler` is the strategy interface; `FifoLeaseScheduler` is the default. The
scheduler is pure bookkeeping: the fleet hub calls it from its single owner task and
sends the resulting grants to the robots.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Protocol


@dataclass(frozen=True)
class Grant:
    """`robot_id` now holds `elevator_id` (for `job_id`)."""

    elevator_id: str
    robot_id: str
    job_id: int | None


@dataclass(frozen=True)
class Queued:
    elevator_id: str
    robot_id: str
    position: int  # 1 = next


@dataclass
class Lease:
    holder: str
    job_id: int | None
    since: datetime
    since_monotonic: float


@dataclass
class Car:
    """The lease state of one elevator car."""

    lease: Lease | None = None
    queue: deque[tuple[str, int | None]] = field(default_factory=deque)


class LeaseScheduler(Protocol):
    def claim(
        self, elevator_id: str, robot_id: str, job_id: int | None, now: float
    ) -> Grant | Queued: ...

    def free(self, elevator_id: str, robot_id: str, now: float) -> list[Grant]: ...

    def free_robot(self, robot_id: str, now: float) -> list[Grant]: ...

    def free_job(self, job_id: int, now: float) -> list[Grant]: ...

    def expire(self, now: float) -> tuple[list[Grant], list[Grant]]: ...

    def holder_of(self, robot_id: str) -> str | None: ...

    def cars(self) -> dict[str, Car]: ...


class FifoLeaseScheduler:
    """One holder per car; first come, first served; leases expire after `timeout_s`."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._cars: dict[str, Car] = {}

    def _car(self, elevator_id: str) -> Car:
        return self._cars.setdefault(elevator_id, Car())

    def claim(
        self, elevator_id: str, robot_id: str, job_id: int | None, now: float
    ) -> Grant | Queued:
        """Grant the car if free (or already held by this robot), else queue the robot."""
        car = self._car(elevator_id)
        if car.lease is None or car.lease.holder == robot_id:
            car.lease = Lease(robot_id, job_id, datetime.now(UTC), now)
            self._drop_from_queue(car, robot_id)
            return Grant(elevator_id, robot_id, job_id)
        for position, (queued, _) in enumerate(car.queue, start=1):
            if queued == robot_id:
                return Queued(elevator_id, robot_id, position)
        car.queue.append((robot_id, job_id))
        return Queued(elevator_id, robot_id, len(car.queue))

    def free(self, elevator_id: str, robot_id: str, now: float) -> list[Grant]:
        """Release `robot_id`'s lease on (or place in the queue of) one car."""
        car = self._cars.get(elevator_id)
        if car is None:
            return []
        self._drop_from_queue(car, robot_id)
        if car.lease is not None and car.lease.holder == robot_id:
            car.lease = None
            return self._grant_next(elevator_id, car, now)
        return []

    def free_robot(self, robot_id: str, now: float) -> list[Grant]:
        """Release everything `robot_id` holds or waits for (disconnect)."""
        grants: list[Grant] = []
        for elevator_id in list(self._cars):
            grants += self.free(elevator_id, robot_id, now)
        return grants

    def free_job(self, job_id: int, now: float) -> list[Grant]:
        """Release the leases and queue places taken for `job_id` (job ended)."""
        grants: list[Grant] = []
        for elevator_id, car in self._cars.items():
            car.queue = deque(entry for entry in car.queue if entry[1] != job_id)
            if car.lease is not None and car.lease.job_id == job_id:
                car.lease = None
                grants += self._grant_next(elevator_id, car, now)
        return grants

    def expire(self, now: float) -> tuple[list[Grant], list[Grant]]:
        """Drop leases held longer than the timeout: (expired leases, new grants)."""
        expired: list[Grant] = []
        grants: list[Grant] = []
        for elevator_id, car in self._cars.items():
            lease = car.lease
            if lease is not None and now - lease.since_monotonic > self.timeout_s:
                expired.append(Grant(elevator_id, lease.holder, lease.job_id))
                car.lease = None
                grants += self._grant_next(elevator_id, car, now)
        return expired, grants

    def holder_of(self, robot_id: str) -> str | None:
        for elevator_id, car in self._cars.items():
            if car.lease is not None and car.lease.holder == robot_id:
                return elevator_id
        return None

    def cars(self) -> dict[str, Car]:
        return self._cars

    def _grant_next(self, elevator_id: str, car: Car, now: float) -> list[Grant]:
        if not car.queue:
            return []
        robot_id, job_id = car.queue.popleft()
        car.lease = Lease(robot_id, job_id, datetime.now(UTC), now)
        return [Grant(elevator_id, robot_id, job_id)]

    @staticmethod
    def _drop_from_queue(car: Car, robot_id: str) -> None:
        car.queue = deque(entry for entry in car.queue if entry[0] != robot_id)
