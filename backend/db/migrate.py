"""Run Alembic programmatically: the app calls `upgrade_head` at start (the prestart step)."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config

MIGRATIONS_DIR = Path(__file__).resolve().parents[2] / "migrations"
ALEMBIC_INI = MIGRATIONS_DIR.parent / "alembic.ini"


def alembic_config(database_url: str) -> Config:
    """An Alembic config for `database_url` that works from any working directory."""
    config = Config(str(ALEMBIC_INI)) if ALEMBIC_INI.exists() else Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    config.attributes["configure_logger"] = False
    return config


def upgrade_head(database_url: str) -> None:
    """Bring the schema of `database_url` to the newest migration."""
    command.upgrade(alembic_config(database_url), "head")
