"""The TransportService feature: a SiLA 2 Transport is a LabFleet job, followed to delivery.

Each Transport command runs in a worker thread of the sila2 server: it submits the job
(its Idempotency-Key is the command's execution UUID, so a retry after a timeout finds
the same job) and polls the job at `poll_interval_s`, sending an intermediate response
whenever its status, phase, robot, pickup or ETA changes. It ends at the job's
`delivered` milestone (the plate is at the destination), not at `completed` (the robot
back on its charger).
"""

from __future__ import annotations

import logging
import threading
from datetime import UTC, datetime, timedelta
from typing import TYPE_CHECKING, Any

from sila2.server import MetadataDict, ObservableCommandInstanceWithIntermediateResponses

from labfleet_sila.generated.transportservice import (
    CancelTransport_Responses,
    FleetUnreachable,
    JobCancelled,
    JobEnded,
    JobFailed,
    Robot,
    Station,
    Transport_IntermediateResponses,
    Transport_Responses,
    TransportRefused,
    TransportServiceBase,
    TransportServiceFeature,
    UnknownJob,
    UnknownStation,
)
from labfleet_sila.rrc import RrcClient, RrcRefused, RrcStopped, RrcUnreachable
from labfleet_sila.settings import SilaSettings

if TYPE_CHECKING:
    from sila2.server import SilaServer

log = logging.getLogger(__name__)

STATION_FIELDS = ("source", "destination")
# The feature's structures as sila2 builds them (named tuples of the elements).
STATION = TransportServiceFeature._data_type_definitions["Station"].data_type.namedtuple_type
ROBOT = TransportServiceFeature._data_type_definitions["Robot"].data_type.namedtuple_type
BATTERY = TransportServiceFeature._data_type_definitions["Battery"].data_type.namedtuple_type


class TransportServiceImpl(TransportServiceBase):
    def __init__(self, parent_server: SilaServer, rrc: RrcClient, settings: SilaSettings) -> None:
        super().__init__(parent_server=parent_server)
        self.rrc = rrc
        self.settings = settings
        # A finished execution's result stays readable for this long after it ends (the
        # lifetime counts from the start, and only grows: see _keep_result).
        self.Transport_default_lifetime_of_execution = timedelta(seconds=settings.result_lifetime_s)
        # Robots is polled from the first subscription on, by a thread of its own.
        self._robots_watched = False
        self._robots_wake = threading.Event()
        self._robots_last: list[Robot] | None = None

    def start(self) -> None:
        super().start()
        threading.Thread(target=self._watch_robots, name="sila-robots", daemon=True).start()

    def stop(self) -> None:
        self.rrc.stopping.set()  # running Transports, retries and the Robots poller end now
        self._robots_wake.set()
        super().stop()

    # ------------------------------------------------------------- Transport

    def Transport(
        self,
        Source: str,
        Destination: str,
        Priority: int,
        ExternalRef: str,
        *,
        metadata: MetadataDict,
        instance: ObservableCommandInstanceWithIntermediateResponses[
            Transport_IntermediateResponses
        ],
    ) -> Transport_Responses:
        instance.begin_execution()
        started = datetime.now(UTC)
        body = {
            "source": Source,
            "destination": Destination,
            "priority": Priority,
            "external_ref": ExternalRef or None,
            "note": "submitted over SiLA 2",
        }
        try:
            job = self.rrc.submit(body, idempotency_key=f"sila-{instance.execution_uuid}")
            return self._follow(job, instance)
        except RrcRefused as exc:
            raise self._refusal(exc, body) from None
        except RrcUnreachable as exc:
            raise FleetUnreachable(str(exc)) from None
        finally:
            _keep_result(instance, started, self.settings.result_lifetime_s)

    def _follow(
        self,
        job: dict[str, Any],
        instance: ObservableCommandInstanceWithIntermediateResponses[
            Transport_IntermediateResponses
        ],
    ) -> Transport_Responses:
        """Poll the job until it is delivered (the result) or ends without (an error)."""
        job_id = int(job["id"])
        sent: Transport_IntermediateResponses | None = None
        while True:
            delivered = _timestamp(job.get("delivered_at"))
            if delivered is not None:
                return Transport_Responses(
                    JobId=job_id,
                    DeliveredAt=delivered,
                    DeliveredStation=str(job.get("delivered_station") or job["destination"]),
                )
            status = job["status"]
            if status == "failed":
                raise JobFailed(f"job {job_id} failed: {job.get('reason') or 'no reason given'}")
            if status == "cancelled":
                raise JobCancelled(f"job {job_id} was cancelled before the plate was delivered")
            if status == "completed":  # never without `delivered` on this RRC; said if so
                raise JobFailed(f"job {job_id} completed without a delivered milestone")
            progress = _progress(job)
            if progress != sent:
                instance.send_intermediate_response(progress)
                if progress.EstimatedDelivery:  # clients count it down themselves
                    left = progress.EstimatedDelivery[0] - datetime.now(UTC)
                    instance.estimated_remaining_time = max(left, timedelta(0))
                sent = progress
            if self.rrc.stopping.wait(self.settings.poll_interval_s):
                raise RrcStopped(f"the SiLA server stopped; job {job_id} goes on in the fleet")
            try:
                job = self.rrc.job(job_id)
            except RrcUnreachable as exc:
                raise FleetUnreachable(f"{exc}; job {job_id} goes on in the fleet") from None

    def _refusal(self, exc: RrcRefused, body: dict[str, Any]) -> Exception:
        """The defined execution error for a refused submission: UnknownStation when a
        refused station field names no station of the current map (a known station of
        the wrong kind, or the same one twice, is TransportRefused)."""
        named = [(name, msg) for name, msg in exc.problems if name in STATION_FIELDS]
        if exc.status != 422 or not named:
            return TransportRefused(str(exc))
        text = "; ".join(f"{name}: {msg}" for name, msg in named)
        try:
            known = {s["id"] for s in self.rrc.stations()}
        except (RrcRefused, RrcUnreachable):
            known = set()
        if any(body[name] not in known for name, _ in named):
            return UnknownStation(text)
        return TransportRefused(text)

    # ------------------------------------------------------------- CancelTransport

    def CancelTransport(self, JobId: int, *, metadata: MetadataDict) -> CancelTransport_Responses:
        try:
            self.rrc.cancel(JobId)
        except RrcRefused as exc:
            if exc.status == 404:
                raise UnknownJob(f"no LabFleet job {JobId}") from None
            if exc.status == 409:
                raise JobEnded("; ".join(msg for _, msg in exc.problems)) from None
            raise RuntimeError(str(exc)) from None  # a key without the role: undefined error
        except RrcUnreachable as exc:
            raise FleetUnreachable(str(exc)) from None
        return CancelTransport_Responses()

    # ------------------------------------------------------------- properties

    def get_Stations(self, *, metadata: MetadataDict) -> list[Station]:
        try:
            stations = self.rrc.stations()
        except RrcUnreachable as exc:
            raise FleetUnreachable(str(exc)) from None
        return [
            STATION(
                Id=str(s["id"]), Name=str(s["name"]), Floor=int(s["floor"]), Kind=str(s["kind"])
            )
            for s in stations
        ]

    def Robots_on_subscription(self, *, metadata: MetadataDict) -> None:
        """A subscriber gets the last list at once (sila2 replays it) and a fresh one from
        the poller, which runs from the first subscription on."""
        self._robots_watched = True
        self._robots_last = None  # sent again even if unchanged
        self._robots_wake.set()

    def _watch_robots(self) -> None:
        while not self.rrc.stopping.is_set():
            self._robots_wake.wait(self.settings.robots_poll_interval_s)
            self._robots_wake.clear()
            if self._robots_watched and not self.rrc.stopping.is_set():
                self._poll_robots()

    def _poll_robots(self) -> None:
        try:
            robots = [_robot(r) for r in self.rrc.robots()]
        except (RrcUnreachable, RrcRefused) as exc:
            log.warning("cannot read the robots: %s", exc)
            self.abort_Robots_subscriptions(FleetUnreachable(str(exc)))
            self._robots_last = None
            return
        except RrcStopped:
            return
        if robots != self._robots_last:
            self.update_Robots(robots)
            self._robots_last = robots


def _progress(job: dict[str, Any]) -> Transport_IntermediateResponses:
    return Transport_IntermediateResponses(
        JobId=int(job["id"]),
        Status=str(job["status"]),
        Phase=str(job.get("phase") or ""),
        RobotId=str(job.get("robot_id") or ""),
        PickedUpAt=_optional(job.get("picked_up_at")),
        # ETA fields of the RRC where it has them (issue 20 item 3); else empty.
        EstimatedPickup=_optional(job.get("eta_pickup")),
        EstimatedDelivery=_optional(job.get("eta_delivery")),
    )


def _robot(robot: dict[str, Any]) -> Robot:
    floor = robot.get("floor")
    job = robot.get("current_job")
    return ROBOT(
        Id=str(robot["id"]),
        Name=str(robot.get("name") or ""),
        Connected=bool(robot.get("connected")),
        Status=str(robot.get("status") or "unknown"),
        Floor=[int(floor)] if floor is not None else [],
        Batteries=[
            BATTERY(
                Name=str(b["name"]), Percent=float(b["percent"]), Charging=bool(b.get("charging"))
            )
            for b in robot.get("batteries") or []
        ],
        CurrentJob=[int(job)] if job is not None else [],
    )


def _timestamp(value: Any) -> datetime | None:
    """An ISO 8601 time of the REST API as an aware datetime (SiLA timestamps need a zone)."""
    if not value:
        return None
    moment = datetime.fromisoformat(str(value))
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


def _optional(value: Any) -> list[datetime]:
    moment = _timestamp(value)
    return [moment] if moment is not None else []


def _keep_result(
    instance: ObservableCommandInstanceWithIntermediateResponses[Any],
    started: datetime,
    keep_s: float,
) -> None:
    """sila2 counts an execution's lifetime from its start: a transport that took long
    would be forgotten as soon as it ends. Extend it to `keep_s` past the end."""
    instance.lifetime_of_execution = datetime.now(UTC) - started + timedelta(seconds=keep_s)
