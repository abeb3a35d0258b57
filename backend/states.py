"""Explicit state enums of the fleet and their allowed transitions, written down once."""

from __future__ import annotations

from enum import StrEnum


class JobStatus(StrEnum):
    """Where a transport job is in its life."""

    queued = "queued"
    assigned = "assigned"
    running = "running"
    completed = "completed"
    failed = "failed"
    cancelled = "cancelled"

    @property
    def ended(self) -> bool:
        return self in TERMINAL_JOB_STATUSES

    def can_become(self, new: JobStatus) -> bool:
        return new in JOB_TRANSITIONS[self]


TERMINAL_JOB_STATUSES = frozenset({JobStatus.completed, JobStatus.failed, JobStatus.cancelled})
ACTIVE_ON_ROBOT = frozenset({JobStatus.assigned, JobStatus.running})

JOB_TRANSITIONS: dict[JobStatus, frozenset[JobStatus]] = {
    JobStatus.queued: frozenset({JobStatus.assigned, JobStatus.cancelled, JobStatus.failed}),
    # An assigned job may finish without an `accepted` the server saw (events can be lost
    # in order only across a reconnect); it goes back to the queue only if withdrawn.
    JobStatus.assigned: frozenset(
        {
            JobStatus.running,
            JobStatus.queued,
            JobStatus.completed,
            JobStatus.failed,
            JobStatus.cancelled,
        }
    ),
    JobStatus.running: frozenset({JobStatus.completed, JobStatus.failed, JobStatus.cancelled}),
    JobStatus.completed: frozenset(),
    JobStatus.failed: frozenset(),
    JobStatus.cancelled: frozenset(),
}


class RobotStatus(StrEnum):
    """Transport status of a robot as its agent reports it (paper Table 3)."""

    unknown = "unknown"
    idle = "idle"
    executing = "executing"
    charging = "charging"
    error = "error"

    def can_become(self, new: RobotStatus) -> bool:
        return new in ROBOT_TRANSITIONS[self]


# The agent is the authority on its robot's status; a transition outside this table is
# accepted (the robot is where it is) but logged, because it points at an agent bug.
ROBOT_TRANSITIONS: dict[RobotStatus, frozenset[RobotStatus]] = {
    RobotStatus.unknown: frozenset(RobotStatus),
    RobotStatus.idle: frozenset({RobotStatus.executing, RobotStatus.charging, RobotStatus.error}),
    RobotStatus.charging: frozenset({RobotStatus.idle, RobotStatus.executing, RobotStatus.error}),
    RobotStatus.executing: frozenset({RobotStatus.idle, RobotStatus.charging, RobotStatus.error}),
    RobotStatus.error: frozenset({RobotStatus.idle, RobotStatus.charging, RobotStatus.unknown}),
}


class Role(StrEnum):
    """User roles; each includes the rights of the ones before it."""

    viewer = "viewer"
    operator = "operator"
    map_editor = "map_editor"
    admin = "admin"

    @property
    def rank(self) -> int:
        return list(Role).index(self)

    def includes(self, other: Role) -> bool:
        return self.rank >= other.rank


class Severity(StrEnum):
    """How much an alert asks of the people watching: critical (a job failed, a plate is
    unaccounted for, the car may be blocked), warning (act soon), info (for the record)."""

    critical = "critical"
    warning = "warning"
    info = "info"


ALERT_SEVERITY = {
    "job_failed": Severity.critical,
    "robot_disconnected": Severity.critical,  # its job failed
    "lease_overdue": Severity.critical,
    "payload_unknown": Severity.critical,
    "door_failure": Severity.critical,
    "job_problem": Severity.warning,
    "robot_offline": Severity.warning,
    "battery_low": Severity.warning,
    "landmark_unknown": Severity.warning,
    "webhook_failing": Severity.warning,
    "lease_released": Severity.info,
}


def alert_severity(kind: str) -> Severity:
    """The severity of alerts of `kind` (warning for a kind not listed)."""
    return ALERT_SEVERITY.get(kind, Severity.warning)
