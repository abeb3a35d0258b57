"""The migrations build exactly the models' schema, on SQLite and PostgreSQL, and undo it."""

from __future__ import annotations

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from backend.db import models  # noqa: F401  (registers the tables)
from backend.db.base import Base
from backend.db.migrate import alembic_config, upgrade_head
from backend.db.session import make_engine


def schema_diff(database_url: str) -> list:
    """What `alembic revision --autogenerate` would put into a new migration."""
    engine = make_engine(database_url)
    try:
        with engine.connect() as connection:
            context = MigrationContext.configure(
                connection, opts={"compare_type": True, "compare_server_default": True}
            )
            return compare_metadata(context, Base.metadata)
    finally:
        engine.dispose()


def tables(database_url: str) -> set[str]:
    engine = make_engine(database_url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_migrated_schema_matches_the_models(database_url: str) -> None:
    upgrade_head(database_url)
    assert schema_diff(database_url) == []


def test_downgrade_to_base_and_upgrade_again(database_url: str) -> None:
    upgrade_head(database_url)
    command.downgrade(alembic_config(database_url), "base")
    assert tables(database_url) <= {"alembic_version"}
    upgrade_head(database_url)
    assert tables(database_url) >= set(Base.metadata.tables)
    assert schema_diff(database_url) == []
