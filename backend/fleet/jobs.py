"""Transport jobs in memory (paper 3.3.2): the open jobs, the waiting queue, the history.

`JobBook` owns every job that is queued, assigned or running, and the most recently ended
ones. `JobBook.transition` is the one place a job changes status: it keeps the queue (in
dispatch order) and the robot -> active job index right, and records the change in the
store. Only the fleet hub's owner task calls it; nothing here waits for the database.
"""

from __future__ import annotations

import bisect
import itertools
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from backend.db.models import JobEventRow, JobRow
from backend.fleet.dispatcher import WaitingJob
from backend.fleet.milestones import Milestone
from backend.fleet.store import Store
from backend.schemas.job import Job, JobSummary
from backend.states import ACTIVE_ON_ROBOT, JobStatus

JOBS = JobRow.__table__
EVENTS = JobEventRow.__table__
# A repeated Idempotency-Key returns the first job for at least this long (then the
# database still has it; only the in-memory index forgets it).
IDEMPOTENCY_MEMORY = timedelta(hours=24)
OrderKey = Callable[[WaitingJob], Any]


class NotFound(LookupError):
    pass


class Conflict(RuntimeError):
    pass


@dataclass(slots=True)
class JobEventRecord:
    """One entry of a job's history (a row of `job_events`)."""

    seq: int
    kind: str
    ts: datetime
    phase: str | None = None
    reason: str | None = None
    detail: str = ""
    robot_id: str | None = None
    robot_event_seq: int | None = None


@dataclass(slots=True)
class JobRecord:
    """A job as the hub holds it (a row of `jobs` and its events)."""

    id: int
    source: str
    destination: str
    source_floor: int | None
    destination_floor: int | None
    floors: list[int]
    priority: int
    external_ref: str | None
    note: str
    idempotency_key: str | None
    status: JobStatus
    created_by: str
    created_at: datetime
    updated_at: datetime
    robot_id: str | None = None
    phase: str | None = None
    map_version: int | None = None
    reason: str | None = None
    assign_acked: bool = False
    cancel_requested: bool = False
    picked_up_at: datetime | None = None
    picked_up_station: str | None = None
    delivered_at: datetime | None = None
    delivered_station: str | None = None
    # Why a queued job is passed over by dispatch (an elevator on its route is out of
    # service); derived from the cars' service state, not stored.
    waiting_for: str | None = None
    # Live estimates (backend.fleet.eta), not stored: None once passed or unknown.
    eta_pickup: datetime | None = None
    eta_delivery: datetime | None = None
    events: list[JobEventRecord] = field(default_factory=list)
    robot_seqs: set[int] = field(default_factory=set)  # robot event seqs already applied

    MUTABLE = (
        "status",
        "robot_id",
        "phase",
        "map_version",
        "reason",
        "assign_acked",
        "cancel_requested",
        "updated_at",
        "picked_up_at",
        "picked_up_station",
        "delivered_at",
        "delivered_station",
    )

    @property
    def ended(self) -> bool:
        return self.status.ended

    def row(self) -> dict[str, Any]:
        """All columns of its `jobs` row."""
        return {
            "id": self.id,
            "source": self.source,
            "destination": self.destination,
            "source_floor": self.source_floor,
            "destination_floor": self.destination_floor,
            "floors": list(self.floors),
            "priority": self.priority,
            "external_ref": self.external_ref,
            "note": self.note,
            "idempotency_key": self.idempotency_key,
            "created_by": self.created_by,
            "created_at": self.created_at,
            **self.changes(),
        }

    def changes(self) -> dict[str, Any]:
        """The columns that change during its life, keyed by id."""
        values = {name: getattr(self, name) for name in self.MUTABLE}
        values["status"] = self.status.value
        return {"id": self.id, **values}

    @property
    def last_event(self) -> JobEventRecord | None:
        return self.events[-1] if self.events else None

    def view(self) -> Job:
        return Job.model_validate(self, from_attributes=True)

    def summary(self) -> JobSummary:
        return JobSummary.model_validate(self, from_attributes=True)

    @classmethod
    def from_row(cls, row: JobRow) -> JobRecord:
        events = [
            JobEventRecord(
                seq=e.seq,
                kind=e.kind,
                ts=e.ts,
                phase=e.phase,
                reason=e.reason,
                detail=e.detail,
                robot_id=e.robot_id,
                robot_event_seq=e.robot_event_seq,
            )
            for e in row.events
        ]
        return cls(
            id=row.id,
            source=row.source,
            destination=row.destination,
            source_floor=row.source_floor,
            destination_floor=row.destination_floor,
            floors=list(row.floors or []),
            priority=row.priority,
            external_ref=row.external_ref,
            note=row.note,
            idempotency_key=row.idempotency_key,
            status=JobStatus(row.status),
            created_by=row.created_by,
            created_at=row.created_at,
            updated_at=row.updated_at,
            robot_id=row.robot_id,
            phase=row.phase,
            map_version=row.map_version,
            reason=row.reason,
            assign_acked=row.assign_acked,
            cancel_requested=row.cancel_requested,
            picked_up_at=row.picked_up_at,
            picked_up_station=row.picked_up_station,
            delivered_at=row.delivered_at,
            delivered_station=row.delivered_station,
            events=events,
            robot_seqs={e.robot_event_seq for e in events if e.robot_event_seq is not None},
        )


class JobBook:
    """Open jobs, the queue in dispatch order, and the recently ended jobs."""

    def __init__(self, store: Store, order: OrderKey, keep_ended: int = 1000) -> None:
        self.store = store
        self.order = order
        self.keep_ended = keep_ended
        self.open: dict[int, JobRecord] = {}
        self.ended: OrderedDict[int, JobRecord] = OrderedDict()  # oldest end first
        self._queue: list[tuple[Any, int]] = []  # (order key, job id), sorted
        self._by_key: dict[str, int] = {}
        self._by_robot: dict[str, int] = {}
        self._ids = itertools.count(1)
        self.on_change: Callable[[JobRecord], None] = lambda job: None
        # A step of the job's life a LIMS hears of (webhooks): created, assigned,
        # picked_up, delivered, completed, failed, cancelled.
        self.on_step: Callable[[JobRecord, str], None] = lambda job, step: None

    # ------------------------------------------------------------ loading

    def load(self, session: Session, recent: int = 50) -> None:
        """Read the open jobs, the last `recent` ended ones and the recent idempotency keys."""
        self._ids = itertools.count((session.scalar(select(func.max(JobRow.id))) or 0) + 1)
        active = [s.value for s in JobStatus if not s.ended]
        for row in session.scalars(
            select(JobRow).where(JobRow.status.in_(active)).options(selectinload(JobRow.events))
        ):
            self._index(JobRecord.from_row(row))
        ended = session.scalars(
            select(JobRow)
            .where(JobRow.status.not_in(active))
            .order_by(JobRow.updated_at.desc())
            .limit(recent)
            .options(selectinload(JobRow.events))
        ).all()
        for row in reversed(ended):
            self._index(JobRecord.from_row(row))
        since = datetime.now(UTC) - IDEMPOTENCY_MEMORY
        for key, job_id in session.execute(
            select(JobRow.idempotency_key, JobRow.id)
            .where(JobRow.idempotency_key.is_not(None))
            .where(JobRow.created_at >= since)
        ):
            self._by_key[key] = job_id

    def load_one(self, session: Session, job_id: int) -> None:
        """Bring an ended job back into memory (a robot still carries its plate)."""
        if self.get(job_id) is not None:
            return
        row = session.get(JobRow, job_id, options=[selectinload(JobRow.events)])
        if row is not None:
            self._index(JobRecord.from_row(row))

    def _index(self, job: JobRecord) -> None:
        if job.ended:
            self._remember_ended(job)
            return
        self.open[job.id] = job
        if job.status == JobStatus.queued:
            self._enqueue(job)
        elif job.robot_id:
            self._by_robot[job.robot_id] = job.id
        if job.idempotency_key:
            self._by_key[job.idempotency_key] = job.id

    # ------------------------------------------------------------ reading

    def get(self, job_id: int) -> JobRecord | None:
        return self.open.get(job_id) or self.ended.get(job_id)

    def require(self, job_id: int) -> JobRecord:
        job = self.get(job_id)
        if job is None:
            raise NotFound(job_id)
        return job

    def by_idempotency_key(self, key: str) -> int | None:
        return self._by_key.get(key)

    def active_of(self, robot_id: str) -> JobRecord | None:
        """The job assigned to or running on `robot_id`, if any."""
        job_id = self._by_robot.get(robot_id)
        return self.open.get(job_id) if job_id is not None else None

    def on_robots(self) -> list[JobRecord]:
        """The jobs assigned to or running on a robot."""
        return [self.open[job_id] for job_id in self._by_robot.values()]

    def queued(self, limit: int) -> list[JobRecord]:
        """The first `limit` queued jobs in dispatch order."""
        return [self.open[job_id] for _, job_id in itertools.islice(self._queue, limit)]

    def waiting(
        self, limit: int, ready: Callable[[JobRecord], bool] = lambda job: True
    ) -> list[WaitingJob]:
        """The first `limit` queued jobs in dispatch order that are `ready` (the others are
        passed over, keeping their place)."""
        jobs = (self.open[job_id] for _, job_id in self._queue)
        return [
            WaitingJob(job.id, job.priority, job.created_at)
            for job in itertools.islice(filter(ready, jobs), limit)
        ]

    def queued_count(self) -> int:
        return len(self._queue)

    def recent_ended(self, limit: int) -> list[JobRecord]:
        """The last `limit` jobs that ended, newest first."""
        return list(itertools.islice(reversed(self.ended.values()), limit))

    # ------------------------------------------------------------ changing

    def create(
        self,
        *,
        source: str,
        destination: str,
        floors: tuple[int, int],
        priority: int,
        external_ref: str | None,
        note: str,
        idempotency_key: str | None,
        created_by: str,
    ) -> JobRecord:
        """A new queued job with its `created` event, recorded in the store."""
        now = datetime.now(UTC)
        job = JobRecord(
            id=next(self._ids),
            source=source,
            destination=destination,
            source_floor=floors[0],
            destination_floor=floors[1],
            floors=list(dict.fromkeys(floors)),
            priority=priority,
            external_ref=external_ref,
            note=note,
            idempotency_key=idempotency_key or None,
            status=JobStatus.queued,
            created_by=created_by,
            created_at=now,
            updated_at=now,
        )
        self.store.insert(JOBS, job.row())
        self._index(job)
        self.add_event(job, "created", detail=f"by {created_by}")
        self.on_step(job, "created")
        return job

    def transition(self, job: JobRecord, new: JobStatus, reason: str | None = None) -> None:
        """Move `job` to status `new` (allowed transitions only, `states.py`)."""
        if not job.status.can_become(new):
            raise Conflict(f"job {job.id}: {job.status} cannot become {new}")
        old = job.status
        job.status = new
        if reason is not None:
            job.reason = reason
        if old == JobStatus.queued:
            self._dequeue(job)
        if old in ACTIVE_ON_ROBOT and job.robot_id and self._by_robot.get(job.robot_id) == job.id:
            del self._by_robot[job.robot_id]
        if new == JobStatus.queued:
            job.robot_id = None
            self._enqueue(job)
        elif new in ACTIVE_ON_ROBOT:
            assert job.robot_id is not None, "assign a robot before the job leaves the queue"
            self._by_robot[job.robot_id] = job.id
        elif new.ended:
            job.eta_pickup = job.eta_delivery = None
            del self.open[job.id]
            self._remember_ended(job)
        self.changed(job)
        if new == JobStatus.assigned or new.ended:
            self.on_step(job, new.value)

    def assign(self, job: JobRecord, robot_id: str, map_version: int) -> None:
        job.robot_id = robot_id
        job.map_version = map_version
        job.assign_acked = False
        self.transition(job, JobStatus.assigned)

    def reach(self, job: JobRecord, milestone: Milestone) -> None:
        """Record that the plate was picked up at the source or delivered at the destination
        (now), as a `picked_up` / `delivered` entry of the job's history."""
        now = datetime.now(UTC)
        if milestone == "picked_up":
            job.picked_up_at, job.picked_up_station = now, job.source
            job.eta_pickup = None
            station = job.source
        else:
            job.delivered_at, job.delivered_station = now, job.destination
            job.eta_pickup = job.eta_delivery = None
            station = job.destination
        self.add_event(job, milestone, detail=f"at {station}")
        self.on_step(job, milestone)

    def changed(self, job: JobRecord) -> None:
        """Record the job's changed fields (status, robot, phase, flags) and publish it."""
        job.updated_at = datetime.now(UTC)
        self.store.update(JOBS, job.changes())
        self.on_change(job)

    def add_event(
        self,
        job: JobRecord,
        kind: str,
        *,
        phase: str | None = None,
        reason: str | None = None,
        detail: str = "",
        robot_id: str | None = None,
        robot_event_seq: int | None = None,
    ) -> JobEventRecord:
        """Append an entry to the job's history (recorded; the job is published)."""
        event = JobEventRecord(
            seq=(job.events[-1].seq if job.events else 0) + 1,
            kind=kind,
            ts=datetime.now(UTC),
            phase=phase,
            reason=reason,
            detail=detail,
            robot_id=robot_id or job.robot_id,
            robot_event_seq=robot_event_seq,
        )
        job.events.append(event)
        if robot_event_seq is not None:
            job.robot_seqs.add(robot_event_seq)
        self.store.insert(
            EVENTS,
            {
                "job_id": job.id,
                "seq": event.seq,
                "robot_event_seq": robot_event_seq,
                "robot_id": event.robot_id,
                "kind": kind,
                "phase": phase,
                "reason": reason,
                "detail": detail,
                "ts": event.ts,
            },
        )
        self.changed(job)
        return event

    def next_robot_event_seq(self, job: JobRecord) -> int:
        """The first robot event seq not used by this job yet."""
        return max(job.robot_seqs, default=0) + 1

    # ------------------------------------------------------------ queue

    def _key(self, job: JobRecord) -> tuple[Any, int]:
        return (self.order(WaitingJob(job.id, job.priority, job.created_at)), job.id)

    def _enqueue(self, job: JobRecord) -> None:
        bisect.insort(self._queue, self._key(job))

    def _dequeue(self, job: JobRecord) -> None:
        key = self._key(job)
        at = bisect.bisect_left(self._queue, key)
        if at < len(self._queue) and self._queue[at] == key:
            del self._queue[at]

    def _remember_ended(self, job: JobRecord) -> None:
        self.ended[job.id] = job
        self.ended.move_to_end(job.id)
        while len(self.ended) > self.keep_ended:
            self.ended.popitem(last=False)

    def __iter__(self) -> Iterator[JobRecord]:
        return iter(self.open.values())
