"""The webhook outbox is written with the job change it reports, and read back after a
restart; backoff grows with jitter; the Standard Webhooks signature is the reference one."""

from __future__ import annotations

import asyncio
import base64
import time
from datetime import UTC, datetime
from pathlib import Path

import pytest
from sqlalchemy import func, select
from standardwebhooks import Webhook

from backend.db.migrate import upgrade_head
from backend.db.models import JobRow, WebhookDeliveryRow
from backend.db.session import make_engine, make_session_factory
from backend.webhooks import signing
from backend.webhooks.outbox import DELIVERIES, Outbox, Subscription
from backend.webhooks.sender import backoff_s
from tests.backend.test_store import job_row, running_store


@pytest.fixture
def database(tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    upgrade_head(url)
    return url, make_session_factory(make_engine(url))


def test_records_inside_atomic_commit_in_one_transaction(database) -> None:
    url, sessions = database

    async def scenario() -> None:
        async with running_store(url) as store:
            outbox = Outbox(store)
            outbox.subscriptions = {
                1: Subscription(
                    1, "http://x/", frozenset({"job.created"}), None, signing.new_secret()
                )
            }
            with store.atomic():
                store.insert(JobRow.__table__, job_row(1))
                # The loop runs meanwhile (a block must not wait; this one does, to prove that
                # no half of it is sent): the job row alone must not be committed.
                await asyncio.sleep(0.2)
                outbox.record(1, "job.created", 1, "{}", datetime.now(UTC))
            await store.durable()
            assert store.committed_batches == 1

    asyncio.run(scenario())
    with sessions() as session:
        assert session.scalar(select(func.count()).select_from(JobRow)) == 1
        row = session.scalars(select(WebhookDeliveryRow)).one()
        assert (row.status, row.attempts, row.job_id) == ("pending", 0, 1)
        assert row.message_id.startswith("msg_") and row.retry_until > row.created_at


def test_a_subscription_wants_its_types_and_prefix_only() -> None:
    sub = Subscription(1, "u", frozenset({"job.delivered"}), "LIMS-A/", "whsec_x")
    assert sub.wants("job.delivered", "LIMS-A/42")
    assert not sub.wants("job.delivered", "LIMS-B/42")
    assert not sub.wants("job.delivered", None)
    assert not sub.wants("job.created", "LIMS-A/42")
    sub.enabled = False
    assert not sub.wants("job.delivered", "LIMS-A/42")


def test_backoff_doubles_up_to_the_cap_with_jitter() -> None:
    waits = [[backoff_s(n, 5.0, 3600.0) for _ in range(200)] for n in (1, 2, 3, 20)]
    assert all(2.5 <= w < 5.0 for w in waits[0])
    assert all(5.0 <= w < 10.0 for w in waits[1])
    assert all(10.0 <= w < 20.0 for w in waits[2])
    assert all(1800.0 <= w < 3600.0 for w in waits[3])
    assert len({round(w, 6) for w in waits[0]}) > 100  # jittered, not one value


def test_the_signature_verifies_with_the_standard_webhooks_library() -> None:
    secret = signing.new_secret()
    assert secret.startswith("whsec_") and len(base64.b64decode(secret[6:])) == 24
    body = '{"type":"job.delivered","timestamp":"2026-12-22T04:00:00+00:00","data":{"id":7}}'
    headers = signing.headers(secret, "msg_1", int(time.time()), body)
    assert Webhook(secret).verify(body, headers) == {
        "type": "job.delivered",
        "timestamp": "2026-12-22T04:00:00+00:00",
        "data": {"id": 7},
    }
    headers["webhook-signature"] = signing.signature(secret, "msg_1", int(time.time()), body + " ")
    with pytest.raises(Exception, match="signature"):
        Webhook(secret).verify(body, headers)


def test_deliveries_table_is_in_the_store_order() -> None:
    from backend.fleet.writer import TABLE_ORDER

    names = [t.name for t in TABLE_ORDER]
    assert names.index("job_events") < names.index(DELIVERIES.name)
