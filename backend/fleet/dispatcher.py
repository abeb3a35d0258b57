"""The dispatcher (paper 2 and 4): each job goes to the available robot with the most charge.

`Dispatcher` is the strategy interface; `HighestBatteryDispatcher` is the default. It runs
as an ordered list of named phases over plain data (no I/O): `order_queue` sorts the
waiting jobs (priority, then age), `find_available` filters the robots, `assign` pairs
jobs with robots. Policies are the small functions below and can be swapped.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Protocol

from backend.states import RobotStatus

# A robot waiting on its charger reports `charging`; it takes work as an idle one does.
AVAILABLE_STATUSES = frozenset({RobotStatus.idle, RobotStatus.charging})


@dataclass(frozen=True)
class WaitingJob:
    id: int
    priority: int
    created_at: datetime


@dataclass(slots=True)
class Candidate:
    """What the dispatcher needs to know about a robot (a snapshot made for one pass: not
    frozen, which would make building 1,000 of them per job three times slower)."""

    id: str
    connected: bool
    status: RobotStatus
    battery_percent: float | None  # min over its batteries; None if unknown
    busy: bool  # has a job assigned or running


@dataclass(frozen=True)
class Assignment:
    job_id: int
    robot_id: str


class Dispatcher(Protocol):
    # The order jobs wait in; the hub keeps its queue sorted by it and passes the front.
    job_order: Callable[[WaitingJob], Any]

    def dispatch(
        self, queue: Sequence[WaitingJob], robots: Sequence[Candidate]
    ) -> list[Assignment]: ...


RobotFilter = Callable[[Candidate], bool]


def is_connected(robot: Candidate) -> bool:
    return robot.connected


def is_free(robot: Candidate) -> bool:
    return robot.status in AVAILABLE_STATUSES and not robot.busy


def has_charge(min_percent: float) -> RobotFilter:
    def check(robot: Candidate) -> bool:
        return robot.battery_percent is not None and robot.battery_percent >= min_percent

    return check


def by_priority_then_age(job: WaitingJob) -> tuple[int, datetime, int]:
    return (-job.priority, job.created_at, job.id)


def by_charge_then_id(robot: Candidate) -> tuple[float, str]:
    return (-(robot.battery_percent or 0.0), robot.id)


class HighestBatteryDispatcher:
    """The paper's policy: the available robot with the highest battery (ties: lowest id)."""

    def __init__(self, min_battery_percent: float) -> None:
        self.filters: list[RobotFilter] = [is_connected, is_free, has_charge(min_battery_percent)]
        self.job_order: Callable[[WaitingJob], Any] = by_priority_then_age
        self.robot_order: Callable[[Candidate], tuple[float, str]] = by_charge_then_id
        self.phases: list[tuple[str, Callable[..., object]]] = [
            ("order_queue", self.order_queue),
            ("find_available", self.find_available),
            ("assign", self.assign),
        ]

    def dispatch(
        self, queue: Sequence[WaitingJob], robots: Sequence[Candidate]
    ) -> list[Assignment]:
        jobs = self.order_queue(queue)
        available = self.find_available(robots, len(jobs))
        return self.assign(jobs, available)

    def order_queue(self, queue: Sequence[WaitingJob]) -> list[WaitingJob]:
        return sorted(queue, key=self.job_order)

    def find_available(
        self, robots: Sequence[Candidate], wanted: int | None = None
    ) -> list[Candidate]:
        """The robots that pass every filter, best first; only the `wanted` best if given
        (one job and 1,000 idle robots: no need to sort them all)."""
        for check in self.filters:
            robots = [r for r in robots if check(r)]
        if wanted is not None and wanted < len(robots):
            return heapq.nsmallest(wanted, robots, key=self.robot_order)
        return sorted(robots, key=self.robot_order)

    def assign(self, jobs: list[WaitingJob], robots: list[Candidate]) -> list[Assignment]:
        return [Assignment(job.id, robot.id) for job, robot in zip(jobs, robots, strict=False)]
