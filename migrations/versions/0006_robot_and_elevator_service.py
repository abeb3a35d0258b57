"""robots paused or out of service (columns of robots), elevators out of service (elevator_service)

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-23 09:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("paused", sa.Boolean(), nullable=False, server_default=sa.false())
        )
        batch_op.add_column(
            sa.Column("out_of_service", sa.Boolean(), nullable=False, server_default=sa.false())
        )
        batch_op.add_column(sa.Column("service_reason", sa.String(length=256), nullable=True))
        batch_op.add_column(sa.Column("service_by", sa.String(length=128), nullable=True))
        batch_op.add_column(sa.Column("service_since", sa.DateTime(), nullable=True))
    # Existing robots are in service; new rows get the model's default from then on.
    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.alter_column("paused", server_default=None)
        batch_op.alter_column("out_of_service", server_default=None)
    op.create_table(
        "elevator_service",
        sa.Column("elevator_id", sa.String(length=64), nullable=False),
        sa.Column("reason", sa.String(length=256), nullable=False),
        sa.Column("by", sa.String(length=128), nullable=False),
        sa.Column("since", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("elevator_id", name=op.f("pk_elevator_service")),
    )


def downgrade() -> None:
    op.drop_table("elevator_service")
    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.drop_column("service_since")
        batch_op.drop_column("service_by")
        batch_op.drop_column("service_reason")
        batch_op.drop_column("out_of_service")
        batch_op.drop_column("paused")
