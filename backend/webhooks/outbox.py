"""The webhook outbox on the fleet hub: a job's steps become rows of `webhook_deliveries`.

`JobBook.on_step` calls `Outbox.job_step` on the hub's owner task while the step's job
change is being recorded; the rows go into the same store batch, hence the same
transaction (the hub runs each command inside `Store.atomic`). Nothing here waits: the
subscriptions are in memory, the message body is rendered once for all of them.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import TYPE_CHECKING, Any, Literal, get_args

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import WebhookDeliveryRow, WebhookRow
from backend.fleet.store import Store
from backend.webhooks.signing import new_message_id

if TYPE_CHECKING:
    from backend.fleet.jobs import JobRecord
    from backend.schemas.admin import Alert
    from backend.schemas.robot import Robot

DELIVERIES = WebhookDeliveryRow.__table__
WEBHOOKS = WebhookRow.__table__

EventType = Literal[
    "job.created",
    "job.assigned",
    "job.picked_up",
    "job.delivered",
    "job.completed",
    "job.failed",
    "job.cancelled",
    "job.eta_changed",
    "robot.disconnected",
    "alert.raised",
]
EVENT_TYPES: tuple[str, ...] = get_args(EventType)
TEST_EVENT = "webhook.test"  # sent by "send test event" only; nobody subscribes to it


@dataclass(slots=True)
class Subscription:
    """A webhook as the outbox and the sender hold it."""

    id: int
    url: str
    events: frozenset[str]
    external_ref_prefix: str | None
    secret: str
    enabled: bool = True
    failing: bool = False
    consecutive_failures: int = 0

    def wants(self, event_type: str, external_ref: str | None, of_a_job: bool = True) -> bool:
        """True if this subscription is sent `event_type`; the `external_ref_prefix` filter
        applies to what is about a job (the job's `external_ref`), not to robot events or
        alerts of no job."""
        if not self.enabled or event_type not in self.events:
            return False
        prefix = self.external_ref_prefix
        return not prefix or not of_a_job or (external_ref or "").startswith(prefix)

    @classmethod
    def of(cls, row: WebhookRow) -> Subscription:
        return cls(
            id=row.id,
            url=row.url,
            events=frozenset(row.events),
            external_ref_prefix=row.external_ref_prefix,
            secret=row.secret,
            enabled=row.enabled,
            failing=row.failing,
            consecutive_failures=row.consecutive_failures,
        )


def read_subscriptions(session: Session) -> dict[int, Subscription]:
    """Every subscription in the database, by id."""
    return {row.id: Subscription.of(row) for row in session.scalars(select(WebhookRow))}


def message_body(event_type: str, data_json: str, at: datetime) -> str:
    """A Standard Webhooks payload: `{"type", "timestamp", "data"}` (`data_json` is JSON)."""
    return (
        '{"type":'
        + json.dumps(event_type)
        + ',"timestamp":'
        + json.dumps(at.isoformat())
        + ',"data":'
        + data_json
        + "}"
    )


class Outbox:
    """Subscriptions in memory; records outbox rows for the steps they want."""

    def __init__(self, store: Store, retry_window_s: float = 25 * 3600.0) -> None:
        self.store = store
        self.retry_window = timedelta(seconds=retry_window_s)
        self.subscriptions: dict[int, Subscription] = {}
        self.on_recorded: Callable[[], None] = lambda: None  # the sender wakes up

    def load(self, session: Session) -> None:
        self.subscriptions = read_subscriptions(session)

    def job_step(self, job: JobRecord, step: str) -> None:
        """Record a `job.<step>` message for every subscription that wants it."""
        event_type = f"job.{step}"
        if not any(s.wants(event_type, job.external_ref) for s in self.subscriptions.values()):
            return  # nobody listens: no rendering
        self._fan_out(
            event_type, job.summary().model_dump_json(), job.id, job.external_ref, of_a_job=True
        )

    def robot_disconnected(self, robot: Robot) -> None:
        """Record a `robot.disconnected` message (data: the Robot) for those who want it."""
        self._fan_out("robot.disconnected", robot.model_dump_json(), None, None, of_a_job=False)

    def alert_raised(self, alert: Alert, external_ref: str | None) -> None:
        """Record an `alert.raised` message (data: the Alert); one of a job goes in that
        job's order and through the job's `external_ref` filter."""
        self._fan_out(
            "alert.raised",
            alert.model_dump_json(),
            alert.job_id,
            external_ref,
            of_a_job=alert.job_id is not None,
        )

    def _fan_out(
        self,
        event_type: str,
        data_json: str,
        job_id: int | None,
        external_ref: str | None,
        of_a_job: bool,
    ) -> None:
        wanted = [
            s for s in self.subscriptions.values() if s.wants(event_type, external_ref, of_a_job)
        ]
        if not wanted:
            return
        now = datetime.now(UTC)
        body = message_body(event_type, data_json, now)
        for subscription in wanted:
            self.record(subscription.id, event_type, job_id, body, now)

    def record(
        self, webhook_id: int, event_type: str, job_id: int | None, body: str, now: datetime
    ) -> str:
        """Record one message to one subscription (sent soon); its `webhook-id`."""
        message_id = new_message_id()
        self.store.insert(
            DELIVERIES,
            new_delivery(
                webhook_id, message_id, event_type, job_id, body, now, now + self.retry_window
            ),
        )
        self.on_recorded()
        return message_id


def new_delivery(
    webhook_id: int,
    message_id: str,
    event_type: str,
    job_id: int | None,
    body: str,
    now: datetime,
    retry_until: datetime,
) -> dict[str, Any]:
    """All columns of a new, pending outbox row."""
    return {
        "webhook_id": webhook_id,
        "message_id": message_id,
        "event_type": event_type,
        "job_id": job_id,
        "body": body,
        "status": "pending",
        "attempts": 0,
        "next_attempt_at": now,
        "retry_until": retry_until,
        "last_attempt_at": None,
        "last_status_code": None,
        "last_error": "",
        "delivered_at": None,
        "created_at": now,
    }
