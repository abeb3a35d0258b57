"""Alerts staff must see until acknowledged."""

from fastapi import APIRouter, HTTPException, status
from sqlalchemy import select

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
async def acknowledge(alert_id: Id, hub: HubDep, user: Operator) -> Alert:
    try:
        return await hub.call(hub.acknowledge_alert, alert_id, user.name)
    except NotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no alert {alert_id}") from None
