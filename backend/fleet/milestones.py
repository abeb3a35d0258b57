"""The plate's milestones, read from the robot's own job events: picked up, delivered.

A job is `completed` only when the robot is back on its charger (its `finished` event, paper
3.3.2 f), tens of seconds after the plate arrived. A LIMS wants to know when the plate left
its source and when it reached its destination. The ITMS (`robot_agent/itms.py`) does not
report those moments as events of their own, but its phases tell them:

- **picked up**: the robot reported phase `grasping` and then moved on — to a new phase
  (`to_destination`) or to a `battery_low` stop with the plate on board. A `problem` right
  after `grasping` (`arm_failure`) means the grasp failed: no milestone.
- **delivered**: the robot reported phase `placing` after travelling `to_destination`
  (not the `to_source` of a plate being put back), then moved on to a new phase
  (`to_charger`). `finished` ("placed; transportation finished") also means picked up
  and delivered, where the phases did not already say so.

Only events of a job that has not ended count (a plate returned after the end is not a
delivery), and each milestone is reached once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from backend.fleet.jobs import JobEventRecord, JobRecord

Milestone = Literal["picked_up", "delivered"]


def reached(job: JobRecord, kind: str, phase: str | None, reason: str | None) -> list[Milestone]:
    """The milestones a new robot event (`kind`, `phase`, `reason`) of `job` marks, in order.

    Call it before the event is added to the job's history. `finished` marks whatever the
    phases did not (a delivered plate was picked up).
    """
    if job.ended:
        return []
    if kind == "finished":
        missing: list[Milestone] = []
        if job.picked_up_at is None:
            missing.append("picked_up")
        if job.delivered_at is None:
            missing.append("delivered")
        return missing
    robot_events = [e for e in job.events if e.robot_event_seq is not None]
    last = robot_events[-1] if robot_events else None
    moved_on = kind == "phase" and last is not None and phase != last.phase
    if (
        job.picked_up_at is None
        and _in_phase(last, "grasping")
        and (moved_on or (kind == "problem" and reason == "battery_low"))
    ):
        return ["picked_up"]
    travel = _travel_before(robot_events) if _in_phase(last, "placing") else None
    if job.delivered_at is None and moved_on and travel == "to_destination":
        return ["delivered"]
    return []


def _in_phase(event: JobEventRecord | None, phase: str) -> bool:
    return event is not None and event.kind == "phase" and event.phase == phase


def _travel_before(robot_events: list[JobEventRecord]) -> str | None:
    """The phase the robot was in before its current (last) phase began."""
    current = robot_events[-1].phase
    for event in reversed(robot_events):
        if event.kind == "phase" and event.phase != current:
            return event.phase
    return None
