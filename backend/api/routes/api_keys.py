"""API keys for LIMS clients (they act with the operator role)."""

from datetime import UTC, datetime

from fastapi import APIRouter, HTTPException, Request, Response, status
from sqlalchemy import select

from backend.accounts import create_api_key
from backend.api.deps import Admin, SessionDep
from backend.api.params import Id
from backend.api.responses import errors
from backend.db.models import ApiKeyRow
from backend.schemas.admin import ApiKey, ApiKeyCreate, ApiKeyCreated

router = APIRouter(prefix="/api-keys", tags=["api-keys"])


@router.get("", response_model=list[ApiKey])
def list_api_keys(session: SessionDep, _: Admin) -> list[ApiKey]:
    return [
        ApiKey.model_validate(k) for k in session.scalars(select(ApiKeyRow).order_by(ApiKeyRow.id))
    ]


@router.post("", response_model=ApiKeyCreated, status_code=status.HTTP_201_CREATED)
def create(body: ApiKeyCreate, session: SessionDep, _: Admin) -> ApiKeyCreated:
    row, key = create_api_key(session, body.name)
    session.commit()
    return ApiKeyCreated(id=row.id, name=row.name, key=key)


@router.delete("/{key_id}", status_code=status.HTTP_204_NO_CONTENT, responses=errors(404))
def revoke(key_id: Id, request: Request, session: SessionDep, _: Admin) -> Response:
    row = session.get(ApiKeyRow, key_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no API key {key_id}")
    row.revoked_at = row.revoked_at or datetime.now(UTC)
    session.commit()
    request.app.state.principals.forget_key(row.key_hash)
    request.app.state.sockets.revoke(("key", row.key_hash))  # its open streams close now
    return Response(status_code=status.HTTP_204_NO_CONTENT)
