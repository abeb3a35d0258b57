"""Alerts staff must see until acknowledged."""

from fastapi import APIRouter, HTTPException, Request, status
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool

from backend.api.deps import CurrentUser, HubDep, Operator, SessionDep
from backend.api.params import Id
from backend.api.responses import errors
from backend.db.models import AlertRow
from backend.fleet.hub import NotFound
from backend.schemas.admin import Alert

router = APIRouter(prefix="/alerts", tags=["alerts"])


@router.get("", response_model=list[Alert])
def list_alerts(session: SessionDep, _: CurrentUser, active: bool = False) -> list[Alert]:
    query = select(AlertRow).order_by(AlertRow.id.desc()).limit(500)
    if active:
        query = query.where(AlertRow.acknowledged_at.is_(None))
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
