"""Elevator leases: one holder per car, FIFO queue, no grant while someone is inside."""

from __future__ import annotations

from backend.fleet.leases import ElevatorLeases, FifoLeaseScheduler, Grant, Queued


class RecordingStore:
    """Stands in for the database writer: keeps what would be written."""

    def __init__(self) -> None:
        self.rows: dict[str, dict | None] = {}

    def put(self, table, key, row) -> None:
        self.rows[key] = row


def test_one_holder_and_fifo_queue() -> None:
    leases = FifoLeaseScheduler()
    assert leases.claim("E1", "1A", 1, 0.0) == Grant("E1", "1A", 1)
    assert leases.claim("E1", "2B", 2, 0.0) == Queued("E1", "2B", 1)
    assert leases.claim("E1", "3C", 3, 0.0) == Queued("E1", "3C", 2)
    assert leases.claim("E1", "2B", 2, 0.0) == Queued("E1", "2B", 1)  # asking again keeps its place
    assert leases.release("E1", "1A") is True
    assert leases.claim("E1", "3C", 3, 0.0) == Queued("E1", "3C", 2)  # 2B is first in line
    assert leases.grant_next("E1", 1.0) == Grant("E1", "2B", 2)
    assert leases.holder_of("2B") == "E1" and leases.holder_of("1A") is None
    assert leases.release("E1", "2B") is True
    assert leases.grant_next("E1", 2.0) == Grant("E1", "3C", 3)


def test_holder_asking_again_keeps_the_lease() -> None:
    leases = FifoLeaseScheduler()
    leases.claim("E1", "1A", 1, 0.0)
    assert leases.claim("E1", "1A", 1, 1.0) == Grant("E1", "1A", 1)


def test_leaving_the_queues_and_an_ended_job_keep_the_held_car() -> None:
    leases = FifoLeaseScheduler()
    leases.claim("E1", "1A", 1, 0.0)
    leases.claim("E1", "2B", 2, 0.0)
    leases.claim("E1", "3C", 3, 0.0)
    leases.leave_queues("1A")  # the holder disconnected: it may be in the car
    leases.drop_job(1)
    assert leases.holder_of("1A") == "E1"
    leases.leave_queues("2B")
    leases.drop_job(3)
    assert list(leases.cars()["E1"].queue) == []


def test_no_grant_while_another_robot_is_inside() -> None:
    store = RecordingStore()
    leases = ElevatorLeases(store, FifoLeaseScheduler(), overdue_s=60)  # type: ignore[arg-type]
    leases.claim("E1", "1A", 7, 0.0)
    assert store.rows["E1"]["holder"] == "1A" and store.rows["E1"]["job_id"] == 7
    leases.claim("E1", "2B", 8, 0.0)
    assert leases.set_inside("3C", "E1", 0.0) == []  # a robot stands in the car, no lease
    assert leases.release("E1", "1A", 1.0) == []  # so 2B must wait
    assert leases.view("E1").occupants == ["3C"] and leases.view("E1").queue == ["2B"]
    assert leases.set_inside("3C", None, 2.0) == [Grant("E1", "2B", 8)]
    assert store.rows["E1"]["holder"] == "2B"


def test_the_next_robot_may_already_stand_in_the_car() -> None:
    leases = ElevatorLeases(RecordingStore(), FifoLeaseScheduler(), overdue_s=60)  # type: ignore[arg-type]
    leases.claim("E1", "1A", 1, 0.0)
    leases.claim("E1", "2B", 2, 0.0)
    leases.set_inside("2B", "E1", 0.0)  # reported inside (it is its own ride next)
    assert leases.release("E1", "1A", 1.0) == [Grant("E1", "2B", 2)]


def test_a_long_lease_is_reported_once_and_never_taken() -> None:
    leases = ElevatorLeases(RecordingStore(), FifoLeaseScheduler(), overdue_s=10)  # type: ignore[arg-type]
    leases.claim("E1", "1A", 1, 0.0)
    assert leases.overdue(5.0) == []
    assert leases.overdue(11.0) == [Grant("E1", "1A", 1)]
    assert leases.overdue(20.0) == []
    assert leases.holder_of("1A") == "E1"


def test_a_released_car_is_deleted_from_the_store() -> None:
    store = RecordingStore()
    leases = ElevatorLeases(store, FifoLeaseScheduler(), overdue_s=10)  # type: ignore[arg-type]
    leases.claim("E1", "1A", 1, 0.0)
    leases.release("E1", "1A", 1.0)
    assert store.rows["E1"] is None


def test_a_car_out_of_service_is_granted_to_nobody_until_it_is_back() -> None:
    store = RecordingStore()
    leases = ElevatorLeases(store, FifoLeaseScheduler(), overdue_s=60)  # type: ignore[arg-type]
    leases.claim("E1", "1A", 1, 0.0)
    leases.set_service("E1", "door sensor repair", "admin")
    assert store.rows["E1"]["reason"] == "door sensor repair"  # written at once
    assert leases.claim("E1", "1A", 1, 1.0) == Grant("E1", "1A", 1)  # the holder keeps it
    assert isinstance(leases.claim("E1", "2B", 2, 1.0), Queued)
    assert leases.release("E1", "1A", 2.0) == []  # not passed on meanwhile
    assert leases.view("E1").holder is None and leases.view("E1").out_of_service
    assert isinstance(leases.claim("E1", "2B", 2, 3.0), Queued)  # asking again: still no
    leases.set_service("E1", None, "admin")
    assert store.rows["E1"] is None
    assert leases.claim("E1", "2B", 2, 4.0) == Grant("E1", "2B", 2)


def test_a_controller_going_offline_is_kept_as_a_failure_once() -> None:
    from backend.fleet.elevator_watch import CarReading

    leases = ElevatorLeases(RecordingStore(), FifoLeaseScheduler(), overdue_s=60)  # type: ignore[arg-type]
    changed: list[str] = []
    leases.on_change = changed.append
    leases.take_reading("E1", CarReading("ok", 2, "closed", False))
    leases.take_reading("E1", CarReading("ok", 2, "closed", False))  # unchanged: not published
    assert changed == ["E1"]
    for _ in range(3):
        leases.take_reading("E1", CarReading("offline", error="127.0.0.1:9: refused"))
    view = leases.view("E1")
    assert (view.controller, view.car_floor, view.controller_error) == (
        "offline",
        None,
        "127.0.0.1:9: refused",
    )
    assert [f.detail for f in view.failures] == ["controller offline: 127.0.0.1:9: refused"]
