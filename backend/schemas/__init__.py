"""Pydantic schemas of the REST and events API (kept apart from the SQLAlchemy tables)."""
