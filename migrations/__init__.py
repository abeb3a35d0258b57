"""Alembic migrations of the LabFleet server database."""
