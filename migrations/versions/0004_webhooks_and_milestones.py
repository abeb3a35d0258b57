"""job milestones (picked up, delivered), jobs by external_ref

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-22 04:10:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# 64-bit integers: BIGINT on PostgreSQL, INTEGER on SQLite (as backend.db.base.BigInt).
INT = sa.BigInteger().with_variant(sa.Integer(), "sqlite")


def upgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("picked_up_at", sa.DateTime(), nullable=True))
        batch_op.add_column(sa.Column("picked_up_station", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("delivered_at", sa.DateTime(), nullable=True))
        batch_op.add_column(sa.Column("delivered_station", sa.String(length=64), nullable=True))
        batch_op.create_index(batch_op.f("ix_jobs_external_ref"), ["external_ref"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_jobs_external_ref"))
        batch_op.drop_column("delivered_station")
        batch_op.drop_column("delivered_at")
        batch_op.drop_column("picked_up_station")
        batch_op.drop_column("picked_up_at")
