"""robots of kind vda5050: their VDA 5050 identity and factsheet (issue 22)

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-22 06:30:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("kind", sa.String(length=16), nullable=False, server_default="labfleet")
        )
        batch_op.add_column(sa.Column("vda5050", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("factsheet", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("robots", schema=None) as batch_op:
        batch_op.drop_column("factsheet")
        batch_op.drop_column("vda5050")
        batch_op.drop_column("kind")
