"""Webhook subscriptions and their delivery log (`/api/v1/webhooks`)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from backend.schemas import Text
from backend.webhooks.outbox import EventType
from backend.webhooks.urls import BadUrl, check_form


def _receiver_url(value: str) -> str:
    try:
        check_form(value)
    except BadUrl as exc:
        raise ValueError(str(exc)) from None
    return value


ReceiverUrl = Annotated[Text, Field(max_length=2048), AfterValidator(_receiver_url)]
Events = Annotated[list[EventType], Field(min_length=1, max_length=32)]


class WebhookCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    url: ReceiverUrl = Field(description="http(s) URL that receives the signed POSTs")
    events: Events = Field(description="the event types to send")
    external_ref_prefix: Text | None = Field(
        None, max_length=256, description="only jobs whose external_ref starts with this"
    )
    description: Text = Field("", max_length=256)


class WebhookUpdate(BaseModel):
    """Fields to change; absent ones stay."""

    model_config = ConfigDict(extra="forbid")

    url: ReceiverUrl | None = None
    events: Events | None = None
    external_ref_prefix: Text | None = Field(None, max_length=256)
    description: Text | None = Field(None, max_length=256)
    enabled: bool | None = Field(None, description="a disabled webhook's deliveries wait")


class Webhook(BaseModel):
    model_config = ConfigDict(
        from_attributes=True, json_schema_serialization_defaults_required=True
    )

    id: int
    url: str
    events: list[str]
    external_ref_prefix: str | None = None
    description: str = ""
    enabled: bool = True
    failing: bool = Field(False, description="its attempts keep failing (an alert was raised)")
    consecutive_failures: int = 0
    created_by: str = ""
    created_at: datetime


class WebhookCreated(Webhook):
    secret: str = Field(description="`whsec_...` signing secret; shown only this once")


class WebhookDelivery(BaseModel):
    """One message to one webhook: an entry of its delivery log."""

    model_config = ConfigDict(
        from_attributes=True, json_schema_serialization_defaults_required=True
    )

    id: int
    webhook_id: int
    message_id: str = Field(description="the `webhook-id` header, the same on every retry")
    event_type: str
    job_id: int | None = None
    status: str = Field(description="pending, delivered, or failed (given up)")
    attempts: int
    next_attempt_at: datetime | None = Field(description="when a pending one is tried next")
    last_attempt_at: datetime | None = None
    last_status_code: int | None = None
    last_error: str = ""
    delivered_at: datetime | None = None
    created_at: datetime
