"""Tables of the RRC: robots, jobs and their events, map versions, users, API keys, alerts."""

from __future__ import annotations

from datetime import datetime
from typing import Any, ClassVar

from sqlalchemy import JSON, ForeignKey, Index, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.db.base import Base, BigInt, UTCDateTime, utcnow


class RobotRow(Base):
    """A robot of the fleet (paper Table 3) with its last known soft state."""

    __tablename__ = "robots"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(128), default="")
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    ip: Mapped[str | None] = mapped_column(String(64))
    connected: Mapped[bool] = mapped_column(default=False)
    status: Mapped[str] = mapped_column(String(16), default="unknown")
    batteries: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    floor: Mapped[int | None]
    pose: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    current_job_id: Mapped[int | None]  # no FK: jobs already point at robots
    phase: Mapped[str | None] = mapped_column(String(32))
    map_version: Mapped[int | None]
    charger: Mapped[str | None] = mapped_column(String(64))
    last_seen: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # Cargo is state: the plate on board ({"job_id", "station"}), kept across restarts.
    payload: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    elevator: Mapped[str | None] = mapped_column(String(64))  # the car it stands in
    # An operator's pause (the agent holds the robot still; sent again on every reconnect).
    paused: Mapped[bool] = mapped_column(default=False)
    # Taken out of service by an operator (dispatch skips it), why, by whom, since when.
    out_of_service: Mapped[bool] = mapped_column(default=False)
    service_reason: Mapped[str | None] = mapped_column(String(256))
    service_by: Mapped[str | None] = mapped_column(String(128))
    service_since: Mapped[datetime | None] = mapped_column(UTCDateTime)
    # "labfleet" (runs the agent) or "vda5050" (a vendor vehicle behind backend/vda5050):
    # then `vda5050` is {"manufacturer", "serial_number", "interface_name"} and
    # `factsheet` the vehicle's last VDA 5050 factsheet.
    kind: Mapped[str] = mapped_column(String(16), default="labfleet", server_default="labfleet")
    vda5050: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    factsheet: Mapped[dict[str, Any] | None] = mapped_column(JSON)


class JobRow(Base):
    """A transport job: grasp at `source`, place at `destination` (paper 3.3.2)."""

    __tablename__ = "jobs"
    __table_args__ = (
        Index("ix_jobs_status_priority", "status", "priority", "created_at"),
        Index("ix_jobs_status_id", "status", "id"),
    )

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    source: Mapped[str] = mapped_column(String(64))
    destination: Mapped[str] = mapped_column(String(64))
    source_floor: Mapped[int | None]
    destination_floor: Mapped[int | None]
    floors: Mapped[list[int]] = mapped_column(JSON, default=list)
    priority: Mapped[int] = mapped_column(default=0)
    external_ref: Mapped[str | None] = mapped_column(String(256), index=True)
    note: Mapped[str] = mapped_column(Text, default="")
    idempotency_key: Mapped[str | None] = mapped_column(String(256), unique=True)
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    robot_id: Mapped[str | None] = mapped_column(
        ForeignKey("robots.id", ondelete="SET NULL"), index=True
    )
    phase: Mapped[str | None] = mapped_column(String(32))
    map_version: Mapped[int | None]
    reason: Mapped[str | None] = mapped_column(String(64))
    assign_acked: Mapped[bool] = mapped_column(default=False)
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)
    # Milestones (backend.fleet.milestones): the plate left its source, reached its
    # destination; `completed` comes later, when the robot is back on its charger.
    picked_up_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    picked_up_station: Mapped[str | None] = mapped_column(String(64))
    delivered_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    delivered_station: Mapped[str | None] = mapped_column(String(64))

    events: Mapped[list[JobEventRow]] = relationship(
        back_populates="job", order_by="JobEventRow.seq", cascade="all, delete-orphan"
    )


class JobEventRow(Base):
    """One entry of a job's history; `robot_event_seq` makes robot events idempotent."""

    __tablename__ = "job_events"
    __table_args__ = (
        UniqueConstraint("job_id", "seq"),
        UniqueConstraint("job_id", "robot_event_seq"),
        Index("ix_job_events_robot_id_ts", "robot_id", "ts"),
    )

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    seq: Mapped[int]
    robot_event_seq: Mapped[int | None]
    robot_id: Mapped[str | None] = mapped_column(String(32), index=True)
    kind: Mapped[str] = mapped_column(String(32))
    phase: Mapped[str | None] = mapped_column(String(32))
    reason: Mapped[str | None] = mapped_column(String(64))
    detail: Mapped[str] = mapped_column(Text, default="")
    ts: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    job: Mapped[JobRow] = relationship(back_populates="events")


class MapVersionRow(Base):
    """One saved version of the building map; versions only grow."""

    __tablename__ = "map_versions"

    version: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=False)
    building: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_by: Mapped[str] = mapped_column(String(128), default="")
    note: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # A version saved although it had problems a map editor may accept (issue 19): who
    # forced it and each problem overridden, as the refusal named it.
    forced_by: Mapped[str | None] = mapped_column(String(128), nullable=True)
    overrides: Mapped[list[str] | None] = mapped_column(JSON, nullable=True)


class UserRow(Base):
    """A person who logs in; ids are never reused (AUTOINCREMENT on SQLite), so a user
    created again under a deleted one's name never inherits the old user's sessions."""

    __tablename__ = "users"
    __table_args__: ClassVar[dict[str, Any]] = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str] = mapped_column(String(256))
    role: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class SessionRow(Base):
    """A login: its refresh token's sha256 (replaced at each refresh) and when it ends.

    Access tokens name the session; deleting the row (logout, password change, the user
    deleted) ends every token of the login at once.
    """

    __tablename__ = "auth_sessions"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    refresh_hash: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    refreshed_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)


class ApiKeyRow(Base):
    """A LIMS client's key `lf_...`; only its sha256 is stored, and its prefix for display."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(128))
    prefix: Mapped[str] = mapped_column(String(16))
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[str] = mapped_column(String(16), default="operator")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class AlertRow(Base):
    """Something staff must see until acknowledged: failed job, disconnect, low battery."""

    __tablename__ = "alerts"

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    kind: Mapped[str] = mapped_column(String(32))
    message: Mapped[str] = mapped_column(Text)
    robot_id: Mapped[str | None] = mapped_column(String(32))
    job_id: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    acknowledged_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    acknowledged_by: Mapped[str | None] = mapped_column(String(128))


class LeaseRow(Base):
    """Who holds an elevator car (paper 3.4): hard state, kept until the holder is out."""

    __tablename__ = "elevator_leases"

    elevator_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    holder: Mapped[str] = mapped_column(String(32))
    job_id: Mapped[int | None]
    since: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    # Robots inside the car as they report it (their agents ask the car's controller).
    occupants: Mapped[list[str]] = mapped_column(JSON, default=list)


class ElevatorServiceRow(Base):
    """An elevator an admin took out of service: jobs needing it wait, no lease is granted.

    A row while the car is out of service; deleted when it is back in service.
    """

    __tablename__ = "elevator_service"

    elevator_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    reason: Mapped[str] = mapped_column(String(256))
    by: Mapped[str] = mapped_column(String(128))
    since: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class WebhookRow(Base):
    """A LIMS's webhook subscription: where to send which events, signed with its secret.

    Ids are never reused (AUTOINCREMENT on SQLite): deliveries name their subscription.
    """

    __tablename__ = "webhooks"
    __table_args__: ClassVar[dict[str, Any]] = {"sqlite_autoincrement": True}

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    url: Mapped[str] = mapped_column(String(2048))
    events: Mapped[list[str]] = mapped_column(JSON, default=list)
    external_ref_prefix: Mapped[str | None] = mapped_column(String(256))
    description: Mapped[str] = mapped_column(String(256), default="")
    # The signing key must be at hand to sign (HMAC): kept as it was shown, once, at creation.
    secret: Mapped[str] = mapped_column(String(128))
    enabled: Mapped[bool] = mapped_column(default=True)
    failing: Mapped[bool] = mapped_column(default=False)
    consecutive_failures: Mapped[int] = mapped_column(default=0)
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class WebhookDeliveryRow(Base):
    """The webhook outbox: one message to one subscription, written in the same transaction
    as the job change it reports, and its delivery state (the subscription's delivery log).

    No foreign key to `webhooks`: a deleted subscription must never make the fleet's batch
    fail; the sender drops deliveries of subscriptions that are gone.
    """

    __tablename__ = "webhook_deliveries"
    __table_args__ = (
        Index("ix_webhook_deliveries_status_id", "status", "id"),
        Index("ix_webhook_deliveries_webhook_id_id", "webhook_id", "id"),
    )

    id: Mapped[int] = mapped_column(BigInt, primary_key=True, autoincrement=True)
    webhook_id: Mapped[int]
    message_id: Mapped[str] = mapped_column(String(64))  # the `webhook-id` header
    event_type: Mapped[str] = mapped_column(String(64))
    job_id: Mapped[int | None]
    body: Mapped[str] = mapped_column(Text)  # exactly the bytes signed and sent
    status: Mapped[str] = mapped_column(String(16), default="pending")  # delivered, failed
    attempts: Mapped[int] = mapped_column(default=0)
    next_attempt_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    retry_until: Mapped[datetime] = mapped_column(UTCDateTime)
    last_attempt_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    last_status_code: Mapped[int | None]
    last_error: Mapped[str] = mapped_column(Text, default="")
    delivered_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
