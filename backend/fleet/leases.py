"""Elevator leases (paper 3.4): one robot per car at a time, the others wait in FIFO order.

`LeaseScheduler` is the strategy interface and `FifoLeaseScheduler` the default: pure
bookkeeping on plain data. `ElevatorLeases` makes leases hard state: every grant and release
is recorded in the store (and sent only once it is durable, by the hub), leases are restored
after a restart, and a lease ends only when its holder is known to be out of the car — its
agent releases it, or reconnects and says it is not inside — never on a timeout while the
robot may still be in the car. The next robot is granted a car only when no other robot
reports being inside it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Protocol

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import ElevatorServiceRow, LeaseRow
from backend.fleet.elevator_watch import CarReading
from backend.fleet.store import Store
from backend.schemas.admin import Elevator, ElevatorFailure

LEASES = LeaseRow.__table__
SERVICE = ElevatorServiceRow.__table__
FAILURES_KEPT = 5  # failures per car on the elevator panel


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


@dataclass(frozen=True)
class OutOfService:
    """An admin took the car out of service: why, who, since when."""

    reason: str
    by: str
    since: datetime


@dataclass
class Car:
    """The lease state of one elevator car."""

    lease: Lease | None = None
    queue: deque[tuple[str, int | None]] = field(default_factory=deque)


class LeaseScheduler(Protocol):
    def claim(
        self, elevator_id: str, robot_id: str, job_id: int | None, now: float
    ) -> Grant | Queued: ...

    def release(self, elevator_id: str, robot_id: str) -> bool: ...

    def grant_next(self, elevator_id: str, now: float) -> Grant | None: ...

    def leave_queues(self, robot_id: str) -> None: ...

    def drop_job(self, job_id: int) -> None: ...

    def restore(self, elevator_id: str, lease: Lease) -> None: ...

    def holder_of(self, robot_id: str) -> str | None: ...

    def cars(self) -> dict[str, Car]: ...


class FifoLeaseScheduler:
    """One holder per car; first come, first served."""

    def __init__(self) -> None:
        self._cars: dict[str, Car] = {}

    def _car(self, elevator_id: str) -> Car:
        return self._cars.setdefault(elevator_id, Car())

    def claim(
        self, elevator_id: str, robot_id: str, job_id: int | None, now: float
    ) -> Grant | Queued:
        """Grant the car if free with nobody waiting (or held by this robot), else queue."""
        car = self._car(elevator_id)
        if car.lease is not None and car.lease.holder == robot_id:
            return Grant(elevator_id, robot_id, car.lease.job_id)
        waiting = [queued for queued, _ in car.queue]
        if car.lease is None and (not waiting or waiting[0] == robot_id):
            self._drop_from_queue(car, robot_id)
            car.lease = Lease(robot_id, job_id, datetime.now(UTC), now)
            return Grant(elevator_id, robot_id, job_id)
        if robot_id in waiting:
            return Queued(elevator_id, robot_id, waiting.index(robot_id) + 1)
        car.queue.append((robot_id, job_id))
        return Queued(elevator_id, robot_id, len(car.queue))

    def release(self, elevator_id: str, robot_id: str) -> bool:
        """End `robot_id`'s lease on (or place in the queue of) one car; True if it held it."""
        car = self._cars.get(elevator_id)
        if car is None:
            return False
        self._drop_from_queue(car, robot_id)
        if car.lease is not None and car.lease.holder == robot_id:
            car.lease = None
            return True
        return False

    def grant_next(self, elevator_id: str, now: float) -> Grant | None:
        """Give a free car to the first robot waiting for it, if any."""
        car = self._cars.get(elevator_id)
        if car is None or car.lease is not None or not car.queue:
            return None
        robot_id, job_id = car.queue.popleft()
        car.lease = Lease(robot_id, job_id, datetime.now(UTC), now)
        return Grant(elevator_id, robot_id, job_id)

    def leave_queues(self, robot_id: str) -> None:
        """`robot_id` waits for no car any more (it disconnected); leases it holds stay."""
        for car in self._cars.values():
            self._drop_from_queue(car, robot_id)

    def drop_job(self, job_id: int) -> None:
        """Places in queues taken for `job_id` end (the job ended)."""
        for car in self._cars.values():
            car.queue = deque(entry for entry in car.queue if entry[1] != job_id)

    def restore(self, elevator_id: str, lease: Lease) -> None:
        self._car(elevator_id).lease = lease

    def holder_of(self, robot_id: str) -> str | None:
        for elevator_id, car in self._cars.items():
            if car.lease is not None and car.lease.holder == robot_id:
                return elevator_id
        return None

    def cars(self) -> dict[str, Car]:
        return self._cars

    @staticmethod
    def _drop_from_queue(car: Car, robot_id: str) -> None:
        car.queue = deque(entry for entry in car.queue if entry[0] != robot_id)


class ElevatorLeases:
    """Durable, exclusive leases over a `LeaseScheduler`, with the cars' occupants."""

    def __init__(self, store: Store, scheduler: LeaseScheduler, overdue_s: float) -> None:
        self.store = store
        self.scheduler = scheduler
        self.overdue_s = overdue_s
        self.occupants: dict[str, set[str]] = {}  # elevator id -> robots reporting inside
        self.out_of_service: dict[str, OutOfService] = {}  # no grants for these cars
        self.readings: dict[str, CarReading] = {}  # what each car's controller said last
        self.failures: dict[str, deque[ElevatorFailure]] = {}  # the last few, newest last
        self._overdue_alerted: set[tuple[str, str]] = set()
        self.on_change: Callable[[str], None] = lambda elevator_id: None

    def load(self, session: Session, now: float) -> None:
        for row in session.scalars(select(LeaseRow)):
            if row.holder:
                lease = Lease(row.holder, row.job_id, row.since, now)
                self.scheduler.restore(row.elevator_id, lease)
            self.occupants[row.elevator_id] = set(row.occupants or [])
        for note in session.scalars(select(ElevatorServiceRow)):
            self.out_of_service[note.elevator_id] = OutOfService(note.reason, note.by, note.since)

    def set_service(self, elevator_id: str, reason: str | None, by: str) -> None:
        """Take the car out of service for `reason`, or back in (None); written at once. A
        robot holding it keeps its lease until it is out; nobody is granted it meanwhile."""
        if reason is None:
            self.out_of_service.pop(elevator_id, None)
            self.store.put(SERVICE, elevator_id, None)
        else:
            note = OutOfService(reason, by, datetime.now(UTC))
            self.out_of_service[elevator_id] = note
            self.store.put(
                SERVICE,
                elevator_id,
                {"elevator_id": elevator_id, "reason": reason, "by": by, "since": note.since},
            )
        self.on_change(elevator_id)

    def take_reading(self, elevator_id: str, reading: CarReading) -> None:
        """A controller's answer (backend.fleet.elevator_watch); a change is published, and
        a controller going offline is kept as a failure."""
        before = self.readings.get(elevator_id)
        self.readings[elevator_id] = reading
        if reading.same_as(before):
            return
        if reading.controller == "offline" and (before is None or before.controller != "offline"):
            self.failed(elevator_id, f"controller offline: {reading.error}")
        self.on_change(elevator_id)

    def failed(self, elevator_id: str, detail: str, job_id: int | None = None) -> None:
        """Keep a failure of the car (its controller, or a robot's ride) for the panel."""
        kept = self.failures.setdefault(elevator_id, deque(maxlen=FAILURES_KEPT))
        kept.append(ElevatorFailure(ts=datetime.now(UTC), detail=detail, job_id=job_id))
        self.on_change(elevator_id)

    def claim(
        self, elevator_id: str, robot_id: str, job_id: int | None, now: float
    ) -> Grant | Queued:
        car = self.scheduler.cars().get(elevator_id)
        holds = car is not None and car.lease is not None and car.lease.holder == robot_id
        if elevator_id in self.out_of_service and not holds:
            # Not queued with the scheduler: the agent asks again every few seconds and is
            # granted the car once it is back in service.
            waiting = len(car.queue) if car else 0
            return Queued(elevator_id, robot_id, waiting + 1)
        result = self.scheduler.claim(elevator_id, robot_id, job_id, now)
        if isinstance(result, Grant):
            self._record(elevator_id)
        self.on_change(elevator_id)
        return result

    def release(self, elevator_id: str, robot_id: str, now: float) -> list[Grant]:
        """The robot is out of the car (or stops waiting); the next one may get it."""
        held = self.scheduler.release(elevator_id, robot_id)
        self.occupants.get(elevator_id, set()).discard(robot_id)
        if held:
            self._record(elevator_id)
        self.on_change(elevator_id)
        return self.grant_waiting(elevator_id, now)

    def grant_waiting(self, elevator_id: str, now: float) -> list[Grant]:
        """Grant a free car to the next robot, unless another robot reports being inside."""
        car = self.scheduler.cars().get(elevator_id)
        if car is None or car.lease is not None or not car.queue:
            return []
        if elevator_id in self.out_of_service:
            return []
        inside = self.occupants.get(elevator_id, set()) - {car.queue[0][0]}
        if inside:
            return []
        grant = self.scheduler.grant_next(elevator_id, now)
        if grant is None:
            return []
        self._record(elevator_id)
        self.on_change(elevator_id)
        return [grant]

    def set_inside(self, robot_id: str, elevator_id: str | None, now: float) -> list[Grant]:
        """A robot reports which car it stands in (None: none); grants that this allows."""
        grants: list[Grant] = []
        for car_id, inside in self.occupants.items():
            if car_id != elevator_id and robot_id in inside:
                inside.discard(robot_id)
                self._record(car_id)
                self.on_change(car_id)
                grants += self.grant_waiting(car_id, now)
        if elevator_id is not None and robot_id not in self.occupants.get(elevator_id, set()):
            self.occupants.setdefault(elevator_id, set()).add(robot_id)
            self._record(elevator_id)
            self.on_change(elevator_id)
        return grants

    def holder_of(self, robot_id: str) -> str | None:
        return self.scheduler.holder_of(robot_id)

    def held_by(self, robot_id: str) -> list[str]:
        return [
            elevator_id
            for elevator_id, car in self.scheduler.cars().items()
            if car.lease is not None and car.lease.holder == robot_id
        ]

    def overdue(self, now: float) -> list[Grant]:
        """Leases held longer than `overdue_s`, each reported once (for an alert)."""
        found = []
        for elevator_id, car in self.scheduler.cars().items():
            lease = car.lease
            if lease is None or now - lease.since_monotonic <= self.overdue_s:
                continue
            key = (elevator_id, lease.holder)
            if key not in self._overdue_alerted:
                self._overdue_alerted.add(key)
                found.append(Grant(elevator_id, lease.holder, lease.job_id))
        return found

    def views(self, elevator_ids: Iterable[str]) -> list[Elevator]:
        """Every elevator of the map, and any car someone holds or waits for."""
        cars = self.scheduler.cars()
        ids = list(
            dict.fromkeys([*elevator_ids, *(e for e, c in cars.items() if c.lease or c.queue)])
        )
        return [self.view(elevator_id) for elevator_id in ids]

    def view(self, elevator_id: str) -> Elevator:
        car = self.scheduler.cars().get(elevator_id)
        lease = car.lease if car else None
        service = self.out_of_service.get(elevator_id)
        reading = self.readings.get(elevator_id)
        return Elevator(
            id=elevator_id,
            car_floor=reading.floor if reading else None,
            door=reading.door if reading else None,
            moving=reading.moving if reading else None,
            controller=reading.controller if reading else "unknown",
            controller_error=reading.error if reading else None,
            checked_at=reading.checked_at if reading else None,
            failures=list(reversed(self.failures.get(elevator_id, ()))),
            out_of_service=service is not None,
            service_reason=service.reason if service else None,
            service_by=service.by if service else None,
            service_since=service.since if service else None,
            holder=lease.holder if lease else None,
            job_id=lease.job_id if lease else None,
            since=lease.since if lease else None,
            queue=[robot_id for robot_id, _ in car.queue] if car else [],
            occupants=sorted(self.occupants.get(elevator_id, set())),
        )

    def _record(self, elevator_id: str) -> None:
        car = self.scheduler.cars().get(elevator_id)
        lease = car.lease if car else None
        inside = sorted(self.occupants.get(elevator_id, set()))
        if lease is None and not inside:
            self.store.put(LEASES, elevator_id, None)
            return
        self.store.put(
            LEASES,
            elevator_id,
            {
                "elevator_id": elevator_id,
                "holder": lease.holder if lease else "",
                "job_id": lease.job_id if lease else None,
                "since": lease.since if lease else datetime.now(UTC),
                "occupants": inside,
            },
        )
