"""Alerts staff must see until acknowledged."""

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, status
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool

from backend.api.deps import CurrentUser, HubDep, Operator, SessionDep, Settled
from backend.api.params import Id, comma_list
from backend.api.responses import errors
from backend.db.models import AlertRow
from backend.fleet.hub import NotFound
from backend.schemas.admin import Alert
from backend.states import ALERT_SEVERITY, Severity

router = APIRouter(prefix="/alerts", tags=["alerts"])


@router.get("", response_model=list[Alert])
def list_alerts(
    _settled: Settled,
    session: SessionDep,
    _: CurrentUser,
    active: bool = False,
    severity: Annotated[
        str | None, Query(description="comma-separated: critical,warning,info")
    ] = None,
    kind: Annotated[str | None, Query(max_length=64)] = None,
    robot_id: Annotated[str | None, Query(max_length=64)] = None,
    before_id: Annotated[
        Id | None, Query(description="older than this alert (the next page)")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
) -> list[Alert]:
    """Alerts, newest first, acknowledged ones too (the history) unless `active`."""
    query = select(AlertRow).order_by(AlertRow.id.desc()).limit(limit)
    if active:
        query = query.where(AlertRow.acknowledged_at.is_(None))
    if severity:
        wanted = set(comma_list(severity, Severity, "severity"))
        kinds = [k for k, s in ALERT_SEVERITY.items() if s in wanted]
        if Severity.warning in wanted:  # kinds not listed count as warnings
            query = query.where(
                AlertRow.kind.in_(kinds) | AlertRow.kind.not_in(list(ALERT_SEVERITY))
            )
        else:
            query = query.where(AlertRow.kind.in_(kinds))
    if kind:
        query = query.where(AlertRow.kind == kind)
    if robot_id:
        query = query.where(AlertRow.robot_id == robot_id)
    if before_id is not None:
        query = query.where(AlertRow.id < before_id)
    return [Alert.model_validate(a) for a in session.scalars(query)]


@router.post("/{alert_id}/ack", response_model=Alert, responses=errors(404))
async def acknowledge(alert_id: Id, request: Request, hub: HubDep, user: Operator) -> Alert:
    """Acknowledge an alert; one acknowledged before is returned as it is."""
    try:
        return await hub.call(hub.acknowledge_alert, alert_id, user.name)
    except NotFound:
        alert = await run_in_threadpool(_stored_alert, request, alert_id)
    if alert is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no alert {alert_id}")
    return alert


def _stored_alert(request: Request, alert_id: int) -> Alert | None:
    with request.app.state.sessions() as session:
        row = session.get(AlertRow, alert_id)
        return Alert.model_validate(row) if row is not None else None
