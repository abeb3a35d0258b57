"""The dispatcher policy on plain data: highest battery, ties lowest id, queue order."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from backend.fleet.dispatcher import Assignment, Candidate, HighestBatteryDispatcher, WaitingJob
from backend.states import RobotStatus

T0 = datetime(2024, 1, 1, tzinfo=UTC)


def robot(rid: str, battery: float | None, **kw) -> Candidate:
    fields = {"connected": True, "status": RobotStatus.idle, "busy": False, **kw}
    return Candidate(id=rid, battery_percent=battery, **fields)


def test_highest_battery_wins() -> None:
    dispatcher = HighestBatteryDispatcher(20)
    result = dispatcher.dispatch(
        [WaitingJob(1, 0, T0)], [robot("1A", 50), robot("2B", 90), robot("3C", 70)]
    )
    assert result == [Assignment(1, "2B")]


def test_tie_goes_to_lowest_id() -> None:
    dispatcher = HighestBatteryDispatcher(20)
    result = dispatcher.dispatch(
        [WaitingJob(1, 0, T0)], [robot("3C", 80), robot("1A", 80), robot("2B", 80)]
    )
    assert result == [Assignment(1, "1A")]


def test_unavailable_robots_are_skipped() -> None:
    dispatcher = HighestBatteryDispatcher(20)
    robots = [
        robot("1A", 99, connected=False),
        robot("2B", 98, status=RobotStatus.error),
        robot("3C", 97, busy=True),
        robot("4D", 15),
        robot("5E", None),
        robot("6F", 40, status=RobotStatus.executing),
    ]
    assert dispatcher.dispatch([WaitingJob(1, 0, T0)], robots) == []


def test_queue_by_priority_then_age() -> None:
    dispatcher = HighestBatteryDispatcher(20)
    jobs = [
        WaitingJob(1, 0, T0),
        WaitingJob(2, 5, T0 + timedelta(seconds=2)),
        WaitingJob(3, 5, T0 + timedelta(seconds=1)),
    ]
    result = dispatcher.dispatch(jobs, [robot("1A", 60), robot("2B", 90)])
    assert result == [Assignment(3, "2B"), Assignment(2, "1A")]


def test_phases_are_named_in_order() -> None:
    assert [name for name, _ in HighestBatteryDispatcher(20).phases] == [
        "order_queue",
        "find_available",
        "assign",
    ]


def test_only_the_best_robots_are_picked_for_few_jobs_same_as_a_full_sort() -> None:
    dispatcher = HighestBatteryDispatcher(20)
    robots = [robot(f"r{i:03d}", float(30 + (i * 37) % 61)) for i in range(300)]
    robots.append(robot("r999", 10))  # below the minimum: never picked
    every = dispatcher.find_available(robots)
    assert [r.id for r in dispatcher.find_available(robots, 3)] == [r.id for r in every[:3]]
    assert every[0].battery_percent == 90 and every[0].id < every[1].id  # ties: lowest id
    jobs = [WaitingJob(k, 0, T0 + timedelta(seconds=k)) for k in (1, 2)]
    assert dispatcher.dispatch(jobs, robots) == [
        Assignment(1, every[0].id),
        Assignment(2, every[1].id),
    ]
    assert len(dispatcher.find_available(robots, 1000)) == 300
