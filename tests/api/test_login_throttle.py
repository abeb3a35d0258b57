"""Failed logins are throttled per account and per address; unknown users cost as much."""

from __future__ import annotations

import asyncio

import pytest

from backend.api import throttle as throttle_module
from backend.api.routes import auth
from backend.api.throttle import LoginThrottle, Offenders, TooManyLogins
from tests.conftest import ADMIN_PASSWORD

WRONG = {"username": "admin", "password": "not the password"}


def test_five_wrong_passwords_lock_the_account_even_for_the_right_one(client) -> None:
    for _ in range(5):
        assert client.post("/api/v1/auth/token", json=WRONG).status_code == 401
    locked = client.post(
        "/api/v1/auth/token", json={"username": "admin", "password": ADMIN_PASSWORD}
    )
    assert locked.status_code == 429
    assert int(locked.headers["Retry-After"]) >= 1
    assert "account" in locked.json()["detail"]


def test_an_unknown_user_is_checked_like_a_wrong_password(client, monkeypatch) -> None:
    calls: list[str] = []
    real = auth.verify_password

    def counting(password_hash: str, password: str) -> bool:
        calls.append(password_hash)
        return real(password_hash, password)

    monkeypatch.setattr(auth, "verify_password", counting)
    answer = client.post("/api/v1/auth/token", json={"username": "nobody", "password": "x" * 12})
    assert answer.status_code == 401
    assert answer.json()["detail"] == "wrong username or password"
    assert len(calls) == 1  # a hash was checked: as slow as for a real user


def test_lockouts_double_and_a_success_clears_the_account() -> None:
    now = [0.0]
    throttle = LoginThrottle(per_account=3, lockout_s=10, clock=lambda: now[0])
    for _ in range(3):
        throttle.failed("ann", "10.0.0.1")
    with pytest.raises(TooManyLogins) as locked:
        throttle.check("ann", "10.0.0.2")
    assert locked.value.retry_after == 10
    now[0] = 11.0
    throttle.check("ann", "10.0.0.2")  # the lockout is over
    throttle.failed("ann", "10.0.0.2")
    with pytest.raises(TooManyLogins) as again:
        throttle.check("ann", "10.0.0.3")
    assert again.value.retry_after == 20  # doubled
    throttle.succeeded("ann")
    throttle.check("ann", "10.0.0.3")


def test_one_address_guessing_many_accounts_is_locked_out() -> None:
    throttle = LoginThrottle(per_account=100, per_address=4)
    for n in range(4):
        throttle.failed(f"user{n}", "10.0.0.9")
    with pytest.raises(TooManyLogins, match="address"):
        throttle.check("someone-else", "10.0.0.9")
    throttle.check("someone-else", "10.0.0.10")


def test_checks_beyond_the_waiting_limit_are_refused_at_once(monkeypatch) -> None:
    async def scenario() -> tuple[int, int]:
        throttle = LoginThrottle(concurrent=1, waiting=2)
        release = asyncio.Event()
        loop = asyncio.get_running_loop()

        async def slow_check(fn):  # stands in for the worker thread
            await release.wait()
            return fn()

        monkeypatch.setattr(throttle_module, "run_in_threadpool", slow_check)
        started = [asyncio.create_task(throttle.run_check(lambda: "ok")) for _ in range(2)]
        await asyncio.sleep(0.01)
        with pytest.raises(TooManyLogins):
            await throttle.run_check(lambda: "refused")
        loop.call_later(0.01, release.set)
        results = await asyncio.gather(*started)
        return len(results), throttle._waiting

    assert asyncio.run(scenario()) == (2, 0)


def test_an_address_failing_again_and_again_is_blocked_for_longer_each_time() -> None:
    now = [0.0]
    offenders = Offenders(limit=3, window_s=60, block_s=30, clock=lambda: now[0])
    for _ in range(2):
        offenders.failed("10.0.0.7")
    assert not offenders.is_blocked("10.0.0.7")
    offenders.failed("10.0.0.7")
    assert offenders.is_blocked("10.0.0.7") and not offenders.is_blocked("10.0.0.8")
    now[0] = 31.0
    assert not offenders.is_blocked("10.0.0.7")  # the block is over
    for _ in range(3):
        offenders.failed("10.0.0.7")
    now[0] = 31.0 + 59.0
    assert offenders.is_blocked("10.0.0.7")  # doubled: 60 s


def test_failures_spread_beyond_the_window_never_block() -> None:
    now = [0.0]
    offenders = Offenders(limit=3, window_s=10, clock=lambda: now[0])
    for _ in range(10):
        offenders.failed("10.0.0.7")
        now[0] += 6.0
    assert not offenders.is_blocked("10.0.0.7")


def test_a_trusted_proxy_is_never_blocked() -> None:
    offenders = Offenders(limit=2, trusted=frozenset({"127.0.0.1"}))
    for address in ("127.0.0.1", "10.0.0.7"):
        for _ in range(2):
            offenders.failed(address)
    assert not offenders.is_blocked("127.0.0.1") and offenders.is_blocked("10.0.0.7")
