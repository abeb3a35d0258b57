"""durable leases, cargo, job indexes

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-17 21:34:17.169795
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# 64-bit integers: BIGINT on PostgreSQL, INTEGER on SQLite (as backend.db.base.BigInt).
INT = sa.BigInteger().with_variant(sa.Integer(), "sqlite")


def upgrade() -> None:
    op.create_table(
        "elevator_leases",
        sa.Column("elevator_id", sa.String(length=64), nullable=False),
        sa.Column("holder", sa.String(length=32), nullable=False),
        sa.Column("job_id", INT, nullable=True),
        sa.Column("since", sa.DateTime(), nullable=False),
        sa.Column("occupants", sa.JSON(), nullable=False),
        sa.PrimaryKeyConstraint("elevator_id", name=op.f("pk_elevator_leases")),
    )
    with op.batch_alter_table("job_events", schema=None) as batch_op:
        batch_op.create_index("ix_job_events_robot_id_ts", ["robot_id", "ts"], unique=False)

    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.create_index("ix_jobs_status_id", ["status", "id"], unique=False)

    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.add_column(sa.Column("payload", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("elevator", sa.String(length=64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.drop_column("elevator")
        batch_op.drop_column("payload")

    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index("ix_jobs_status_id")

    with op.batch_alter_table("job_events", schema=None) as batch_op:
        batch_op.drop_index("ix_job_events_robot_id_ts")

    op.drop_table("elevator_leases")
