"""Webhook subscriptions (admin): create (secret shown once), change, delete, the delivery
log, "send test event" and "redeliver" (backend.webhooks)."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from sqlalchemy import delete, select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from backend.api.deps import Admin, HubDep, SessionDep, Settled
from backend.api.params import Id
from backend.api.responses import errors
from backend.db.models import WebhookDeliveryRow, WebhookRow
from backend.schemas.webhook import (
    Webhook,
    WebhookCreate,
    WebhookCreated,
    WebhookDelivery,
    WebhookUpdate,
)
from backend.webhooks import urls
from backend.webhooks.outbox import DELIVERIES, TEST_EVENT, message_body, read_subscriptions
from backend.webhooks.sender import WebhookSender
from backend.webhooks.signing import new_secret

router = APIRouter(prefix="/webhooks", tags=["webhooks"])


def _check_url(request: Request, url: str) -> None:
    """422 naming `url` when the receiver may not be reached (private network, no name)."""
    try:
        urls.check(url, request.app.state.settings.webhook_allow_private)
    except urls.BadUrl as exc:
        raise HTTPException(
            422, [{"loc": ["body", "url"], "msg": str(exc), "type": "value_error"}]
        ) from None


def _reload(request: Request, session: Session) -> None:
    """The fleet sends to the subscriptions as they are now (from the next event on)."""
    request.app.state.hub.outbox.subscriptions = read_subscriptions(session)


def _require(session: Session, webhook_id: int) -> WebhookRow:
    row = session.get(WebhookRow, webhook_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no webhook {webhook_id}")
    return row


@router.get("", response_model=list[Webhook])
def list_webhooks(_settled: Settled, session: SessionDep, _: Admin) -> list[Webhook]:
    rows = session.scalars(select(WebhookRow).order_by(WebhookRow.id))
    return [Webhook.model_validate(row) for row in rows]


@router.post(
    "", response_model=WebhookCreated, status_code=status.HTTP_201_CREATED, responses=errors(422)
)
def create_webhook(
    body: WebhookCreate, request: Request, session: SessionDep, user: Admin
) -> WebhookCreated:
    """Subscribe a receiver; the answer holds its signing secret, shown only this once."""
    _check_url(request, body.url)
    row = WebhookRow(
        url=body.url,
        events=list(dict.fromkeys(body.events)),
        external_ref_prefix=body.external_ref_prefix or None,
        description=body.description,
        secret=new_secret(),
        enabled=True,
        failing=False,
        consecutive_failures=0,
        created_by=user.name,
        created_at=datetime.now(UTC),
    )
    session.add(row)
    session.commit()
    _reload(request, session)
    return WebhookCreated(**Webhook.model_validate(row).model_dump(), secret=row.secret)


@router.get("/{webhook_id}", response_model=Webhook, responses=errors(404))
def get_webhook(webhook_id: Id, _settled: Settled, session: SessionDep, _: Admin) -> Webhook:
    return Webhook.model_validate(_require(session, webhook_id))


@router.patch("/{webhook_id}", response_model=Webhook, responses=errors(404, 422))
def update_webhook(
    webhook_id: Id, body: WebhookUpdate, request: Request, session: SessionDep, _: Admin
) -> Webhook:
    """Change the fields given; enabling a webhook again clears `failing`."""
    row = _require(session, webhook_id)
    if body.url is not None:
        _check_url(request, body.url)
        row.url = body.url
    if body.events is not None:
        row.events = list(dict.fromkeys(body.events))
    if "external_ref_prefix" in body.model_fields_set:
        row.external_ref_prefix = body.external_ref_prefix or None
    if body.description is not None:
        row.description = body.description
    if body.enabled is not None:
        if body.enabled and not row.enabled:
            row.failing, row.consecutive_failures = False, 0
        row.enabled = body.enabled
    session.commit()
    _reload(request, session)
    return Webhook.model_validate(row)


@router.delete("/{webhook_id}", status_code=status.HTTP_204_NO_CONTENT, responses=errors(404))
def delete_webhook(webhook_id: Id, request: Request, session: SessionDep, _: Admin) -> Response:
    """Unsubscribe; its deliveries that were not sent yet are dropped."""
    session.delete(_require(session, webhook_id))
    session.execute(delete(WebhookDeliveryRow).where(WebhookDeliveryRow.webhook_id == webhook_id))
    session.commit()
    _reload(request, session)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{webhook_id}/deliveries", response_model=list[WebhookDelivery], responses=errors(404))
def list_deliveries(
    webhook_id: Id,
    _settled: Settled,
    session: SessionDep,
    _: Admin,
    status_filter: Annotated[
        Literal["pending", "delivered", "failed"] | None, Query(alias="status")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[WebhookDelivery]:
    """The webhook's delivery log, newest first: status code, attempts, next try."""
    _require(session, webhook_id)
    query = (
        select(WebhookDeliveryRow)
        .where(WebhookDeliveryRow.webhook_id == webhook_id)
        .order_by(WebhookDeliveryRow.id.desc())
        .limit(limit)
    )
    if status_filter is not None:
        query = query.where(WebhookDeliveryRow.status == status_filter)
    return [_delivery_view(row) for row in session.scalars(query)]


def _delivery_view(row: WebhookDeliveryRow) -> WebhookDelivery:
    view = WebhookDelivery.model_validate(row)
    if row.status != "pending":
        view.next_attempt_at = None
    return view


def _read_delivery(
    request: Request, webhook_id: int, *, delivery_id: int | None = None, message_id: str = ""
) -> WebhookDelivery | None:
    with request.app.state.sessions() as session:
        _require(session, webhook_id)
        column, value = (
            (WebhookDeliveryRow.id, delivery_id)
            if delivery_id is not None
            else (WebhookDeliveryRow.message_id, message_id)
        )
        row = session.scalar(
            select(WebhookDeliveryRow).where(
                WebhookDeliveryRow.webhook_id == webhook_id, column == value
            )
        )
        return _delivery_view(row) if row is not None else None


@router.post(
    "/{webhook_id}/test",
    response_model=WebhookDelivery,
    status_code=status.HTTP_202_ACCEPTED,
    responses=errors(404),
)
async def send_test_event(
    webhook_id: Id, request: Request, hub: HubDep, user: Admin
) -> WebhookDelivery:
    """Queue a signed `webhook.test` message to the webhook (watch its delivery log)."""
    await run_in_threadpool(_read_delivery, request, webhook_id)  # 404 when unknown
    now = datetime.now(UTC)
    body = message_body(
        TEST_EVENT, json.dumps({"webhook_id": webhook_id, "sent_by": user.name}), now
    )
    message_id = hub.outbox.record(webhook_id, TEST_EVENT, None, body, now)
    await hub.store.durable()
    found = await run_in_threadpool(_read_delivery, request, webhook_id, message_id=message_id)
    assert found is not None
    return found


@router.post(
    "/{webhook_id}/deliveries/{delivery_id}/redeliver",
    response_model=WebhookDelivery,
    status_code=status.HTTP_202_ACCEPTED,
    responses=errors(404),
)
async def redeliver(
    webhook_id: Id, delivery_id: Id, request: Request, hub: HubDep, _: Admin
) -> WebhookDelivery:
    """Send a delivery again (same `webhook-id`), with a fresh retry window."""
    found = await run_in_threadpool(_read_delivery, request, webhook_id, delivery_id=delivery_id)
    if found is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"webhook {webhook_id} has no delivery {delivery_id}"
        )
    now = datetime.now(UTC)
    hub.store.update(
        DELIVERIES,
        {
            "id": delivery_id,
            "status": "pending",
            "next_attempt_at": now,
            "retry_until": now + hub.outbox.retry_window,
            "last_error": "",
        },
    )
    await hub.store.durable()
    sender: WebhookSender = request.app.state.webhooks
    await sender.requeue(delivery_id)
    found = await run_in_threadpool(_read_delivery, request, webhook_id, delivery_id=delivery_id)
    assert found is not None
    return found
