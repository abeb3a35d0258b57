"""The webhook sender: delivers the outbox from a thread and event loop of its own.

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
import concurrent.futures
import contextlib
import heapq
import logging
import random
import threading
import time
from collections.abc import Callable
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


class TokenBucket:
    """At most `rate` takes a second on average, bursts of up to `rate`."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.tokens = rate
        self.at = time.monotonic()

    def take(self, now: float) -> float:
        """Take one (0.0), or the seconds until one is there (nothing taken)."""
        self.tokens = min(self.rate, self.tokens + (now - self.at) * self.rate)
        self.at = now
        if self.tokens >= 1:
            self.tokens -= 1
            return 0.0
        return (1 - self.tokens) / self.rate


class WebhookSender:
    """Delivers pending outbox rows on a thread and event loop of its own.

    `start` in the lifespan, `stop` before the store stops. Receivers that are slow or down
    cost the sender's loop, never the hub's: the only things the two share are the store
    (thread-safe) and the outbox's subscriptions (replaced whole, never changed in place by
    the hub). `wake` and `requeue` may be called from the hub's loop.
    """

    def __init__(
        self,
        settings: Settings,
        sessions: sessionmaker[Session],
        store: Store,
        outbox: Outbox,
        raise_alert: Callable[[str], None],
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        self.settings = settings
        self.sessions = sessions
        self.store = store
        self.outbox = outbox
        self.raise_alert = raise_alert  # thread-safe: called on the sender's thread
        self._transport = transport
        self._client: httpx.AsyncClient | None = None
        self._queues: dict[Key, list[Delivery]] = {}
        self._known: set[int] = set()
        self._in_flight: dict[Key, asyncio.Task[None]] = {}
        self._due: list[tuple[datetime, int, Key]] = []  # heads of queues: (when, id, key)
        self._last_id = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._fresh = False  # new outbox rows may be committed: read them
        self._rate = TokenBucket(settings.webhook_max_attempts_per_s)
        self._task: asyncio.Task[None] | None = None
        self._thread: threading.Thread | None = None
        self._started: concurrent.futures.Future[None] = concurrent.futures.Future()
        self.attempts_made = 0

    # ------------------------------------------------------------ lifecycle (hub's loop)

    async def start(self) -> None:
        """Start the sender's thread; returns once it has read the pending outbox."""
        self._thread = threading.Thread(target=self._thread_main, name="webhook-sender")
        self._thread.daemon = True
        self._thread.start()
        # Shielded: a cancelled start must not cancel `_started` under the thread's feet.
        await asyncio.shield(asyncio.wrap_future(self._started))

    async def stop(self) -> None:
        """Stop sending (attempts in flight are cut off; they are retried after a restart).

        Also right after a `start()` that was cancelled: the thread's start is waited for,
        so no sender is left running."""
        if self._thread is None:
            return
        # A start that failed ended its thread; one under way is waited for.
        await asyncio.to_thread(concurrent.futures.wait, [self._started], 10.0)
        loop, task = self._loop, self._task
        if loop is not None and task is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(task.cancel)
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 10.0)
            self._thread = None

    def wake(self) -> None:
        """New rows were committed: read them now (from any thread)."""
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):  # closing meanwhile
                loop.call_soon_threadsafe(self._wake_fresh)

    def pending(self) -> int:
        """Deliveries waiting to be sent or retried."""
        return len(self._known)

    async def requeue(self, delivery_id: int) -> None:
        """Send a delivery again that was set back to pending (redeliver)."""
        assert self._loop is not None, "start() first"
        done = asyncio.run_coroutine_threadsafe(self._requeue(delivery_id), self._loop)
        await asyncio.wrap_future(done)

    # ------------------------------------------------------------ the sender's thread

    def _thread_main(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # never started: tell start()
            if not self._started.done():
                self._started.set_exception(exc)
            else:
                log.exception("the webhook sender stopped")

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self._client = httpx.AsyncClient(
            timeout=httpx.Timeout(self.settings.webhook_timeout_s),
            follow_redirects=False,  # a redirect could lead anywhere: it is a failed attempt
            transport=self._transport,
            limits=httpx.Limits(max_connections=self.settings.webhook_concurrency),
            trust_env=False,
        )
        try:
            await self._load_new()
            self._task = asyncio.create_task(self._run(), name="webhook-sender")
            self._started.set_result(None)
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        finally:
            flying = list(self._in_flight.values())
            for task in flying:
                task.cancel()
            await asyncio.gather(*flying, return_exceptions=True)
            await self._client.aclose()

    def _wake_fresh(self) -> None:
        self._fresh = True
        self._kick()

    def _kick(self) -> None:
        if self._wake is not None:
            self._wake.set()

    async def _requeue(self, delivery_id: int) -> None:
        rows = await asyncio.to_thread(self._read, DELIVERIES.c.id == delivery_id)
        for delivery in rows:
            self._forget(delivery.id)
            self._add(delivery)
        self._kick()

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
            self._wake_fresh()  # more to read

    def _add(self, delivery: Delivery) -> None:
        if delivery.id in self._known:
            return
        self._known.add(delivery.id)
        queue = self._queues.setdefault(delivery.key, [])
        bisect.insort(queue, delivery)
        if queue[0] is delivery:
            self._schedule(delivery.key)

    def _forget(self, delivery_id: int) -> None:
        """Take a delivery out of its queue (unless it is being sent right now)."""
        for key, queue in list(self._queues.items()):
            if key in self._in_flight or all(d.id != delivery_id for d in queue):
                continue
            queue[:] = [d for d in queue if d.id != delivery_id]
            self._known.discard(delivery_id)
            if queue:
                self._schedule(key)
            else:
                del self._queues[key]

    def _pop(self, delivery: Delivery) -> None:
        """The queue's head is done (delivered or given up); the next one is due."""
        queue = self._queues.get(delivery.key, [])
        if queue and queue[0].id == delivery.id:
            queue.pop(0)
        if not queue:
            self._queues.pop(delivery.key, None)
        self._known.discard(delivery.id)
        self._schedule(delivery.key)

    def _schedule(self, key: Key) -> None:
        """Put the queue's head on the timetable (stale entries are skipped when met)."""
        queue = self._queues.get(key)
        if queue and key not in self._in_flight:
            heapq.heappush(self._due, (queue[0].next_attempt_at, queue[0].id, key))

    # ------------------------------------------------------------ the loop

    async def _run(self) -> None:
        assert self._wake is not None
        poll = self.settings.webhook_poll_s
        last_read = time.monotonic()
        while True:
            self._wake.clear()
            if self._fresh or time.monotonic() - last_read >= poll:
                self._fresh = False
                last_read = time.monotonic()
                try:
                    await self._load_new()
                except Exception:
                    log.exception("reading the webhook outbox failed; trying again")
            wait = min(poll, self._start_due())
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), max(wait, 0.01))

    def _start_due(self) -> float:
        """Start the due heads of queues (up to the concurrency); seconds to the next one.

        The timetable is a heap of queue heads: a thousand deliveries waiting for their
        retry cost nothing until one is due.
        """
        poll = self.settings.webhook_poll_s
        while self._due:
            when, delivery_id, key = self._due[0]
            queue = self._queues.get(key)
            head = queue[0] if queue else None
            if (
                head is None
                or head.id != delivery_id
                or head.next_attempt_at != when
                or key in self._in_flight
            ):
                heapq.heappop(self._due)  # stale: the queue moved on meanwhile
                continue
            now = datetime.now(UTC)
            if when > now:
                return (when - now).total_seconds()
            if len(self._in_flight) >= self.settings.webhook_concurrency:
                return poll  # a finishing delivery wakes the loop
            pause = self._rate.take(time.monotonic())
            if pause > 0:
                return pause  # the sender's share of the loop stays small
            heapq.heappop(self._due)
            subscription = self.outbox.subscriptions.get(head.webhook_id)
            if subscription is None:
                self._give_up(head, "the subscription was deleted")
                continue
            if not subscription.enabled:
                head.next_attempt_at = now + timedelta(seconds=poll)  # waits until enabled
                self._schedule(key)
                continue
            self._in_flight[key] = asyncio.create_task(
                self._deliver(key, head, subscription), name=f"webhook-{head.id}"
            )
        return poll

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
            self._schedule(key)  # the same delivery's retry, or the next of the queue
            self._kick()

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
            given_up = now >= delivery.retry_until
            # Every attempt is in the delivery log; the server log tells when a subscription
            # starts failing and what is given up, not each of a thousand retries.
            log.log(
                logging.WARNING
                if not subscription.consecutive_failures or given_up
                else logging.DEBUG,
                "webhook %s: %s %s (%s) attempt %d failed%s: %s",
                subscription.id,
                delivery.event_type,
                delivery.message_id,
                subscription.url,
                delivery.attempts,
                ", given up" if given_up else "",
                attempt.error,
            )
            if given_up:
                row["status"] = "failed"  # the next message of the job goes on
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
            log.warning(
                "webhook %s (%s) delivers again after %d failed attempts",
                subscription.id,
                subscription.url,
                subscription.consecutive_failures,
            )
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
            self.raise_alert(text)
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
