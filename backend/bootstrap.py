"""First-start data: the `admin` user and map version 1 from the sample building."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import MapVersionRow, UserRow
from backend.security import hash_password, new_password, password_problem
from backend.settings import Settings
from backend.states import Role
from maps.limits import Limits
from maps.model import Building
from maps.safe_load import load_building_file

log = logging.getLogger(__name__)


def load_map_file(path: Path, limits: Limits | None = None) -> Building:
    """Read a building YAML file in a limited worker (`maps.safe_load`)."""
    return load_building_file(path, limits or Limits())


def ensure_admin(sessions: sessionmaker[Session], settings: Settings) -> str | None:
    """Create `admin` if there is no user; returns a generated password (printed once)."""
    with sessions.begin() as session:
        if session.scalar(select(func.count(UserRow.id))):
            return None
        password = settings.admin_password or new_password()
        problem = password_problem(password, "admin")
        if problem is not None:
            raise ValueError(f"LABFLEET_ADMIN_PASSWORD: {problem}")
        session.add(
            UserRow(username="admin", password_hash=hash_password(password), role=Role.admin)
        )
    if settings.admin_password:
        return None
    print(
        f"LabFleet: created user 'admin' with password {password}  (shown once; "
        "set LABFLEET_ADMIN_PASSWORD to choose it)",
        file=sys.stdout,
        flush=True,
    )
    return password


def ensure_map(sessions: sessionmaker[Session], settings: Settings) -> int | None:
    """Import `settings.map_file` as version 1 if no map version exists yet."""
    with sessions.begin() as session:
        if session.scalar(select(func.count(MapVersionRow.version))):
            return None
        path = settings.map_file
        if not path.exists():
            log.warning("no map version and no map file at %s; starting without a map", path)
            return None
        building = load_map_file(path, settings.map_limits())
        session.add(
            MapVersionRow(
                version=1,
                building=building.model_dump(mode="json"),
                created_by="bootstrap",
                note=f"imported from {path}",
            )
        )
        return 1
