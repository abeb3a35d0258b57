"""The webhook sender: delivers the outbox from a task of its own, never from the hub.

State lives in the outbox table (`webhook_deliveries`): at start the sender reads every
pending delivery, then new rows as the store commits them (woken by the outbox, and by a
poll). Deliveries of one job to one subscription go strictly in order — the next waits
until the one before it is delivered or given up — while other jobs and subscriptions go
on. A failed attempt (an error status, a timeout, a refused address, an answer over the
size cap) is logged on its row and retried with exponential backoff and jitter until its
`retry_until` (25 h by default), then marked `failed`. A subscription whose attempts fail
`webhook_failing_after` times in a row is marked failing and raises an alert; a success
clears it. The sender's updates go through the fleet's store (the one writer); a delivery
whose "delivered" was not yet written when the server stopped is sent again after the
restart, with the same `webhook-id` (at least once: receivers deduplicate by it).
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import logging
import random
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

import httpx
from sqlalchemy import ColumnElement, select
from sqlalchemy.orm import Session, sessionmaker

from backend.fleet.store import Store
from backend.settings import Settings
from backend.webhooks import signing, urls
from backend.webhooks.outbox import DELIVERIES, WEBHOOKS, Outbox, Subscription

log = logging.getLogger(__name__)
PAGE = 2000  # outbox rows read at once
Key = tuple[int, int]  # (subscription, job id; or -delivery id for a message of no job)


@dataclass(slots=True, order=True)
class Delivery:
    """A pending outbox row as the sender holds it (ordered by id)."""

    id: int
    webhook_id: int = field(compare=False)
    message_id: str = field(compare=False)
    event_type: str = field(compare=False)
    job_id: int | None = field(compare=False)
    body: str = field(compare=False)
    attempts: int = field(compare=False)
    next_attempt_at: datetime = field(compare=False)
    retry_until: datetime = field(compare=False)

    @property
    def key(self) -> Key:
        return (self.webhook_id, self.job_id if self.job_id is not None else -self.id)

    @classmethod
    def of(cls, row: Any) -> Delivery:
        return cls(
            id=row.id,
            webhook_id=row.webhook_id,
            message_id=row.message_id,
            event_type=row.event_type,
            job_id=row.job_id,
            body=row.body,
            attempts=row.attempts,
            next_attempt_at=row.next_attempt_at,
            retry_until=row.retry_until,
        )


@dataclass(frozen=True, slots=True)
class Attempt:
    ok: bool
    status_code: int | None = None
    error: str = ""


def backoff_s(attempts: int, base_s: float, max_s: float) -> float:
    """The wait after the `attempts`-th failed attempt: doubling from `base_s` up to
    `max_s`, times a random factor in [0.5, 1) so that receivers coming back are not hit by
    every sender at once."""
    return min(max_s, base_s * 2 ** min(attempts - 1, 60)) * random.uniform(0.5, 1.0)


class WebhookSender:
    """Delivers pending outbox rows; `start` in the lifespan, `stop` before the store stops."""

    def __init__(
        self,
        settings: Settings,
        sessions: sessionmaker[Session],
        store: Store,
        outbox: Outbox,
        raise_alert: Callable[[str], Awaitable[None]],
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.settings = settings
        self.sessions = sessions
        self.store = store
        self.outbox = outbox
        self.raise_alert = raise_alert
        self._transport = transport
        self._client: httpx.AsyncClient | None = None
        self._queues: dict[Key, list[Delivery]] = {}
        self._known: set[int] = set()
        self._in_flight: dict[Key, asyncio.Task[None]] = {}
        self._last_id = 0
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._background: set[asyncio.Future[None]] = set()
        self.attempts_made = 0

    # ------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Read the pending outbox and start delivering."""
        self._client = httpx.AsyncClient(
            timeout=httpx.Timeout(self.settings.webhook_timeout_s),
            follow_redirects=False,  # a redirect could lead anywhere: it is a failed attempt
            transport=self._transport,
            limits=httpx.Limits(max_connections=self.settings.webhook_concurrency),
            trust_env=False,
        )
        await self._load_new()
        self._task = asyncio.create_task(self._run(), name="webhook-sender")

    async def stop(self) -> None:
        tasks = [t for t in (self._task, *self._in_flight.values()) if t is not None]
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._task = None
        if self._client is not None:
            await self._client.aclose()

    def wake(self) -> None:
        """New rows were committed (or a delivery ended): look again now."""
        self._wake.set()

    def pending(self) -> int:
        """Deliveries waiting to be sent or retried."""
        return len(self._known)

    async def requeue(self, delivery_id: int) -> None:
        """Send a delivery again that was set back to pending (redeliver)."""
        rows = await asyncio.to_thread(self._read, DELIVERIES.c.id == delivery_id)
        for delivery in rows:
            self._forget(delivery.id)
            self._add(delivery)
        self.wake()

    # ------------------------------------------------------------ reading the outbox

    def _read(self, where: ColumnElement[bool]) -> list[Delivery]:
        query = (
            select(DELIVERIES)
            .where(DELIVERIES.c.status == "pending", where)
            .order_by(DELIVERIES.c.id)
            .limit(PAGE)
        )
        with self.sessions() as session:
            return [Delivery.of(row) for row in session.execute(query)]

    async def _load_new(self) -> None:
        rows = await asyncio.to_thread(self._read, DELIVERIES.c.id > self._last_id)
        for delivery in rows:
            self._add(delivery)
            self._last_id = max(self._last_id, delivery.id)
        if len(rows) == PAGE:
            self.wake()  # more to read

    def _add(self, delivery: Delivery) -> None:
        if delivery.id in self._known:
            return
        self._known.add(delivery.id)
        bisect.insort(self._queues.setdefault(delivery.key, []), delivery)

    def _forget(self, delivery_id: int) -> None:
        if delivery_id not in self._known:
            return
        self._known.discard(delivery_id)
        for key, queue in list(self._queues.items()):
            if key in self._in_flight:
                continue
            queue[:] = [d for d in queue if d.id != delivery_id]
            if not queue:
                del self._queues[key]

    def _pop(self, delivery: Delivery) -> None:
        queue = self._queues.get(delivery.key, [])
        if queue and queue[0].id == delivery.id:
            queue.pop(0)
        if not queue:
            self._queues.pop(delivery.key, None)
        self._known.discard(delivery.id)

    # ------------------------------------------------------------ the loop

    async def _run(self) -> None:
        poll = self.settings.webhook_poll_s
        last_read = time.monotonic()
        while True:
            if self._wake.is_set() or time.monotonic() - last_read >= poll:
                self._wake.clear()
                last_read = time.monotonic()
                try:
                    await self._load_new()
                except Exception:
                    log.exception("reading the webhook outbox failed; trying again")
            wait = min(poll, self._start_due())
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), max(wait, 0.01))

    def _start_due(self) -> float:
        """Start every due head of a queue (up to the concurrency); seconds to the next."""
        now = datetime.now(UTC)
        soonest = float("inf")
        for key, queue in list(self._queues.items()):
            if key in self._in_flight:
                continue
            head = queue[0]
            subscription = self.outbox.subscriptions.get(head.webhook_id)
            if subscription is None:
                self._give_up(head, "the subscription was deleted")
                continue
            if not subscription.enabled:
                continue  # waits until the subscription is enabled again
            due = (head.next_attempt_at - now).total_seconds()
            if due > 0:
                soonest = min(soonest, due)
                continue
            if len(self._in_flight) >= self.settings.webhook_concurrency:
                return 0.05
            self._in_flight[key] = asyncio.create_task(
                self._deliver(key, head, subscription), name=f"webhook-{head.id}"
            )
        return soonest

    def _give_up(self, delivery: Delivery, why: str) -> None:
        self._pop(delivery)
        self.store.update(DELIVERIES, {"id": delivery.id, "status": "failed", "last_error": why})

    async def _deliver(self, key: Key, delivery: Delivery, subscription: Subscription) -> None:
        try:
            attempt = await self.attempt(subscription, delivery)
            self._record(delivery, subscription, attempt)
        except Exception:
            log.exception("webhook delivery %s: unexpected error", delivery.id)
            delivery.next_attempt_at = datetime.now(UTC) + timedelta(
                seconds=self.settings.webhook_retry_max_s
            )
        finally:
            self._in_flight.pop(key, None)
            self.wake()

    def _record(self, delivery: Delivery, subscription: Subscription, attempt: Attempt) -> None:
        now = datetime.now(UTC)
        delivery.attempts += 1
        self.attempts_made += 1
        row: dict[str, Any] = {
            "id": delivery.id,
            "attempts": delivery.attempts,
            "last_attempt_at": now,
            "last_status_code": attempt.status_code,
            "last_error": attempt.error[:1000],
        }
        if attempt.ok:
            row.update(status="delivered", delivered_at=now)
            self._pop(delivery)
            self._succeeded(subscription)
        else:
            log.warning(
                "webhook %s: %s %s (%s) attempt %d failed: %s",
                subscription.id,
                delivery.event_type,
                delivery.message_id,
                subscription.url,
                delivery.attempts,
                attempt.error,
            )
            if now >= delivery.retry_until:
                row["status"] = "failed"  # given up: the next message of the job goes on
                self._pop(delivery)
            else:
                delivery.next_attempt_at = now + timedelta(
                    seconds=backoff_s(
                        delivery.attempts,
                        self.settings.webhook_retry_base_s,
                        self.settings.webhook_retry_max_s,
                    )
                )
                row["next_attempt_at"] = delivery.next_attempt_at
            self._failed(subscription, attempt)
        self.store.update(DELIVERIES, row)

    def _succeeded(self, subscription: Subscription) -> None:
        if subscription.consecutive_failures or subscription.failing:
            subscription.consecutive_failures = 0
            subscription.failing = False
            self.store.update(
                WEBHOOKS, {"id": subscription.id, "consecutive_failures": 0, "failing": False}
            )

    def _failed(self, subscription: Subscription, attempt: Attempt) -> None:
        subscription.consecutive_failures += 1
        row: dict[str, Any] = {
            "id": subscription.id,
            "consecutive_failures": subscription.consecutive_failures,
        }
        if (
            subscription.consecutive_failures >= self.settings.webhook_failing_after
            and not subscription.failing
        ):
            subscription.failing = True
            row["failing"] = True
            text = (
                f"webhook {subscription.id} ({subscription.url}) is failing: "
                f"{subscription.consecutive_failures} attempts in a row failed "
                f"(last: {attempt.error}); its deliveries are retried"
            )
            alert = asyncio.ensure_future(self.raise_alert(text))
            self._background.add(alert)
            alert.add_done_callback(self._background.discard)
        self.store.update(WEBHOOKS, row)

    # ------------------------------------------------------------ one attempt

    async def attempt(self, subscription: Subscription, delivery: Delivery) -> Attempt:
        """POST the delivery once, signed; never raises for the receiver's failures."""
        assert self._client is not None, "start() first"
        limit_s = self.settings.webhook_timeout_s
        cap = self.settings.webhook_max_response_bytes
        try:
            async with asyncio.timeout(limit_s):
                await urls.check_async(subscription.url, self.settings.webhook_allow_private)
                headers = signing.headers(
                    subscription.secret, delivery.message_id, int(time.time()), delivery.body
                )
                async with self._client.stream(
                    "POST", subscription.url, content=delivery.body.encode(), headers=headers
                ) as response:
                    size = 0
                    async for chunk in response.aiter_raw():
                        size += len(chunk)
                        if size > cap:
                            return Attempt(
                                False,
                                response.status_code,
                                f"the answer is larger than {cap} bytes (not read further)",
                            )
                    if 200 <= response.status_code < 300:
                        return Attempt(True, response.status_code)
                    return Attempt(False, response.status_code, f"HTTP {response.status_code}")
        except TimeoutError:
            return Attempt(False, None, f"no complete answer within {limit_s:g} s")
        except urls.BadUrl as exc:
            return Attempt(False, None, f"refused: {exc}")
        except httpx.HTTPError as exc:
            return Attempt(False, None, f"{type(exc).__name__}: {exc}".rstrip(": "))
