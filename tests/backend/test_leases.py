"""Elevator lease scheduler: one holder per car, FIFO queue, release, expiry."""

from __future__ import annotations

from backend.fleet.leases import FifoLeaseScheduler, Grant, Queued


def test_one_holder_and_fifo_queue() -> None:
    leases = FifoLeaseScheduler(timeout_s=60)
    assert leases.claim("E1", "1A", 1, 0.0) == Grant("E1", "1A", 1)
    assert leases.claim("E1", "2B", 2, 0.0) == Queued("E1", "2B", 1)
    assert leases.claim("E1", "3C", 3, 0.0) == Queued("E1", "3C", 2)
    assert leases.claim("E1", "2B", 2, 0.0) == Queued("E1", "2B", 1)  # asking again keeps its place
    assert leases.free("E1", "1A", 1.0) == [Grant("E1", "2B", 2)]
    assert leases.holder_of("2B") == "E1" and leases.holder_of("1A") is None
    assert leases.free("E1", "2B", 2.0) == [Grant("E1", "3C", 3)]


def test_release_on_disconnect_and_job_end() -> None:
    leases = FifoLeaseScheduler(timeout_s=60)
    leases.claim("E1", "1A", 1, 0.0)
    leases.claim("E1", "2B", 2, 0.0)
    leases.claim("E1", "3C", 3, 0.0)
    assert leases.free_robot("1A", 1.0) == [Grant("E1", "2B", 2)]
    assert leases.free_job(2, 2.0) == [Grant("E1", "3C", 3)]
    assert leases.free_robot("3C", 3.0) == []
    assert leases.cars()["E1"].lease is None


def test_expiry_passes_the_car_on() -> None:
    leases = FifoLeaseScheduler(timeout_s=10)
    leases.claim("E1", "1A", 1, 0.0)
    leases.claim("E1", "2B", 2, 0.0)
    assert leases.expire(5.0) == ([], [])
    assert leases.expire(11.0) == ([Grant("E1", "1A", 1)], [Grant("E1", "2B", 2)])


def test_holder_asking_again_keeps_the_lease() -> None:
    leases = FifoLeaseScheduler(timeout_s=10)
    leases.claim("E1", "1A", 1, 0.0)
    assert leases.claim("E1", "1A", 1, 1.0) == Grant("E1", "1A", 1)
