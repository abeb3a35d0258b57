"""Alerts staff must see until acknowledged: failed jobs, disconnects, low batteries, leases.

`AlertBook` keeps the unacknowledged alerts in memory (the snapshot and the job-failure rule
need them) and records every change in the store.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import AlertRow
from backend.fleet.store import Store
from backend.schemas.admin import Alert

ALERTS = AlertRow.__table__


@dataclass(slots=True)
class AlertRecord:
    id: int
    kind: str
    message: str
    created_at: datetime
    robot_id: str | None = None
    job_id: int | None = None
    acknowledged_at: datetime | None = None
    acknowledged_by: str | None = None

    def row(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "kind": self.kind,
            "message": self.message,
            "robot_id": self.robot_id,
            "job_id": self.job_id,
            "created_at": self.created_at,
            "acknowledged_at": self.acknowledged_at,
            "acknowledged_by": self.acknowledged_by,
        }

    def view(self) -> Alert:
        return Alert.model_validate(self, from_attributes=True)


def job_alert_message(job_id: int, what: str, reason: str | None, detail: str | None) -> str:
    """`job 7 failed (arm_failure): gripper fault`: the reason and the detail, each said once.

    Robots' details often repeat the reason as a prefix (`arm_failure: gripper fault`).
    """
    reason = (reason or "").strip()
    detail = (detail or "").strip()
    if reason and detail.startswith(reason):
        detail = detail[len(reason) :].lstrip(" :-").strip()
    head = f"job {job_id} {what}" + (f" ({reason})" if reason else "")
    return f"{head}: {detail}" if detail else head


class AlertBook:
    """The unacknowledged alerts; raising and acknowledging them."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self.active: dict[int, AlertRecord] = {}
        self._ids = itertools.count(1)
        self.on_change: Callable[[AlertRecord], None] = lambda alert: None
        self.on_raised: Callable[[AlertRecord], None] = lambda alert: None  # a new one

    def load(self, session: Session) -> None:
        self._ids = itertools.count((session.scalar(select(func.max(AlertRow.id))) or 0) + 1)
        for row in session.scalars(select(AlertRow).where(AlertRow.acknowledged_at.is_(None))):
            self.active[row.id] = AlertRecord(
                id=row.id,
                kind=row.kind,
                message=row.message,
                created_at=row.created_at,
                robot_id=row.robot_id,
                job_id=row.job_id,
            )

    def raise_(
        self, kind: str, message: str, robot_id: str | None = None, job_id: int | None = None
    ) -> AlertRecord:
        alert = AlertRecord(
            id=next(self._ids),
            kind=kind,
            message=message,
            created_at=datetime.now(UTC),
            robot_id=robot_id,
            job_id=job_id,
        )
        self.active[alert.id] = alert
        self.store.insert(ALERTS, alert.row())
        self.on_change(alert)
        self.on_raised(alert)
        return alert

    def raise_once(
        self, kind: str, message: str, robot_id: str | None = None, job_id: int | None = None
    ) -> AlertRecord:
        """Raise an alert unless one of the same kind and message is still unacknowledged
        (e.g. `landmark 2117 seen but not in the map version 3`, reported by every robot
        driving under it); returns the alert that stands."""
        for alert in self.active.values():
            if alert.kind == kind and alert.message == message:
                return alert
        return self.raise_(kind, message, robot_id, job_id)

    def job_failed(self, job_id: int, kind: str, message: str, robot_id: str | None) -> AlertRecord:
        """The one alert of a job's failure.

        A robot reports a problem (`job_problem` alert) and, after driving home, `failed`: the
        earliest still unacknowledged problem alert of the job becomes the failure alert (same
        id and time, so browsers replace it) instead of a second alert about the same failure.
        """
        problem = min(
            (a for a in self.active.values() if a.job_id == job_id and a.kind == "job_problem"),
            key=lambda a: a.id,
            default=None,
        )
        if problem is None:
            return self.raise_(kind, message, robot_id, job_id)
        problem.kind = kind
        problem.message = message
        problem.robot_id = robot_id or problem.robot_id
        self.store.update(
            ALERTS,
            {
                "id": problem.id,
                "kind": kind,
                "message": message,
                "robot_id": problem.robot_id,
            },
        )
        self.on_change(problem)
        return problem

    def acknowledge(self, alert_id: int, by: str) -> AlertRecord | None:
        """Acknowledge an active alert; None when it is not active (unknown or done)."""
        alert = self.active.pop(alert_id, None)
        if alert is None:
            return None
        alert.acknowledged_at = datetime.now(UTC)
        alert.acknowledged_by = by
        self.store.update(
            ALERTS,
            {"id": alert.id, "acknowledged_at": alert.acknowledged_at, "acknowledged_by": by},
        )
        self.on_change(alert)
        return alert
