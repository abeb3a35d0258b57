"""Live state of one robot, kept in memory and written to the database in batches."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime

from backend.db.models import RobotRow
from backend.schemas.robot import Robot
from backend.states import RobotStatus
from robot_agent.protocol import Battery, Pose


@dataclass
class RobotLive:
    """Soft state of a robot (paper Table 3: id, IP, connection, transport status, ...)."""

    id: str
    name: str = ""
    ip: str | None = None
    connected: bool = False
    status: RobotStatus = RobotStatus.unknown
    batteries: list[Battery] = field(default_factory=list)
    pose: Pose | None = None
    active_job: int | None = None  # the job assigned to or running on it (server's view)
    phase: str | None = None
    map_version: int | None = None
    charger: str | None = None
    last_seen: datetime | None = None
    disconnected_since: float | None = None  # monotonic seconds
    battery_alerted: bool = False
    dirty: bool = False

    @property
    def battery_percent(self) -> float | None:
        """The weakest battery decides (the H20 needs both)."""
        return min((b.percent for b in self.batteries), default=None)

    @property
    def floor(self) -> int | None:
        return self.pose.floor if self.pose else None

    @classmethod
    def from_row(cls, row: RobotRow) -> RobotLive:
        return cls(
            id=row.id,
            name=row.name,
            ip=row.ip,
            connected=False,
            status=RobotStatus(row.status)
            if row.status in RobotStatus.__members__
            else RobotStatus.unknown,
            batteries=[Battery.model_validate(b) for b in row.batteries or []],
            pose=Pose.model_validate(row.pose) if row.pose else None,
            phase=row.phase,
            map_version=row.map_version,
            charger=row.charger,
            last_seen=row.last_seen,
        )

    def write_to(self, row: RobotRow) -> None:
        row.ip = self.ip
        row.connected = self.connected
        row.status = self.status.value
        row.batteries = [b.model_dump() for b in self.batteries]
        row.floor = self.floor
        row.pose = self.pose.model_dump() if self.pose else None
        row.current_job_id = self.active_job
        row.phase = self.phase
        row.map_version = self.map_version
        row.charger = self.charger
        row.last_seen = self.last_seen

    def view(self, elevator_lease: str | None) -> Robot:
        return Robot(
            id=self.id,
            name=self.name,
            ip=self.ip,
            connected=self.connected,
            status=self.status.value,
            batteries=self.batteries,
            floor=self.floor,
            pose=self.pose,
            current_job=self.active_job,
            phase=self.phase,
            map_version=self.map_version,
            elevator_lease=elevator_lease,
            last_seen=self.last_seen,
            charger=self.charger,
        )
